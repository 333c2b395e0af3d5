//! `beamtwin run`: the same controller code and loop as `simulate`, against a backend chosen by
//! URL — `twin` (in-process, paced in real time), `udp://HOST:PORT` (a network DAQ or
//! `beamtwin serve`), `comedi:///dev/comediN` (the paper's cards, cargo feature `comedi`) — with
//! the safety layer, per-tick timing on `/loop/timing`, and the same log schema as a twin run
//! plus the backend's metadata.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use controller::{Controller, OpenLoop};
use hw::log::{ControllerState, DaqCommand, DaqSample, LoopTiming, Pose, Recorder, TwinShape};
use hw::realtime::{Percentiles, RtStatus};
use hw::safety::SafetyLimits;
use hw::udp::{LinkStats, UdpDaq, UdpOptions};
use hw::{Backend, LoopOptions};
use serde::Serialize;

use crate::backend::TwinBackend;
use crate::chain::{Beam, JointParams};
use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::excitation::Excitation;
use crate::metrics::{summarise, RunSummary, SummaryInputs};
use crate::run::ControllerSpec;

/// Which backend.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BackendUrl {
    /// The in-process twin.
    Twin,
    /// A network DAQ at HOST:PORT.
    Udp(String),
    /// A comedi device node.
    Comedi(String),
}

impl BackendUrl {
    /// Parse `twin`, `udp://HOST:PORT`, `comedi:///dev/comediN`.
    pub fn parse(url: &str) -> Result<Self, TwinError> {
        let bad = |m: &str| TwinError::Config {
            key: "--backend".into(),
            message: format!("`{url}`: {m}"),
        };
        if url == "twin" {
            Ok(BackendUrl::Twin)
        } else if let Some(a) = url.strip_prefix("udp://") {
            if a.rsplit_once(':')
                .is_none_or(|(_, p)| p.parse::<u16>().is_err())
            {
                return Err(bad("expected udp://HOST:PORT"));
            }
            Ok(BackendUrl::Udp(a.to_string()))
        } else if let Some(d) = url.strip_prefix("comedi://") {
            if !d.starts_with("/dev/") {
                return Err(bad("expected comedi:///dev/comediN"));
            }
            Ok(BackendUrl::Comedi(d.to_string()))
        } else {
            Err(bad("use twin, udp://HOST:PORT or comedi:///dev/comediN"))
        }
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct RigRunSpec {
    /// Backend.
    pub backend: BackendUrl,
    /// The URL as given (logged).
    pub backend_url: String,
    /// Law (`None`: open loop).
    pub controller: Option<ControllerSpec>,
    /// Excitation (in-process twin, or asked of an emulator).
    pub excitation: Excitation,
    /// Length.
    pub duration_s: f64,
    /// Log file.
    pub log_path: PathBuf,
    /// Command slew limit (V/s at the D/A).
    pub slew_v_per_s: f64,
    /// Client policy for a network DAQ.
    pub udp: UdpOptions,
}

/// What `run` reports.
#[derive(Debug, Clone, Serialize)]
pub struct RigRunReport {
    /// The same metrics as `simulate`.
    pub summary: RunSummary,
    /// Ticks completed.
    pub ticks: u64,
    /// Jitter of wake-ups (twin) or sample arrivals (network DAQ).
    pub jitter: Percentiles,
    /// Sample → command latency.
    pub latency: Percentiles,
    /// Missed ticks (late deadline or missing samples).
    pub missed_ticks: u64,
    /// Commands clamped / slew-limited.
    pub clamped: u64,
    /// Commands slowed by the slew limit.
    pub slew_limited: u64,
    /// Network link counters (network DAQ only).
    pub link: Option<LinkStats>,
    /// Real-time privileges obtained.
    pub realtime: String,
    /// Stopped by Ctrl-C / SIGTERM.
    pub stopped_by_signal: bool,
}

/// Per-backend extras the log records when the backend knows them.
trait Truth: Backend {
    fn truth(&self) -> (Option<f64>, Option<f64>, Option<f64>, Option<Vec<Pose>>);
}

impl Truth for TwinBackend {
    fn truth(&self) -> (Option<f64>, Option<f64>, Option<f64>, Option<Vec<Pose>>) {
        let o = self.beam().outputs();
        let poses = crate::run::log_poses(self.beam());
        (
            Some(o.tip_accel_mps2),
            Some(o.tip_deflection_m),
            Some(self.drive().amp_v),
            Some(poses),
        )
    }
}

#[cfg(feature = "comedi")]
impl Truth for hw::comedi::ComediDaq {
    fn truth(&self) -> (Option<f64>, Option<f64>, Option<f64>, Option<Vec<Pose>>) {
        (None, None, None, None)
    }
}

impl Truth for UdpDaq {
    fn truth(&self) -> (Option<f64>, Option<f64>, Option<f64>, Option<Vec<Pose>>) {
        let f = |n: &str| self.channel(n).map(|v| v as f64);
        (f("tip_accel_mps2"), f("tip_deflection_m"), f("amp_v"), None)
    }
}

/// One tick's log messages.
struct TickMsgs {
    sample: DaqSample,
    command: DaqCommand,
    state: ControllerState,
    timing: LoopTiming,
    shape: Option<TwinShape>,
}

enum LogMsg {
    Tick(Box<TickMsgs>),
    Finish(BTreeMap<String, String>),
}

/// The log writer thread: everything the loop queued, then the final metadata, then finish.
fn write_log(mut rec: Recorder, rx: std::sync::mpsc::Receiver<LogMsg>) -> Result<(), hw::HwError> {
    let mut first_err = None;
    for m in rx {
        let r = match m {
            LogMsg::Tick(t) => rec
                .sample(&t.sample)
                .and_then(|_| rec.command(&t.command))
                .and_then(|_| rec.controller_state(&t.state))
                .and_then(|_| rec.timing(&t.timing))
                .and_then(|_| t.shape.as_ref().map_or(Ok(()), |s| rec.shape(s))),
            LogMsg::Finish(md) => rec.metadata("beamtwin.backend", md),
        };
        if let (Err(e), None) = (r, &first_err) {
            first_err = Some(e);
        }
    }
    let fin = rec.finish();
    match first_err {
        Some(e) => Err(e),
        None => fin,
    }
}

/// Run `spec`; `stop` is set by the signal handler.
pub fn run_rig(
    cfg: &BeamConfig,
    params: &JointParams,
    spec: &RigRunSpec,
    stop: Arc<AtomicBool>,
    rt: RtStatus,
) -> Result<RigRunReport, TwinError> {
    match &spec.backend {
        BackendUrl::Twin => {
            let beam = Beam::with_params(cfg, cfg.twin.segments, params.clone())?;
            let mut b = TwinBackend::new(beam, spec.excitation.clone())?;
            drive(cfg, spec, &mut b, true, stop, rt, |_| None)
        }
        BackendUrl::Udp(addr) => {
            let mut opts = spec.udp.clone();
            if !matches!(spec.excitation, Excitation::None) {
                opts.device_options = format!("excite={}", spec.excitation.label());
            }
            let mut b = UdpDaq::connect(addr, opts)?;
            drive(cfg, spec, &mut b, false, stop, rt, |b| Some(b.stats()))
        }
        #[cfg(feature = "comedi")]
        BackendUrl::Comedi(dev) => {
            let mut b = crate::comedi_backend::open(dev, cfg)?;
            drive(cfg, spec, &mut b, true, stop, rt, |_| None)
        }
        #[cfg(not(feature = "comedi"))]
        BackendUrl::Comedi(dev) => match crate::comedi_backend::open(dev, cfg)? {},
    }
}

#[allow(clippy::too_many_arguments)]
fn drive<B: Truth>(
    cfg: &BeamConfig,
    spec: &RigRunSpec,
    backend: &mut B,
    pace: bool,
    stop: Arc<AtomicBool>,
    rt: RtStatus,
    link: impl Fn(&B) -> Option<LinkStats>,
) -> Result<RigRunReport, TwinError> {
    if !(spec.duration_s.is_finite() && spec.duration_s > 0.0) {
        return Err(TwinError::Config {
            key: "--duration".into(),
            message: format!("must be > 0 s, got {}", spec.duration_s),
        });
    }
    let dt = backend.sample_period_s();
    let mut law: Box<dyn Controller + Send> = match &spec.controller {
        Some(c) => c.config.build(dt)?,
        None => Box::new(OpenLoop),
    };
    let dac_limit = spec
        .controller
        .as_ref()
        .map_or(cfg.signal_chain.dac.range_v, |c| c.config.dac_limit_v)
        .min(cfg.signal_chain.dac.range_v);
    let meta = crate::run::run_meta(
        cfg,
        &spec.backend_url,
        law.name(),
        &spec.excitation,
        dt,
        spec.controller.as_ref(),
    )?;
    // The recorder runs on its own thread: the real-time loop only queues messages, so file
    // writes and chunk compression never delay a tick.
    let rec = Recorder::create(&spec.log_path, &meta)?;
    let (tx, rx) = std::sync::mpsc::channel::<LogMsg>();
    let writer = std::thread::spawn(move || write_log(rec, rx));
    let (mut t, mut acc, mut dac, mut amp, mut tip) = (vec![], vec![], vec![], vec![], vec![]);
    let shape_every = ((0.02 / dt).round() as u64).max(1);
    let mut k = 0u64;
    let seg_len = cfg.beam.length_m / cfg.twin.segments as f64;
    let opts = LoopOptions {
        ticks: (spec.duration_s / dt).round() as u64,
        safety: SafetyLimits {
            dac_limit_v: dac_limit,
            slew_v_per_s: spec.slew_v_per_s,
        },
        stop: Some(stop),
        pace,
    };
    let result = hw::run_loop(backend, law.as_mut(), &opts, |b, l, s, c, tm| {
        let (ta, td, av, poses) = b.truth();
        t.push(s.time_s);
        acc.push(s.accel_v);
        dac.push(c.dac_v);
        amp.push(av.unwrap_or(c.dac_v * cfg.signal_chain.amplifier.gain));
        if let Some(x) = ta {
            tip.push(x);
        }
        let st = l.internals();
        let shape = poses.filter(|_| k % shape_every == 0).map(|p| TwinShape {
            t_s: s.time_s,
            segment_length_m: seg_len,
            actuator_v: av.unwrap_or(0.0),
            poses: p,
        });
        let _ = tx.send(LogMsg::Tick(Box::new(TickMsgs {
            sample: DaqSample {
                t_s: s.time_s,
                accel_v: s.accel_v,
                pzt_sensor_v: s.pzt_sensor_v,
                tip_accel_mps2: ta,
                tip_deflection_m: td,
            },
            command: DaqCommand {
                t_s: s.time_s,
                dac_v: c.dac_v,
                amp_v: av,
                generator_v: None,
            },
            state: ControllerState {
                t_s: s.time_s,
                law: l.name().to_string(),
                filtered_v: st.filtered_v,
                sliding_v: st.sliding_v,
                ppf_v: st.ppf_v,
            },
            timing: LoopTiming {
                t_s: s.time_s,
                jitter_us: tm.jitter_ns as f64 / 1e3,
                latency_us: tm.latency_ns as f64 / 1e3,
                missed: tm.missed,
            },
            shape,
        })));
        k += 1;
    });
    // Whatever happened, the log is finalised with the backend's statistics.
    let stats = link(backend);
    let mut md = BTreeMap::new();
    md.insert("backend".to_string(), spec.backend_url.clone());
    md.insert("realtime".to_string(), rt.note());
    if let Some(s) = &stats {
        if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(s) {
            for (k, v) in m {
                md.insert(k, v.to_string());
            }
        }
    }
    if let Err(e) = &result {
        md.insert("error".to_string(), e.to_string());
    }
    let _ = tx.send(LogMsg::Finish(md));
    drop(tx);
    let finish = writer.join().unwrap_or_else(|_| {
        Err(hw::HwError::Log {
            path: spec.log_path.display().to_string(),
            message: "the log writer thread panicked".into(),
        })
    });
    let report = result?;
    finish?;
    let summary = summarise(
        law.name(),
        &spec.excitation.label(),
        &SummaryInputs {
            t_s: &t,
            accel_v: &acc,
            dac_v: &dac,
            amp_v: Some(&amp),
            tip_accel_mps2: (!tip.is_empty()).then_some(&tip[..]),
            window_s: 1.0 / cfg.targets.frequencies_hz[0],
            dac_full_scale_v: cfg.signal_chain.dac.range_v,
            adc_full_scale_v: cfg.signal_chain.adc.range_v,
        },
    );
    Ok(RigRunReport {
        summary,
        ticks: report.ticks,
        jitter: report.timing.jitter(),
        latency: report.timing.latency(),
        missed_ticks: report.timing.missed,
        clamped: report.safety.clamped,
        slew_limited: report.safety.slew_limited,
        link: stats,
        realtime: rt.note(),
        stopped_by_signal: report.stopped,
    })
}
