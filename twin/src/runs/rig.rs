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
use hw::log::{Recorder, TickMessages, Trace};
use hw::realtime::{Percentiles, RtStatus};
use hw::udp::{LinkStats, UdpDaq, UdpOptions};
use hw::writer::{LogWriter, TickHook};
use hw::{Backend, LoopOptions};
use serde::Serialize;

use crate::config::BeamConfig;
use crate::config::ControllerSpec;
use crate::error::TwinError;
use crate::model::backend::TwinBackend;
use crate::model::chain::Beam;
use crate::model::excitation::Excitation;
use crate::model::params::JointParams;
use crate::runs::live_law::{LawSlot, LiveLaw};
use crate::runs::metrics::RunSummary;
use crate::runs::simulate::{loop_safety, summarise_trace, StageContext, StageFactory};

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
        let bad = |m: &str| TwinError::Argument {
            name: "backend",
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

/// A watcher of a rig run (a live view): `on_tick` is fed every tick's messages on the log
/// writer thread ([`hw::writer`]) — never on the real-time loop — with the run's recorder,
/// where it may add its own messages (an operator's action); `law_slot` changes the law at a
/// tick boundary.
pub struct TickWatch {
    /// Called after each tick is recorded.
    pub on_tick: Option<TickHook>,
    /// Where a new law, arm/disarm and e-stop are handed in.
    pub law_slot: Option<Arc<LawSlot>>,
    /// A stage on the writer thread (shadow mode), built once the backend is open.
    pub stage: Option<StageFactory>,
}

/// Run `spec`; `stop` is set by the signal handler; `watch` (a live view) sees every tick's
/// messages from the log writer thread.
pub fn run_rig(
    cfg: &BeamConfig,
    params: &JointParams,
    spec: &RigRunSpec,
    stop: Arc<AtomicBool>,
    rt: RtStatus,
    watch: Option<TickWatch>,
) -> Result<RigRunReport, TwinError> {
    match &spec.backend {
        BackendUrl::Twin => {
            let beam = Beam::with_params(cfg, cfg.twin.segments, params.clone())?;
            let mut b = TwinBackend::new(beam, spec.excitation.clone())?;
            drive(cfg, spec, &mut b, (true, true), stop, rt, watch, |_| None)
        }
        BackendUrl::Udp(addr) => {
            let mut opts = spec.udp.clone();
            if !matches!(spec.excitation, Excitation::None) {
                opts.device_options = format!("excite={}", spec.excitation.label());
            }
            let mut b = UdpDaq::connect(addr, opts)?;
            let generator = b.channels().iter().any(|c| c == "generator_v");
            drive(
                cfg,
                spec,
                &mut b,
                (false, generator),
                stop,
                rt,
                watch,
                |b| Some(b.stats()),
            )
        }
        #[cfg(feature = "comedi")]
        BackendUrl::Comedi(dev) => {
            let mut b = crate::runs::comedi::open(dev, cfg)?;
            drive(cfg, spec, &mut b, (true, false), stop, rt, watch, |_| None)
        }
        #[cfg(not(feature = "comedi"))]
        BackendUrl::Comedi(dev) => match crate::runs::comedi::open(dev, cfg)? {},
    }
}

#[allow(clippy::too_many_arguments)]
fn drive<B: Backend>(
    cfg: &BeamConfig,
    spec: &RigRunSpec,
    backend: &mut B,
    (pace, generator_known): (bool, bool),
    stop: Arc<AtomicBool>,
    rt: RtStatus,
    watch: Option<TickWatch>,
    link: impl Fn(&B) -> Option<LinkStats>,
) -> Result<RigRunReport, TwinError> {
    let dt = backend.sample_period_s();
    let ticks = crate::runs::simulate::run_ticks(
        spec.duration_s,
        dt,
        crate::runs::simulate::MAX_RIG_RUN_S,
    )?;
    let (on_tick, slot, stage) = match watch {
        Some(w) => (w.on_tick, w.law_slot, w.stage),
        None => (None, None, None),
    };
    // Built (or refused) before the log is created and the first tick runs.
    let stage = match stage.map(|f| {
        f(&StageContext {
            sample_period_s: dt,
            generator_known,
            excitation: spec.excitation.clone(),
            law: spec.controller.as_ref().map(|c| c.config.clone()),
        })
    }) {
        Some(Err(e)) => {
            // The device is told to stop: no tick ran.
            let _ = backend.shutdown();
            return Err(e);
        }
        s => s.transpose()?,
    };
    let mut law = LiveLaw::new(
        match &spec.controller {
            Some(c) => c.config.build(dt)?,
            None => Box::new(OpenLoop),
        },
        slot,
    );
    let meta = crate::runs::simulate::run_meta(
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
    let mut trace = Trace::default();
    let amp_gain = cfg.signal_chain.amplifier.gain;
    let shape_every = ((0.02 / dt).round() as u64).max(1);
    let mut k = 0u64;
    let opts = LoopOptions {
        ticks,
        safety: loop_safety(cfg, spec.controller.as_ref(), spec.slew_v_per_s),
        stop: Some(stop),
        pace: pace.then_some(1.0),
    };
    let writer = LogWriter::start_staged(Some(rec), stage, on_tick, true);
    let result = hw::run_loop(backend, &mut law, &opts, |b, l, tick| {
        let probes = b.probes();
        trace.push(tick, &probes, amp_gain);
        let shape = k.is_multiple_of(shape_every).then(|| b.shape()).flatten();
        let m = TickMessages::new(tick, &probes, l.name(), &l.internals(), true, shape);
        writer.tick(m);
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
    writer.metadata("beamtwin.backend", md);
    let finish = writer.finish();
    let report = result?;
    finish?;
    let summary = summarise_trace(cfg, law.name(), &spec.excitation, &trace);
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
