//! Shadow mode's flags (`--shadow` on `simulate` and `run`), the writer-thread stage they
//! build ([`twin::shadow::ShadowStage`], designed once the backend is open so a model for
//! another tick is refused before the run starts) and what a run's report says of it.

use std::sync::{Arc, Mutex};

use anyhow::{Context as _, Result};
use twin::runs::simulate::StageFactory;
use twin::shadow::{ShadowReport, ShadowSpec, ShadowStage};

/// The shadow's flags.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ShadowArgs {
    /// Run a steady-state Kalman filter on the twin's plant beside the run (off the loop, on
    /// its log writer thread): virtual sensors on /shadow/state, innovations and NIS on
    /// /shadow/residual, sensor / model / actuator alarms on /shadow/alarm.
    #[arg(long)]
    pub shadow: bool,
    /// With --shadow: the detector's window (s).
    #[arg(long, default_value_t = 0.25, requires = "shadow", value_parser = crate::args::positive)]
    pub shadow_window_s: f64,
    /// With --shadow: the mean time between false alarms the thresholds are set for (h).
    #[arg(long, default_value_t = 10.0, requires = "shadow", value_parser = crate::args::positive)]
    pub shadow_false_alarm_h: f64,
    /// With --shadow: the plant's modes: `all` (the linear twin's, the default), `band`, or
    /// the lowest K.
    #[arg(long, default_value = "all", requires = "shadow")]
    pub shadow_modes: String,
    /// With --shadow: the modal tracker's sliding window (s; covariance SSI on the measured
    /// channels every --shadow-track-every-s, f1 and f2 with intervals on /shadow/modes); 0
    /// turns it off.
    #[arg(long, default_value_t = 60.0, requires = "shadow", value_parser = crate::args::non_negative)]
    pub shadow_track_s: f64,
    /// With --shadow: data between two of the tracker's estimates (s).
    #[arg(long, default_value_t = 5.0, requires = "shadow", value_parser = crate::args::positive)]
    pub shadow_track_every_s: f64,
}

/// A run's shadow: the report its stage fills, read after the run.
pub struct ShadowRun {
    report: Arc<Mutex<ShadowReport>>,
}

impl ShadowArgs {
    /// The stage's factory for a run on `cfg`'s rig (for the run's extras or watch) and the
    /// report it fills, when --shadow is given.
    pub fn start(
        &self,
        cfg: &twin::config::BeamConfig,
    ) -> Result<Option<(StageFactory, ShadowRun)>> {
        if !self.shadow {
            return Ok(None);
        }
        let mut spec = ShadowSpec {
            modes: twin::analysis::plant::ModeChoice::parse(&self.shadow_modes)
                .context("--shadow-modes")?,
            ..ShadowSpec::default()
        };
        spec.detector.window_s = self.shadow_window_s;
        spec.detector.false_alarm_interval_h = self.shadow_false_alarm_h;
        spec.detector.check()?;
        spec.tracker.window_s = self.shadow_track_s;
        spec.tracker.every_s = self.shadow_track_every_s;
        spec.tracker.check()?;
        let (factory, report) = ShadowStage::factory(cfg, &spec);
        Ok(Some((factory, ShadowRun { report })))
    }
}

impl ShadowRun {
    /// The report at the run's end.
    pub fn finish(&self) -> ShadowReport {
        self.report.lock().map(|r| r.clone()).unwrap_or_default()
    }
}

/// The report's text for a run's summary.
pub fn text(r: &ShadowReport) -> String {
    let mut s = format!(
        "shadow: {} ({} states), {} ticks, filter {:.1} us/tick; detector window {:.2} s, \
         threshold {:.1} (alpha {:.2e}: one false alarm per {} h); {} windows, {} over, {} not \
         judged (mostly without updates), mean NIS {:.3} (2 when the model holds), {:.2} % over the 1 % \
         level\n",
        r.model,
        r.states,
        r.ticks,
        r.cost_us_per_tick,
        r.window_s,
        r.threshold,
        r.alpha,
        r.false_alarm_interval_h,
        r.windows,
        r.failed_windows,
        r.skipped_windows,
        r.mean_nis,
        100.0 * r.share_over_1pct
    );
    if let Some(n) = r.tip_deflection_nrmse {
        s += &format!("shadow: virtual tip deflection against the backend's truth: NRMSE {n:.4}\n");
    }
    if let Some(m) = &r.last_modes {
        s += &format!(
            "shadow: modal tracker: {} estimates ({} failed), the last over {:.0} s to {:.1} s:",
            r.tracker_estimates, r.tracker_failed, m.window_s, m.t_s
        );
        s += &m.modes_text();
        s += "\n";
    }
    if r.alarms.is_empty() {
        s += "shadow: no alarm\n";
    }
    for a in &r.alarms {
        s += &format!(
            "shadow: ALARM at {:.2} s: {}: {}\n",
            a.t_s,
            a.headline(),
            a.detail
        );
    }
    s
}

/// `value` as JSON with the shadow's report under `shadow` (when it ran).
pub fn json_with<T: serde::Serialize>(
    value: &T,
    shadow: Option<&ShadowReport>,
) -> Result<serde_json::Value> {
    let mut v = serde_json::to_value(value)?;
    if let (Some(r), serde_json::Value::Object(o)) = (shadow, &mut v) {
        o.insert("shadow".into(), serde_json::to_value(r)?);
    }
    Ok(v)
}
