//! What a log's shadow channels say, read back (`identify` and `compare` show it beside their
//! own results): the alarms, the modal tracker's last estimate, the filter's mean NIS and the
//! virtual tip deflection's error against the log's truth where the log has one.

use hw::log::RunLog;

use crate::error::TwinError;
use crate::shadow::messages::{ShadowAlarm, ShadowModes, ShadowResidual, ShadowState};

/// A log's shadow channels, summarised.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ShadowLogSummary {
    /// `/shadow/state` messages (one a tick).
    pub ticks: usize,
    /// Mean NIS over the run (χ²(2): 2 when the model holds).
    pub mean_nis: f64,
    /// The virtual tip deflection's NRMSE against the log's true tip deflection (a twin's or
    /// the emulator's), when the log has it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tip_deflection_nrmse: Option<f64>,
    /// Every alarm, in order.
    pub alarms: Vec<ShadowAlarm>,
    /// The modal tracker's last estimate, when it made one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_modes: Option<ShadowModes>,
}

/// A log's shadow channels, named by the log.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LogShadow {
    /// The log's path as given.
    pub log: String,
    /// What its shadow channels say.
    #[serde(flatten)]
    pub shadow: ShadowLogSummary,
}

/// The shadow channels of `log`; `None` when it has none (a run without `--shadow`).
pub fn log_summary(log: &RunLog) -> Result<Option<ShadowLogSummary>, TwinError> {
    let states: Vec<ShadowState> = log.messages()?;
    if states.is_empty() {
        return Ok(None);
    }
    let residuals: Vec<ShadowResidual> = log.messages()?;
    let mean_nis = residuals.iter().map(|r| r.nis).sum::<f64>() / residuals.len().max(1) as f64;
    // The virtual tip against the truth at the same tick: the stage writes one state a tick,
    // in the ticks' order.
    let (mut see, mut sww) = (0.0, 0.0);
    if states.len() == log.samples.len() {
        for (s, smp) in states.iter().zip(&log.samples) {
            if let Some(w) = smp.tip_deflection_m {
                see += (s.tip_deflection_m - w).powi(2);
                sww += w * w;
            }
        }
    }
    let modes: Vec<ShadowModes> = log.messages()?;
    Ok(Some(ShadowLogSummary {
        ticks: states.len(),
        mean_nis,
        tip_deflection_nrmse: (sww > 0.0).then(|| (see / sww).sqrt()),
        alarms: log.messages()?,
        last_modes: modes.last().cloned(),
    }))
}

/// The summary as text lines for a terminal, headed by `label` (the log's name).
pub fn summary_text(label: &str, s: &ShadowLogSummary) -> String {
    let mut out = format!(
        "shadow ({label}): {} ticks, mean NIS {:.2} (χ²(2): 2)",
        s.ticks, s.mean_nis
    );
    if let Some(e) = s.tip_deflection_nrmse {
        out += &format!(", virtual tip deflection NRMSE {:.1} %", e * 100.0);
    }
    out.push('\n');
    if let Some(m) = &s.last_modes {
        out += &format!(
            "  modal tracker, the last over {:.0} s to {:.1} s:{}\n",
            m.window_s,
            m.t_s,
            m.modes_text()
        );
    }
    if s.alarms.is_empty() {
        out += "  no alarm\n";
    }
    for a in &s.alarms {
        out += &format!("  alarm at {:.2} s: {}\n", a.t_s, a.headline());
    }
    out
}
