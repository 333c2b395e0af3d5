//! The debrief: the reference solution replayed headless on the same twin, side by side.

use serde::{Deserialize, Serialize};

use super::scenario::Scenario;
use super::score::ScoreCard;
use super::script::{Action, Script};
use super::session::run_headless;
use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::JointParams;

/// The session set against the scenario's reference solution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Debrief {
    /// The trainee's card.
    pub session: ScoreCard,
    /// The reference solution's card (run headless on the same twin).
    pub reference: ScoreCard,
    /// The reference's key action (its first that is not a tap).
    pub key_action: Option<String>,
    /// When the reference took it.
    pub reference_action_s: Option<f64>,
    /// When the trainee first took the same kind of action.
    pub session_action_s: Option<f64>,
}

/// Run the reference script and compare.
pub fn debrief(
    cfg: &BeamConfig,
    params: &JointParams,
    model: crate::model::TwinModel,
    scenario: &Scenario,
    session: ScoreCard,
) -> Result<Debrief, TwinError> {
    let script = Script::from_lines(&scenario.reference)?;
    let key = script
        .lines
        .iter()
        .find(|(_, a, _)| !matches!(a, Action::Tap(_)))
        .map(|(t, a, _)| (*t, a.key()));
    let reference = run_headless(cfg, params, model, scenario, script, None)?;
    let session_action_s = key.as_ref().and_then(|(_, k)| {
        session
            .actions
            .iter()
            .find(|(_, a)| Action::parse(a).is_ok_and(|x| x.key() == *k))
            .map(|(t, _)| *t)
    });
    Ok(Debrief {
        session,
        reference,
        key_action: key.as_ref().map(|(_, k)| k.clone()),
        reference_action_s: key.map(|(t, _)| t),
        session_action_s,
    })
}

impl Debrief {
    /// A plain-text debrief.
    pub fn text(&self) -> String {
        let (s, r) = (&self.session, &self.reference);
        let o = |v: Option<f64>, u: &str| v.map_or("-".into(), |x| format!("{x:.2}{u}"));
        let mut t = format!("{:<28} {:>12} {:>12}\n", "debrief", "you", "reference");
        t += &format!(
            "{:<28} {:>12} {:>12}\n",
            "objective",
            if s.objective_met { "met" } else { "not met" },
            if r.objective_met { "met" } else { "not met" }
        );
        t += &format!("{:<28} {:>12.0} {:>12.0}\n", "score", s.score, r.score);
        t += &format!(
            "{:<28} {:>12} {:>12}\n",
            "time to objective",
            o(s.time_to_objective_s, " s"),
            o(r.time_to_objective_s, " s")
        );
        t += &format!(
            "{:<28} {:>12.1} {:>12.1}\n",
            "peak actuator voltage (V)", s.peak_actuator_v, r.peak_actuator_v
        );
        t += &format!(
            "{:<28} {:>12.1} {:>12.1}\n",
            "RMS actuator voltage (V)", s.rms_actuator_v, r.rms_actuator_v
        );
        t += &format!(
            "{:<28} {:>12.4} {:>12.4}\n",
            "accelerometer RMS at end (V)", s.final_accel_rms_v, r.final_accel_rms_v
        );
        if let Some(k) = &self.key_action {
            t += &format!(
                "{:<28} {:>12} {:>12}\n",
                format!("time of `{k}`"),
                o(self.session_action_s, " s"),
                o(self.reference_action_s, " s")
            );
        }
        t
    }
}
