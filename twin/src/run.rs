//! One closed-loop run on the twin: build the backend, run the shared loop
//! ([`hw::run_ticks`]), record the MCAP log, summarise.

use std::path::PathBuf;

use controller::{Controller, ControllerConfig, OpenLoop};
use hw::log::{ControllerState, DaqCommand, DaqSample, Pose, Recorder, RunLog, RunMeta, TwinShape};

use crate::backend::TwinBackend;
use crate::chain::{Beam, JointParams};
use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::excitation::Excitation;
use crate::metrics::{summarise, RunSummary, SummaryInputs};

/// A controller and the TOML text it came from (the log keeps the text).
#[derive(Debug, Clone)]
pub struct ControllerSpec {
    /// Parsed, validated parameters.
    pub config: ControllerConfig,
    /// Source text.
    pub toml: String,
}

impl ControllerSpec {
    /// Parse a controller file's text.
    pub fn from_toml(text: &str) -> Result<Self, TwinError> {
        Ok(ControllerSpec {
            config: ControllerConfig::from_toml_str(text)?,
            toml: text.to_string(),
        })
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct RunSpec {
    /// The law (`None`: open loop).
    pub controller: Option<ControllerSpec>,
    /// The excitation.
    pub excitation: Excitation,
    /// Run length.
    pub duration_s: f64,
    /// `/twin/shape` rate (Hz); 0 logs no shapes.
    pub shape_rate_hz: f64,
    /// Where to write the MCAP log (`None`: no log).
    pub log_path: Option<PathBuf>,
}

/// The recorded time series of a run.
#[derive(Debug, Clone, Default)]
pub struct RunTrace {
    /// Sample times.
    pub t_s: Vec<f64>,
    /// Accelerometer channel.
    pub accel_v: Vec<f64>,
    /// PZT-sensor channel.
    pub pzt_sensor_v: Vec<f64>,
    /// D/A commands.
    pub dac_v: Vec<f64>,
    /// Actuator volts.
    pub amp_v: Vec<f64>,
    /// Signal generator at the amplifier input.
    pub generator_v: Vec<f64>,
    /// True tip acceleration.
    pub tip_accel_mps2: Vec<f64>,
    /// True tip deflection.
    pub tip_deflection_m: Vec<f64>,
}

impl RunTrace {
    /// The trace as an in-memory run log (samples and commands; no controller state or
    /// shapes), for identification and comparison without a file.
    pub fn to_log(&self, meta: RunMeta) -> RunLog {
        let n = self.t_s.len();
        RunLog {
            meta: Some(meta),
            samples: (0..n)
                .map(|k| DaqSample {
                    t_s: self.t_s[k],
                    accel_v: self.accel_v[k],
                    pzt_sensor_v: self.pzt_sensor_v[k],
                    tip_accel_mps2: Some(self.tip_accel_mps2[k]),
                    tip_deflection_m: Some(self.tip_deflection_m[k]),
                })
                .collect(),
            commands: (0..n)
                .map(|k| DaqCommand {
                    t_s: self.t_s[k],
                    dac_v: self.dac_v[k],
                    amp_v: Some(self.amp_v[k]),
                    generator_v: Some(self.generator_v[k]),
                })
                .collect(),
            ..RunLog::default()
        }
    }
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Metrics.
    pub summary: RunSummary,
    /// The time series.
    pub trace: RunTrace,
    /// The `/run/meta` record the run had (also when no log was written).
    pub meta: RunMeta,
}

/// Run `spec` on a beam built from `cfg` with joint parameters `params` (tune once, run many).
pub fn simulate(
    cfg: &BeamConfig,
    params: &JointParams,
    spec: &RunSpec,
) -> Result<RunResult, TwinError> {
    if !(spec.duration_s.is_finite() && spec.duration_s > 0.0) {
        return Err(TwinError::Config {
            key: "--duration".into(),
            message: format!("must be > 0 s, got {}", spec.duration_s),
        });
    }
    let dt = cfg.twin.tick_s;
    let mut law: Box<dyn Controller + Send> = match &spec.controller {
        Some(c) => c.config.build(dt)?,
        None => Box::new(OpenLoop),
    };
    let beam = Beam::with_params(cfg, cfg.twin.segments, params.clone())?;
    let mut backend = TwinBackend::new(beam, spec.excitation.clone())?;
    let meta = run_meta(
        cfg,
        "twin",
        law.name(),
        &spec.excitation,
        dt,
        spec.controller.as_ref(),
    )?;
    let mut recorder = match &spec.log_path {
        Some(p) => Some(Recorder::create(p, &meta)?),
        None => None,
    };
    let ticks = (spec.duration_s / dt).round() as u64;
    let shape_every = if spec.shape_rate_hz > 0.0 {
        ((1.0 / (spec.shape_rate_hz * dt)).round() as u64).max(1)
    } else {
        0
    };
    let mut trace = RunTrace::default();
    let mut log_error: Option<hw::HwError> = None;
    let mut k: u64 = 0;
    let seg_len = cfg.beam.length_m / cfg.twin.segments as f64;
    let result = hw::run_ticks(&mut backend, law.as_mut(), ticks, |b, l, s, c| {
        let out = b.beam().outputs();
        let drive = b.drive();
        trace.t_s.push(s.time_s);
        trace.accel_v.push(s.accel_v);
        trace.pzt_sensor_v.push(s.pzt_sensor_v);
        trace.dac_v.push(c.dac_v);
        trace.amp_v.push(drive.amp_v);
        trace.generator_v.push(b.generator_v());
        trace.tip_accel_mps2.push(out.tip_accel_mps2);
        trace.tip_deflection_m.push(out.tip_deflection_m);
        if let Some(rec) = recorder.as_mut().filter(|_| log_error.is_none()) {
            let st = l.internals();
            let mut res = rec
                .sample(&DaqSample {
                    t_s: s.time_s,
                    accel_v: s.accel_v,
                    pzt_sensor_v: s.pzt_sensor_v,
                    tip_accel_mps2: Some(out.tip_accel_mps2),
                    tip_deflection_m: Some(out.tip_deflection_m),
                })
                .and_then(|_| {
                    rec.command(&DaqCommand {
                        t_s: s.time_s,
                        dac_v: c.dac_v,
                        amp_v: Some(drive.amp_v),
                        generator_v: Some(b.generator_v()),
                    })
                })
                .and_then(|_| {
                    rec.controller_state(&ControllerState {
                        t_s: s.time_s,
                        law: l.name().to_string(),
                        filtered_v: st.filtered_v,
                        sliding_v: st.sliding_v,
                        ppf_v: st.ppf_v,
                    })
                });
            if res.is_ok() && shape_every > 0 && k % shape_every == 0 {
                res = rec.shape(&TwinShape {
                    t_s: s.time_s,
                    segment_length_m: seg_len,
                    actuator_v: drive.amp_v,
                    poses: log_poses(b.beam()),
                });
            }
            if let Err(e) = res {
                log_error = Some(e);
            }
        }
        k += 1;
    });
    let finish = recorder.map(|r| r.finish()).unwrap_or(Ok(()));
    result?;
    if let Some(e) = log_error {
        return Err(e.into());
    }
    finish?;
    let summary = summarise(
        law.name(),
        &spec.excitation.label(),
        &SummaryInputs {
            t_s: &trace.t_s,
            accel_v: &trace.accel_v,
            dac_v: &trace.dac_v,
            amp_v: Some(&trace.amp_v),
            tip_accel_mps2: Some(&trace.tip_accel_mps2),
            window_s: 1.0 / cfg.targets.frequencies_hz[0],
            dac_full_scale_v: cfg.signal_chain.dac.range_v,
            adc_full_scale_v: cfg.signal_chain.adc.range_v,
        },
    );
    Ok(RunResult {
        summary,
        trace,
        meta,
    })
}

/// The beam's segment poses as `/twin/shape` records them.
pub(crate) fn log_poses(beam: &Beam) -> Vec<Pose> {
    beam.segment_poses()
        .iter()
        .map(|p| Pose {
            x_m: p.x_m,
            z_m: p.z_m,
            angle_rad: p.angle_rad,
        })
        .collect()
}

/// The `/run/meta` record of a run: versions, backend, law, excitation, seed and the full
/// configs.
pub fn run_meta(
    cfg: &BeamConfig,
    backend: &str,
    law: &str,
    excitation: &Excitation,
    sample_period_s: f64,
    controller: Option<&ControllerSpec>,
) -> Result<RunMeta, TwinError> {
    Ok(RunMeta {
        beamtwin_version: env!("CARGO_PKG_VERSION").into(),
        backend: backend.into(),
        law: law.to_string(),
        excitation: excitation.label(),
        sample_period_s,
        seed: cfg.signal_chain.seed,
        rig_toml: cfg.to_toml_string()?,
        controller_toml: controller.map(|c| c.toml.clone()).unwrap_or_default(),
    })
}

/// The joint parameters a run uses: the config's stored `[twin.tuning]`, or tuned now.
pub fn tuned_params(cfg: &BeamConfig) -> Result<JointParams, TwinError> {
    let tuning = match &cfg.twin.tuning {
        Some(t) => t.clone(),
        None => crate::tuning::tune(cfg)?.params,
    };
    let layout = crate::chain::ChainLayout::new(cfg, cfg.twin.segments);
    JointParams::tuned(&layout, &tuning, cfg.beam.length_m)
}
