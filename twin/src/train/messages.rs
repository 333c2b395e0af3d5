//! The training session's own log channels — `/operator/action`, `/scenario/event`, `/score` —
//! owned here, written through [`hw::log::Recorder::message`] and read back with
//! [`hw::log::RunLog::messages`]; their JSON schemas are generated from these structs.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Topic names of the training channels.
pub mod topic {
    /// What a trainee (or a script) did.
    pub const OPERATOR: &str = "/operator/action";
    /// Scenario events: disturbances, faults, hints.
    pub const EVENT: &str = "/scenario/event";
    /// The running score.
    pub const SCORE: &str = "/score";
}

/// One `/operator/action` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct OperatorAction {
    /// When it took effect.
    pub t_s: f64,
    /// The action as typed (`set gain 1.5`, `estop`, …).
    pub action: String,
    /// `operator` (keys) or `script`.
    pub source: String,
    /// Whether it was carried out (a rejected one says why in `detail`).
    pub accepted: bool,
    /// What it did, or why not.
    pub detail: String,
}

/// One `/scenario/event` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ScenarioEvent {
    /// When.
    pub t_s: f64,
    /// `tap`, `fault`, `hint`, `objective`, …
    pub kind: String,
    /// Human-readable detail.
    pub detail: String,
}

/// One `/score` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ScoreState {
    /// When.
    pub t_s: f64,
    /// Score so far (0–100).
    pub score: f64,
    /// Whether the objective holds at this moment.
    pub objective_met: bool,
    /// What is being measured against what.
    pub detail: String,
}

hw::impl_message!(OperatorAction, topic::OPERATOR, "beamtwin.OperatorAction");

hw::impl_message!(ScenarioEvent, topic::EVENT, "beamtwin.ScenarioEvent");

hw::impl_message!(ScoreState, topic::SCORE, "beamtwin.ScoreState");

#[cfg(test)]
mod tests {
    use super::*;
    use hw::log::{read_log, schema_of, Recorder, RunMeta};

    #[test]
    fn training_messages_round_trip_through_a_log_with_schemas_of_their_own_fields() {
        let dir = std::env::temp_dir().join(format!("train-msgs-{}", std::process::id()));
        let path = dir.join("t.mcap");
        let meta = RunMeta {
            beamtwin_version: "test".into(),
            backend: "twin".into(),
            law: "apf".into(),
            excitation: "none".into(),
            sample_period_s: 0.002,
            seed: 1,
            rig_toml: String::new(),
            controller_toml: String::new(),
        };
        let action = OperatorAction {
            t_s: 1.5,
            action: "set gain 1.5".into(),
            source: "operator".into(),
            accepted: true,
            detail: "gain 1.5".into(),
        };
        let event = ScenarioEvent {
            t_s: 2.0,
            kind: "fault".into(),
            detail: "accelerometer gain ×0.5".into(),
        };
        let score = ScoreState {
            t_s: 2.5,
            score: 71.0,
            objective_met: false,
            detail: "ζ2 0.01 < 0.02".into(),
        };
        let mut rec = Recorder::create(&path, &meta).unwrap();
        rec.message(&action).unwrap();
        rec.message(&event).unwrap();
        rec.message(&score).unwrap();
        rec.finish().unwrap();
        let back = read_log(&path).unwrap();
        assert_eq!(back.messages::<OperatorAction>().unwrap(), vec![action]);
        assert_eq!(back.messages::<ScenarioEvent>().unwrap(), vec![event]);
        assert_eq!(back.messages::<ScoreState>().unwrap(), vec![score]);
        for (schema, fields) in [
            (
                schema_of::<OperatorAction>(),
                &["accepted", "action", "detail", "source", "t_s"][..],
            ),
            (schema_of::<ScenarioEvent>(), &["detail", "kind", "t_s"][..]),
            (
                schema_of::<ScoreState>(),
                &["detail", "objective_met", "score", "t_s"][..],
            ),
        ] {
            let v: serde_json::Value = serde_json::from_str(&schema).unwrap();
            let mut props: Vec<&str> = v["properties"]
                .as_object()
                .unwrap()
                .keys()
                .map(String::as_str)
                .collect();
            props.sort_unstable();
            assert_eq!(props, fields);
            assert_eq!(v["required"].as_array().unwrap().len(), fields.len());
        }
        std::fs::remove_dir_all(dir).ok();
    }
}
