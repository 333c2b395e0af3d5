//! The shadow on a run's log writer thread ([`hw::writer::TickStage`]): each queued tick, in
//! order, becomes a [`ShadowInput`]; the estimate, residual and any alarm are added to the
//! tick's messages (so the log records them and the live view streams them with the tick),
//! and a [`ShadowReport`] the caller reads after the run keeps the tally. It runs off the
//! real-time loop, so it never delays a tick.

use std::sync::{Arc, Mutex};

use hw::log::{Encoded, TickMessages};
use hw::writer::TickStage;
use serde::Serialize;

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::excitation::Excitation;
use crate::runs::simulate::StageFactory;
use crate::shadow::estimator::{Shadow, ShadowInput, ShadowModel, ShadowSpec};
use crate::shadow::messages::{AlarmKind, ShadowAlarm, ShadowModes};
use crate::shadow::tracker::{model_frequencies, ModalTracker};

/// What a run's shadow found, for its report.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ShadowReport {
    /// The plant it ran (`linear, band modes only (…)`).
    pub model: String,
    /// Its order (states).
    pub states: usize,
    /// Ticks it saw.
    pub ticks: u64,
    /// Detector windows (s each).
    pub window_s: f64,
    /// The per-window false-alarm probability α the threshold is set at.
    pub alpha: f64,
    /// The mean time between false alarms that α states (h).
    pub false_alarm_interval_h: f64,
    /// The threshold on a window's NIS sum.
    pub threshold: f64,
    /// Windows completed.
    pub windows: u64,
    /// Windows over the threshold.
    pub failed_windows: u64,
    /// Windows not judged: fewer than half their ticks had a measurement update (a link's gap).
    pub skipped_windows: u64,
    /// Mean of the windows' mean NIS (2 when the model holds).
    pub mean_nis: f64,
    /// Share of windows over the χ² 1 % quantile (0.01 when the model holds).
    pub share_over_1pct: f64,
    /// The alarms raised, in order.
    pub alarms: Vec<ShadowAlarm>,
    /// The virtual tip deflection against the backend's truth, √(Σe²/Σw²), when it has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tip_deflection_nrmse: Option<f64>,
    /// Mean time the estimator took per tick on the writer thread (µs).
    pub cost_us_per_tick: f64,
    /// The modal tracker's estimates made.
    pub tracker_estimates: u64,
    /// Those SSI could not make (a mode not stable in the window).
    pub tracker_failed: u64,
    /// The model's f1, f2 the tracker holds its estimates against (Hz; the loop as run).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub model_frequencies_hz: Vec<f64>,
    /// The tracker's last estimate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_modes: Option<ShadowModes>,
    /// Mean time the modal tracker took per tick, its identifications spread over every tick
    /// (µs).
    pub tracker_cost_us_per_tick: f64,
}

/// The shadow as a writer-thread stage, and the report it keeps.
pub struct ShadowStage {
    shadow: Shadow,
    tracker: Option<ModalTracker>,
    tracker_ns: u128,
    report: Arc<Mutex<ShadowReport>>,
    see: f64,
    sww: f64,
    busy_ns: u128,
    /// The device's number of the last sample seen (network DAQs).
    last_seq: Option<u64>,
}

/// Whether an excitation drives through the signal generator (whose voltage the filter then
/// needs).
fn uses_generator(e: &Excitation) -> bool {
    matches!(
        e,
        Excitation::Sine { .. } | Excitation::Chirp { .. } | Excitation::Random { .. }
    )
}

impl ShadowStage {
    /// A stage for a run with `excitation`, on a backend that reports the signal generator's
    /// voltage when `generator_known`, keeping its tally in `report`: refused (naming
    /// `shadow`) when the excitation drives through a generator the backend does not report —
    /// the filter would not know its input.
    pub fn new(
        model: Arc<ShadowModel>,
        excitation: &Excitation,
        generator_known: bool,
        report: Arc<Mutex<ShadowReport>>,
    ) -> Result<Self, TwinError> {
        if uses_generator(excitation) && !generator_known {
            return Err(TwinError::Argument {
                name: "shadow",
                message: format!(
                    "the excitation `{}` drives the amplifier through a signal generator whose \
                     voltage this backend does not report (no `generator_v` channel): the \
                     filter would not know its input; run the shadow with a tap, a release or \
                     no excitation, or on a device that sends generator_v",
                    excitation.label()
                ),
            });
        }
        let shadow = Shadow::new(model);
        let d = shadow.detector();
        if let Ok(mut r) = report.lock() {
            *r = ShadowReport {
                model: shadow.model().plant.model.clone(),
                states: shadow.model().plant.order(),
                window_s: d.window_s(),
                alpha: d.alpha,
                false_alarm_interval_h: shadow.model().spec.detector.false_alarm_interval_h,
                threshold: d.threshold,
                ..ShadowReport::default()
            };
        }
        Ok(ShadowStage {
            shadow,
            tracker: None,
            tracker_ns: 0,
            report,
            see: 0.0,
            last_seq: None,
            sww: 0.0,
            busy_ns: 0,
        })
    }

    /// One tick: its messages gain `/shadow/state`, `/shadow/residual` and any `/shadow/alarm`.
    pub fn tick(&mut self, m: &mut TickMessages) {
        let t0 = std::time::Instant::now();
        let step = self.shadow.step(&ShadowInput {
            t_s: m.sample.t_s,
            dac_v: m.command.dac_v,
            generator_v: m.command.generator_v.unwrap_or(0.0),
            accel_v: m.sample.accel_v,
            pzt_sensor_v: m.sample.pzt_sensor_v,
            missed: m.timing.is_some_and(|t| t.missed),
            dac_held_v: m.sample.dac_held_v,
            periods: match (m.sample.device_seq, self.last_seq) {
                (Some(seq), Some(last)) => seq.saturating_sub(last).min(u32::MAX as u64) as u32,
                _ => 1,
            },
        });
        if m.sample.device_seq.is_some() {
            self.last_seq = m.sample.device_seq;
        }
        self.busy_ns += t0.elapsed().as_nanos();
        let t1 = std::time::Instant::now();
        let tracked = self
            .tracker
            .as_mut()
            .and_then(|t| t.push(m.sample.t_s, m.sample.accel_v, m.sample.pzt_sensor_v));
        self.tracker_ns += t1.elapsed().as_nanos();
        if let Some(w) = m.sample.tip_deflection_m {
            self.see += (step.state.tip_deflection_m - w).powi(2);
            self.sww += w * w;
        }
        for e in [Encoded::of(&step.state), Encoded::of(&step.residual)]
            .into_iter()
            .chain(step.alarm.as_ref().map(Encoded::of))
            .flatten()
        {
            m.extra.push(e);
        }
        // A mode that moved explains a sensor alarm the window test raised before it (a
        // heavier tip mass looks like the accelerometer's fault to the one-sensor filters).
        let mut tracked = tracked;
        if let Some((_, alarms)) = &mut tracked {
            let earlier: Vec<(f64, String)> = self
                .report
                .lock()
                .map(|r| {
                    r.alarms
                        .iter()
                        .filter(|a| a.kind == AlarmKind::SensorFault.name())
                        .map(|a| (a.t_s, a.channel.clone().unwrap_or_default()))
                        .collect()
                })
                .unwrap_or_default();
            for a in alarms.iter_mut() {
                for (t, ch) in &earlier {
                    a.detail += &format!(
                        "; the sensor-fault alarm on {ch} at {t:.2} s is more likely this moved \
                         mode (a sensor fault leaves the modes where they are)"
                    );
                }
            }
        }
        if let Some((modes, alarms)) = &tracked {
            m.extra.extend(Encoded::of(modes));
            m.extra
                .extend(alarms.iter().filter_map(|a| Encoded::of(a).ok()));
        }
        if let Ok(mut r) = self.report.lock() {
            r.ticks += 1;
            let d = self.shadow.detector();
            r.windows = d.windows;
            r.failed_windows = d.failed_windows;
            r.skipped_windows = d.skipped_windows;
            if d.windows > 0 {
                r.mean_nis = d.nis_mean_sum / d.windows as f64;
                r.share_over_1pct = d.over_1pct as f64 / d.windows as f64;
            }
            if let Some(a) = step.alarm {
                r.alarms.push(a);
            }
            if let Some((modes, alarms)) = tracked {
                r.last_modes = Some(modes);
                r.alarms.extend(alarms);
            }
            if let Some(t) = &self.tracker {
                r.tracker_estimates = t.estimates;
                r.tracker_failed = t.failed;
            }
            r.tracker_cost_us_per_tick = self.tracker_ns as f64 / 1e3 / r.ticks as f64;
            r.tip_deflection_nrmse = (self.sww > 0.0).then(|| (self.see / self.sww).sqrt());
            r.cost_us_per_tick = self.busy_ns as f64 / 1e3 / r.ticks as f64;
        }
    }

    /// The stage with a modal tracker beside the filters.
    pub fn with_tracker(mut self, tracker: ModalTracker) -> Self {
        if let Ok(mut r) = self.report.lock() {
            r.model_frequencies_hz = tracker.model_hz().to_vec();
        }
        self.tracker = Some(tracker);
        self
    }

    /// The factory a run calls once its backend is open (so a model for another tick is
    /// refused before the run starts), for `cfg`'s rig with `spec`, and the report its stage
    /// fills: the one way `simulate --shadow`, `run --shadow` and `bench --shadow-s` build it.
    pub fn factory(
        cfg: &BeamConfig,
        spec: &ShadowSpec,
    ) -> (StageFactory, Arc<Mutex<ShadowReport>>) {
        let report = Arc::new(Mutex::new(ShadowReport::default()));
        let (cfg, spec, out) = (cfg.clone(), spec.clone(), report.clone());
        let factory: StageFactory = Box::new(move |ctx| {
            let model = ShadowModel::design(&cfg, &spec, ctx.sample_period_s)?;
            let mut stage = ShadowStage::new(model, &ctx.excitation, ctx.generator_known, out)?;
            if spec.tracker.window_s > 0.0 {
                let f = model_frequencies(&cfg, spec.modes, ctx.law.as_ref())?;
                let tracker = ModalTracker::new(spec.tracker, ctx.sample_period_s, f);
                stage = stage.with_tracker(tracker);
            }
            Ok(stage.into_stage())
        });
        (factory, report)
    }

    /// The stage as the writer thread takes it.
    pub fn into_stage(mut self) -> TickStage {
        Box::new(move |m| self.tick(m))
    }
}
