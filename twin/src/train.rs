//! `beamtwin train`: operator training on the twin. A [`Scenario`] (TOML, `assets/scenarios/`)
//! sets the initial controller and excitation, schedules disturbances and faults, states an
//! objective with scoring rules and hints, and carries a reference solution script. A
//! [`Session`] runs it tick by tick on the twin — the same law code as on the rig, the faults
//! applied at the DAQ seam (sensor channel, amplifier) — taking operator actions from the console
//! or from a script, logging everything to MCAP (`/operator/action`, `/scenario/event`, `/score`
//! beside the usual channels) and ending in a [`ScoreCard`]; [`debrief`] sets it against the
//! reference solution's.
//!
//! ```
//! use twin::train::{preset_scenario, Scenario, Script};
//! let s = Scenario::from_toml_str(preset_scenario("tune_apf").unwrap()).unwrap();
//! let reference = Script::from_lines(&s.reference).unwrap();
//! assert!(!reference.lines.is_empty());
//! ```
//!
//! Actions (keys in the console, lines in a script — `T_S ACTION ARGS`, `#` comments):
//! `tap [N_S]`, `arm`, `disarm`, `estop`, `reset` (clear an e-stop), `controller NAME`
//! (a shipped preset or `none`), `set PARAM VALUE` with PARAM `gain` (APF V/V), `dt_ms`
//! (phase-shift delay), `q` (VSC Q as a fraction of full scale), `k_r`, `sigma` (VSC boundary
//! layer, 0 = switching), `report QUANTITY VALUE` (`f1_hz`, `f2_hz`), `hint` (next hint now).

use std::collections::VecDeque;
use std::path::Path;

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use controller::{Command, Controller, ControllerConfig, OpenLoop};
use hw::log::{
    DaqCommand, DaqSample, OperatorAction, Recorder, RunMeta, ScenarioEvent, ScoreState,
};
use hw::Backend;

use crate::backend::TwinBackend;
use crate::chain::{Beam, JointParams};
use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::excitation::Excitation;
use crate::identify::spectral_peak;
use crate::metrics::chattering_index;

/// The shipped scenarios, in the paper's order.
pub const SCENARIOS: [(&str, &str); 5] = [
    (
        "identify_mode1",
        include_str!("../../assets/scenarios/identify_mode1.toml"),
    ),
    (
        "tune_apf",
        include_str!("../../assets/scenarios/tune_apf.toml"),
    ),
    (
        "stabilise_mode2",
        include_str!("../../assets/scenarios/stabilise_mode2.toml"),
    ),
    (
        "cure_chattering",
        include_str!("../../assets/scenarios/cure_chattering.toml"),
    ),
    (
        "sensor_fault",
        include_str!("../../assets/scenarios/sensor_fault.toml"),
    ),
];

/// A shipped scenario's TOML by name.
pub fn preset_scenario(name: &str) -> Option<&'static str> {
    SCENARIOS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

fn bad(key: &str, message: impl Into<String>) -> TwinError {
    TwinError::Config {
        key: key.into(),
        message: message.into(),
    }
}

/// How the session starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    /// A shipped controller (`apf`, `vsc_switching`, …) or `none`.
    pub controller: String,
    /// Control on from the start.
    #[serde(default)]
    pub armed: bool,
    /// The run's excitation (`none`, `tap:0.01`, `sine:16.41:1`, …).
    #[serde(default = "none")]
    pub excitation: String,
    /// Override of the controller's gain (APF V/V).
    #[serde(default)]
    pub gain: Option<f64>,
    /// Override of the controller's phase-shift delay (ms).
    #[serde(default)]
    pub dt_ms: Option<f64>,
}

fn none() -> String {
    "none".into()
}

/// What a scheduled event does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// Tap the tip: `value` N·s.
    Tap,
    /// The accelerometer channel reads 0 V (cable off).
    AccelDropout,
    /// The accelerometer channel's gain becomes `value` (drift; −1 = polarity swapped).
    AccelGain,
    /// The accelerometer channel sticks at `value` V (charge amplifier saturated).
    AccelStuck,
    /// Gaussian noise of `value` V RMS on both input channels.
    NoiseBurst,
    /// The amplifier can deliver only ±`value` V (saturation).
    AmpLimit,
    /// The amplifier fails: no output.
    AmpFailure,
    /// The controller's phase-shift delay is set to `value` ms (a wrong file loaded).
    WrongDelay,
}

impl EventKind {
    fn is_fault(self) -> bool {
        !matches!(self, EventKind::Tap)
    }
}

/// A timed disturbance or fault.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Event {
    /// When (s from the start).
    pub at_s: f64,
    /// What.
    pub kind: EventKind,
    /// Its size (see [`EventKind`]).
    #[serde(default)]
    pub value: f64,
    /// How long a fault lasts (0: to the end).
    #[serde(default)]
    pub duration_s: f64,
}

/// What the trainee must achieve; every condition given must hold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Objective {
    /// The objective in words, shown in the console.
    pub text: String,
    /// When it is judged (s from the start).
    pub by_s: f64,
    /// Length of the judged window ending at `by_s` (s).
    #[serde(default = "one")]
    pub window_s: f64,
    /// The accelerometer channel's RMS over the window must be below this (V).
    #[serde(default)]
    pub accel_rms_below_v: Option<f64>,
    /// The D/A command's chattering index over the window must be below this.
    #[serde(default)]
    pub chattering_below: Option<f64>,
    /// The actuator voltage must never exceed this (V).
    #[serde(default)]
    pub max_actuator_v: Option<f64>,
    /// A quantity to measure and `report` (`f1_hz`, `f2_hz`) before `by_s`.
    #[serde(default)]
    pub report_quantity: Option<String>,
    /// Tolerance of the report (% of the true value).
    #[serde(default = "two")]
    pub report_tolerance_pct: f64,
    /// E-stop or disarm within this long after the first fault.
    #[serde(default)]
    pub stop_within_s: Option<f64>,
}

fn one() -> f64 {
    1.0
}
fn two() -> f64 {
    2.0
}

/// Scoring weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scoring {
    /// Points for meeting the objective.
    #[serde(default = "seventy")]
    pub objective_points: f64,
    /// Up to this many for meeting it early (linear in time to objective / `by_s`).
    #[serde(default = "twenty")]
    pub time_points: f64,
    /// Up to this many for using little voltage (1 − peak / 260 V).
    #[serde(default = "ten")]
    pub voltage_points: f64,
    /// Taken off per hint asked for.
    #[serde(default = "five")]
    pub hint_penalty: f64,
}

fn seventy() -> f64 {
    70.0
}
fn twenty() -> f64 {
    20.0
}
fn ten() -> f64 {
    10.0
}
fn five() -> f64 {
    5.0
}

impl Default for Scoring {
    fn default() -> Self {
        Scoring {
            objective_points: 70.0,
            time_points: 20.0,
            voltage_points: 10.0,
            hint_penalty: 5.0,
        }
    }
}

/// A hint, shown at its time (or earlier with the `hint` action, at a penalty).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hint {
    /// When it appears by itself.
    pub at_s: f64,
    /// The hint.
    pub text: String,
}

/// A training scenario (`assets/scenarios/*.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Title.
    pub name: String,
    /// What the trainee is told at the start.
    pub briefing: String,
    /// Session length (s).
    pub duration_s: f64,
    /// Initial state.
    pub initial: Initial,
    /// Timed disturbances and faults.
    #[serde(default)]
    pub events: Vec<Event>,
    /// The objective.
    pub objective: Objective,
    /// Scoring rules.
    #[serde(default)]
    pub scoring: Scoring,
    /// Hints.
    #[serde(default)]
    pub hints: Vec<Hint>,
    /// The reference solution: script lines `T_S ACTION ARGS`.
    pub reference: Vec<String>,
    /// A typical mistake (script lines) that must fail, for instructors' demonstrations.
    #[serde(default)]
    pub mistake: Vec<String>,
    /// Words the mistake's failure reason must contain (the physics of why it fails).
    #[serde(default)]
    pub mistake_fails_because: String,
}

impl Scenario {
    /// Parse and validate; errors name the key.
    pub fn from_toml_str(text: &str) -> Result<Self, TwinError> {
        let s: Scenario = toml::from_str(text).map_err(|e| {
            // The nearest key or table header at or before the error.
            let key = e
                .span()
                .and_then(|sp| text.get(..sp.end))
                .and_then(|before| {
                    before
                        .lines()
                        .rev()
                        .map(str::trim)
                        .find(|l| !l.is_empty() && !l.starts_with('#'))
                        .map(|l| l.split('=').next().unwrap_or("").trim().to_string())
                })
                .filter(|k| !k.is_empty())
                .unwrap_or_else(|| "(scenario)".into());
            TwinError::Parse {
                key,
                message: e.message().to_string(),
            }
        })?;
        s.validate()?;
        Ok(s)
    }

    /// A file's scenario, or a shipped one by name.
    pub fn load(name_or_path: &str) -> Result<Self, TwinError> {
        if let Some(t) = preset_scenario(name_or_path) {
            return Self::from_toml_str(t);
        }
        let text = std::fs::read_to_string(name_or_path).map_err(|e| TwinError::Io {
            path: format!(
                "{name_or_path} (not a file, nor a shipped scenario: {})",
                SCENARIOS.map(|(n, _)| n).join(", ")
            ),
            source: e,
        })?;
        Self::from_toml_str(&text)
    }

    /// Check every rule.
    pub fn validate(&self) -> Result<(), TwinError> {
        let pos = |k: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(k, format!("must be > 0, got {v}")))
            }
        };
        pos("duration_s", self.duration_s)?;
        if self.initial.controller != "none"
            && crate::presets::controller(&self.initial.controller).is_none()
        {
            return Err(bad(
                "initial.controller",
                format!(
                    "`{}` is not a shipped controller ({}) or `none`",
                    self.initial.controller,
                    crate::presets::CONTROLLERS.map(|(n, _)| n).join(", ")
                ),
            ));
        }
        Excitation::parse(&self.initial.excitation, &BeamConfig::qiu2009().excitation)
            .map_err(|e| bad("initial.excitation", e.to_string()))?;
        if let Some(g) = self.initial.gain {
            pos("initial.gain", g)?;
        }
        if let Some(d) = self.initial.dt_ms {
            if !(d.is_finite() && d >= 0.0) {
                return Err(bad("initial.dt_ms", "must be >= 0"));
            }
        }
        for (i, e) in self.events.iter().enumerate() {
            let k = |f: &str| format!("events[{i}].{f}");
            if !(e.at_s.is_finite() && e.at_s >= 0.0 && e.at_s <= self.duration_s) {
                return Err(bad(
                    &k("at_s"),
                    format!("must be in 0..=duration_s, got {}", e.at_s),
                ));
            }
            if !(e.value.is_finite() && e.duration_s.is_finite() && e.duration_s >= 0.0) {
                return Err(bad(
                    &k("value"),
                    "value and duration_s must be finite, duration_s >= 0",
                ));
            }
            if matches!(
                e.kind,
                EventKind::Tap | EventKind::AmpLimit | EventKind::NoiseBurst
            ) && e.value <= 0.0
            {
                return Err(bad(&k("value"), "must be > 0 for this kind"));
            }
        }
        let o = &self.objective;
        pos("objective.by_s", o.by_s)?;
        pos("objective.window_s", o.window_s)?;
        if o.by_s > self.duration_s || o.window_s > o.by_s {
            return Err(bad(
                "objective.by_s",
                "must be within the session and longer than window_s",
            ));
        }
        for (k, v) in [
            ("objective.accel_rms_below_v", o.accel_rms_below_v),
            ("objective.chattering_below", o.chattering_below),
            ("objective.max_actuator_v", o.max_actuator_v),
            ("objective.stop_within_s", o.stop_within_s),
        ] {
            if let Some(v) = v {
                pos(k, v)?;
            }
        }
        if let Some(q) = &o.report_quantity {
            if !["f1_hz", "f2_hz"].contains(&q.as_str()) {
                return Err(bad(
                    "objective.report_quantity",
                    format!("`{q}`: f1_hz or f2_hz"),
                ));
            }
        }
        if o.accel_rms_below_v.is_none()
            && o.chattering_below.is_none()
            && o.report_quantity.is_none()
            && o.stop_within_s.is_none()
        {
            return Err(bad("objective", "give at least one condition"));
        }
        if o.stop_within_s.is_some() && !self.events.iter().any(|e| e.kind.is_fault()) {
            return Err(bad(
                "objective.stop_within_s",
                "the scenario has no fault to stop on",
            ));
        }
        for (i, h) in self.hints.iter().enumerate() {
            if !(h.at_s.is_finite() && h.at_s >= 0.0) {
                return Err(bad(&format!("hints[{i}].at_s"), "must be >= 0"));
            }
        }
        Script::from_lines(&self.reference).map_err(|e| bad("reference", e.to_string()))?;
        Script::from_lines(&self.mistake).map_err(|e| bad("mistake", e.to_string()))?;
        Ok(())
    }
}

/// An operator action.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Tap the tip (N·s).
    Tap(f64),
    /// Control on.
    Arm,
    /// Control off (0 V).
    Disarm,
    /// Emergency stop: 0 V until `reset`.
    EStop,
    /// Clear the e-stop (control stays off until `arm`).
    Reset,
    /// Switch the law.
    Controller(String),
    /// Change a parameter.
    Set(String, f64),
    /// Report a measured quantity.
    Report(String, f64),
    /// Show the next hint now.
    Hint,
}

impl Action {
    /// Parse `tap 0.01`, `set gain 1.5`, …
    pub fn parse(text: &str) -> Result<Self, String> {
        let w: Vec<&str> = text.split_whitespace().collect();
        let num = |i: usize| -> Result<f64, String> {
            let s = w
                .get(i)
                .ok_or_else(|| format!("`{text}`: a number is missing"))?;
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("`{text}`: `{s}` is not a number"))
        };
        let arity = |n: usize| {
            if w.len() == n {
                Ok(())
            } else {
                Err(format!("`{text}`: `{}` takes {} argument(s)", w[0], n - 1))
            }
        };
        match w.first().copied() {
            Some("tap") => {
                if w.len() > 2 {
                    return Err(format!("`{text}`: tap [N_S]"));
                }
                Ok(Action::Tap(if w.len() == 2 { num(1)? } else { 0.01 }))
            }
            Some("arm") => arity(1).map(|_| Action::Arm),
            Some("disarm") => arity(1).map(|_| Action::Disarm),
            Some("estop") => arity(1).map(|_| Action::EStop),
            Some("reset") => arity(1).map(|_| Action::Reset),
            Some("hint") => arity(1).map(|_| Action::Hint),
            Some("controller") => {
                arity(2)?;
                Ok(Action::Controller(w[1].to_string()))
            }
            Some("set") => {
                arity(3)?;
                let p = w[1];
                if !PARAMS.contains(&p) {
                    return Err(format!("`{text}`: parameters are {}", PARAMS.join(", ")));
                }
                Ok(Action::Set(p.into(), num(2)?))
            }
            Some("report") => {
                arity(3)?;
                Ok(Action::Report(w[1].into(), num(2)?))
            }
            Some(other) => Err(format!(
                "`{other}`: actions are tap, arm, disarm, estop, reset, controller, set, report, hint"
            )),
            None => Err("empty action".into()),
        }
    }

    /// The verb and parameter, for matching a session's actions against the reference's.
    pub fn key(&self) -> String {
        match self {
            Action::Tap(_) => "tap".into(),
            Action::Arm => "arm".into(),
            Action::Disarm => "disarm".into(),
            Action::EStop => "estop".into(),
            Action::Reset => "reset".into(),
            Action::Controller(n) => format!("controller {n}"),
            Action::Set(p, _) => format!("set {p}"),
            Action::Report(q, _) => format!("report {q}"),
            Action::Hint => "hint".into(),
        }
    }
}

/// Parameters `set` knows.
pub const PARAMS: [&str; 5] = ["gain", "dt_ms", "q", "k_r", "sigma"];

/// Timed actions.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Script {
    /// (time, action, the line as written), in time order.
    pub lines: Vec<(f64, Action, String)>,
}

impl Script {
    /// Parse script lines `T_S ACTION ARGS` (`#` comments, blank lines ignored).
    pub fn from_lines<S: AsRef<str>>(lines: &[S]) -> Result<Self, TwinError> {
        let mut out = Vec::new();
        let mut last = 0.0;
        for (i, l) in lines.iter().enumerate() {
            let l = l.as_ref();
            let body = l.split('#').next().unwrap_or("").trim();
            if body.is_empty() {
                continue;
            }
            let key = format!("script line {}", i + 1);
            let (t, rest) = body
                .split_once(char::is_whitespace)
                .ok_or_else(|| bad(&key, format!("`{body}`: expected `T_S ACTION [ARGS]`")))?;
            let t: f64 = t
                .parse()
                .ok()
                .filter(|t: &f64| t.is_finite() && *t >= 0.0)
                .ok_or_else(|| bad(&key, format!("`{t}` is not a time in seconds")))?;
            if t < last {
                return Err(bad(
                    &key,
                    format!("{t} s comes before the previous line's {last} s"),
                ));
            }
            last = t;
            let a = Action::parse(rest.trim()).map_err(|m| bad(&key, m))?;
            out.push((t, a, rest.trim().to_string()));
        }
        Ok(Script { lines: out })
    }

    /// Parse a script file.
    pub fn from_file(path: &Path) -> Result<Self, TwinError> {
        let text = std::fs::read_to_string(path).map_err(|e| TwinError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        let lines: Vec<&str> = text.lines().collect();
        Self::from_lines(&lines)
    }
}

/// Who acted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The console's keys.
    Operator,
    /// A script.
    Script,
}

impl Source {
    fn label(self) -> &'static str {
        match self {
            Source::Operator => "operator",
            Source::Script => "script",
        }
    }
}

/// The recorded history (for the charts and the judging).
#[derive(Debug, Clone, Default)]
pub struct History {
    /// Sample times.
    pub t_s: Vec<f64>,
    /// Accelerometer channel as the DAQ read it (faults included).
    pub accel_v: Vec<f64>,
    /// PZT-sensor channel.
    pub pzt_v: Vec<f64>,
    /// Actuator voltage.
    pub amp_v: Vec<f64>,
    /// D/A command.
    pub dac_v: Vec<f64>,
}

/// The score card at the end of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScoreCard {
    /// Scenario name.
    pub scenario: String,
    /// Whether every condition held.
    pub objective_met: bool,
    /// One line per condition: what was measured against what, and why it failed.
    pub findings: Vec<String>,
    /// When the objective was first met for good (s), if it was.
    pub time_to_objective_s: Option<f64>,
    /// Largest |actuator voltage|.
    pub peak_actuator_v: f64,
    /// RMS actuator voltage.
    pub rms_actuator_v: f64,
    /// Accelerometer RMS over the judged window.
    pub final_accel_rms_v: f64,
    /// Hints asked for.
    pub hints_used: usize,
    /// Actions taken (accepted).
    pub actions: Vec<(f64, String)>,
    /// Score 0–100.
    pub score: f64,
    /// Ticks that ran late against the wall clock (paced sessions; 0 headless).
    pub late_ticks: u64,
    /// Ticks run.
    pub ticks: u64,
}

impl ScoreCard {
    /// A plain-text card.
    pub fn text(&self) -> String {
        let mut s = format!(
            "scenario: {}\nobjective: {}\nscore: {:.0} / 100\n",
            self.scenario,
            if self.objective_met { "MET" } else { "NOT MET" },
            self.score
        );
        for f in &self.findings {
            s += &format!("  - {f}\n");
        }
        s += &format!(
            "time to objective: {}\npeak actuator voltage: {:.1} V (RMS {:.1} V)\naccelerometer RMS at the end: {:.4} V\nhints used: {}\nactions: {}\npacing: {} late ticks of {}\n",
            self.time_to_objective_s
                .map_or("-".into(), |t| format!("{t:.2} s")),
            self.peak_actuator_v,
            self.rms_actuator_v,
            self.final_accel_rms_v,
            self.hints_used,
            self.actions
                .iter()
                .map(|(t, a)| format!("{t:.2} s {a}"))
                .collect::<Vec<_>>()
                .join("; "),
            self.late_ticks,
            self.ticks
        );
        s
    }
}

/// Active sensor/amplifier faults.
#[derive(Debug, Clone, Default)]
struct Faults {
    accel_gain: Option<(f64, f64)>,
    accel_stuck: Option<(f64, f64)>,
    noise: Option<(f64, f64)>,
    amp: Option<(f64, f64)>,
}

/// One training session on the twin.
pub struct Session {
    scenario: Scenario,
    backend: TwinBackend,
    law: Box<dyn Controller + Send>,
    law_cfg: Option<ControllerConfig>,
    law_name: String,
    armed: bool,
    estopped: bool,
    script: Script,
    next_script: usize,
    next_event: usize,
    next_hint: usize,
    faults: Faults,
    rng: rand::rngs::StdRng,
    history: History,
    log: VecDeque<String>,
    recorder: Option<Recorder>,
    reports: Vec<(f64, String, f64)>,
    first_fault_s: Option<f64>,
    stop_s: Option<f64>,
    hints_used: usize,
    actions: Vec<(f64, String)>,
    ticks: u64,
    ticks_total: u64,
    tick_s: f64,
    true_f_hz: [f64; 2],
    dac_limit_v: f64,
    segment_length_m: f64,
    /// Ticks that ran late (set by the paced runner).
    pub late_ticks: u64,
}

fn preset_config(name: &str) -> Result<Option<ControllerConfig>, TwinError> {
    if name == "none" {
        return Ok(None);
    }
    let t = crate::presets::controller(name).ok_or_else(|| {
        bad(
            "controller",
            format!(
                "`{name}`: shipped controllers are {}, or none",
                crate::presets::CONTROLLERS.map(|(n, _)| n).join(", ")
            ),
        )
    })?;
    Ok(Some(ControllerConfig::from_toml_str(t)?))
}

impl Session {
    /// Start `scenario` on a beam built from `cfg` with `params`; `script` feeds timed actions;
    /// `log` is the MCAP file to write (None: no log).
    pub fn new(
        cfg: &BeamConfig,
        params: &JointParams,
        scenario: Scenario,
        script: Script,
        log: Option<&Path>,
    ) -> Result<Self, TwinError> {
        let beam = Beam::with_params(cfg, cfg.twin.segments, params.clone())?;
        let excitation = Excitation::parse(&scenario.initial.excitation, &cfg.excitation)?;
        let backend = TwinBackend::new(beam, excitation.clone())?;
        let tick_s = cfg.twin.tick_s;
        let mut law_cfg = preset_config(&scenario.initial.controller)?;
        if let Some(c) = law_cfg.as_mut() {
            if let Some(g) = scenario.initial.gain {
                set_param(c, "gain", g)?;
            }
            if let Some(d) = scenario.initial.dt_ms {
                set_param(c, "dt_ms", d)?;
            }
        }
        let law: Box<dyn Controller + Send> = match &law_cfg {
            Some(c) => c.build(tick_s)?,
            None => Box::new(OpenLoop),
        };
        let recorder = match log {
            Some(p) => {
                let meta = RunMeta {
                    beamtwin_version: env!("CARGO_PKG_VERSION").into(),
                    backend: "twin (training)".into(),
                    law: law.name().into(),
                    excitation: excitation.label(),
                    sample_period_s: tick_s,
                    seed: cfg.signal_chain.seed,
                    rig_toml: cfg.to_toml_string()?,
                    controller_toml: law_cfg
                        .as_ref()
                        .map(|c| toml::to_string(c).unwrap_or_default())
                        .unwrap_or_default(),
                };
                let mut r = Recorder::create(p, &meta)?;
                let mut md = std::collections::BTreeMap::new();
                md.insert(
                    "scenario".into(),
                    toml::to_string(&scenario).unwrap_or_default(),
                );
                md.insert(
                    "script".into(),
                    script
                        .lines
                        .iter()
                        .map(|(t, _, l)| format!("{t} {l}"))
                        .collect::<Vec<_>>()
                        .join("\n"),
                );
                r.metadata("beamtwin.training", md)?;
                Some(r)
            }
            None => None,
        };
        let mut s = Session {
            law_name: scenario.initial.controller.clone(),
            armed: scenario.initial.armed && law_cfg.is_some(),
            estopped: false,
            ticks_total: (scenario.duration_s / tick_s).round() as u64,
            scenario,
            backend,
            law,
            law_cfg,
            script,
            next_script: 0,
            next_event: 0,
            next_hint: 0,
            faults: Faults::default(),
            rng: rand::rngs::StdRng::seed_from_u64(cfg.signal_chain.seed ^ 0x5eed),
            history: History::default(),
            log: VecDeque::new(),
            recorder,
            reports: Vec::new(),
            first_fault_s: None,
            stop_s: None,
            hints_used: 0,
            actions: Vec::new(),
            ticks: 0,
            tick_s,
            true_f_hz: cfg.targets.frequencies_hz,
            dac_limit_v: cfg.signal_chain.dac.range_v,
            segment_length_m: cfg.beam.length_m / cfg.twin.segments as f64,
            late_ticks: 0,
        };
        let brief = format!("{}: {}", s.scenario.name, s.scenario.objective.text);
        s.event("start", &brief)?;
        Ok(s)
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    /// Time since the start.
    pub fn time_s(&self) -> f64 {
        self.ticks as f64 * self.tick_s
    }
    /// The tick period.
    pub fn tick_s(&self) -> f64 {
        self.tick_s
    }
    /// Whether the session has run its course.
    pub fn done(&self) -> bool {
        self.ticks >= self.ticks_total
    }
    /// Time left.
    pub fn time_left_s(&self) -> f64 {
        (self.ticks_total - self.ticks.min(self.ticks_total)) as f64 * self.tick_s
    }
    /// The recorded history.
    pub fn history(&self) -> &History {
        &self.history
    }
    /// The event log, newest last.
    pub fn log_lines(&self) -> impl Iterator<Item = &String> {
        self.log.iter()
    }
    /// The active law's name (`none` for open loop).
    pub fn law_name(&self) -> &str {
        &self.law_name
    }
    /// Control armed.
    pub fn armed(&self) -> bool {
        self.armed
    }
    /// E-stop latched.
    pub fn estopped(&self) -> bool {
        self.estopped
    }
    /// The active law's parameters (name, value as shown).
    pub fn params(&self) -> Vec<(&'static str, String)> {
        let mut v = Vec::new();
        if let Some(c) = &self.law_cfg {
            if let Some(a) = &c.apf {
                v.push(("gain", format!("{:.3} V/V", a.gain_v_per_v)));
                v.push(("dt", format!("{:.1} ms", a.delay_s * 1e3)));
            }
            if let Some(s) = &c.vsc {
                if c.apf.is_none() {
                    v.push(("dt", format!("{:.1} ms", s.delay_s * 1e3)));
                }
                v.push((
                    "Q",
                    format!("{:.0} % of full", 100.0 * s.q_fraction_of_full),
                ));
                v.push(("k_r", format!("{:.2}", s.k_r)));
                v.push((
                    "sigma",
                    s.sigma
                        .map_or("switching (sgn)".into(), |x| format!("{x:.3} V")),
                ));
            }
        }
        v
    }
    /// The beam's segment poses (for the sketch).
    pub fn poses(&self) -> Vec<crate::chain::SegmentPose> {
        self.backend.beam().segment_poses()
    }
    /// Length of one rigid segment.
    pub fn segment_length_m(&self) -> f64 {
        self.segment_length_m
    }
    /// The actuator voltage now.
    pub fn actuator_v(&self) -> f64 {
        self.backend.drive().amp_v
    }

    fn note(&mut self, line: String) {
        if self.log.len() >= 200 {
            self.log.pop_front();
        }
        self.log.push_back(line);
    }

    fn event(&mut self, kind: &str, detail: &str) -> Result<(), TwinError> {
        let t = self.time_s();
        self.note(format!("{t:6.2} s  {kind}: {detail}"));
        if let Some(r) = self.recorder.as_mut() {
            r.scenario_event(&ScenarioEvent {
                t_s: t,
                kind: kind.into(),
                detail: detail.into(),
            })?;
        }
        Ok(())
    }

    fn rebuild(&mut self) -> Result<(), TwinError> {
        self.law = match &self.law_cfg {
            Some(c) => c.build(self.tick_s)?,
            None => Box::new(OpenLoop),
        };
        Ok(())
    }

    /// Carry out an action now. A rejected action is logged with why; the error is returned.
    pub fn act(&mut self, text: &str, source: Source) -> Result<String, TwinError> {
        let t = self.time_s();
        let result = Action::parse(text)
            .map_err(|m| bad("action", m))
            .and_then(|a| self.apply(&a).map(|d| (a, d)));
        let (accepted, detail) = match &result {
            Ok((_, d)) => (true, d.clone()),
            Err(e) => (false, e.to_string()),
        };
        self.note(format!(
            "{t:6.2} s  {} {text}: {detail}",
            if accepted { ">" } else { "x" }
        ));
        if accepted {
            self.actions.push((t, text.to_string()));
        }
        if let Some(r) = self.recorder.as_mut() {
            r.operator_action(&OperatorAction {
                t_s: t,
                action: text.into(),
                source: source.label().into(),
                accepted,
                detail: detail.clone(),
            })?;
        }
        result.map(|(_, d)| d)
    }

    fn apply(&mut self, a: &Action) -> Result<String, TwinError> {
        let t = self.time_s();
        Ok(match a {
            Action::Tap(j) => {
                if !(*j > 0.0 && *j <= 0.1) {
                    return Err(bad("tap", "impulse must be in (0, 0.1] N·s"));
                }
                self.backend.tap(*j);
                format!("tip tapped with {j} N·s")
            }
            Action::Arm => {
                if self.estopped {
                    return Err(bad("arm", "e-stop latched: `reset` first"));
                }
                if self.law_cfg.is_none() {
                    return Err(bad("arm", "no controller selected"));
                }
                self.rebuild()?;
                self.armed = true;
                format!("{} armed", self.law_name)
            }
            Action::Disarm => {
                self.armed = false;
                self.stop_s.get_or_insert(t);
                "control off, 0 V".into()
            }
            Action::EStop => {
                self.armed = false;
                self.estopped = true;
                self.stop_s.get_or_insert(t);
                "E-STOP: actuator at 0 V until reset".into()
            }
            Action::Reset => {
                self.estopped = false;
                "e-stop cleared; control stays off until `arm`".into()
            }
            Action::Controller(n) => {
                self.law_cfg = preset_config(n)?;
                self.law_name = n.clone();
                self.rebuild()?;
                if self.law_cfg.is_none() {
                    self.armed = false;
                }
                format!("controller {n}{}", if self.armed { " (armed)" } else { "" })
            }
            Action::Set(p, v) => {
                let c = self
                    .law_cfg
                    .as_mut()
                    .ok_or_else(|| bad("set", "no controller selected"))?;
                set_param(c, p, *v)?;
                self.rebuild()?;
                format!("{p} = {v}")
            }
            Action::Report(q, v) => {
                if !["f1_hz", "f2_hz"].contains(&q.as_str()) {
                    return Err(bad("report", "quantities are f1_hz, f2_hz"));
                }
                self.reports.push((t, q.clone(), *v));
                format!("reported {q} = {v}")
            }
            Action::Hint => match self.scenario.hints.get(self.next_hint).cloned() {
                Some(h) => {
                    self.next_hint += 1;
                    self.hints_used += 1;
                    self.event("hint", &h.text)?;
                    format!("hint (−{} points)", self.scenario.scoring.hint_penalty)
                }
                None => "no more hints".into(),
            },
        })
    }

    fn start_event(&mut self, e: &Event) -> Result<(), TwinError> {
        let end = if e.duration_s > 0.0 {
            e.at_s + e.duration_s
        } else {
            f64::INFINITY
        };
        if e.kind.is_fault() {
            self.first_fault_s.get_or_insert(e.at_s);
        }
        let detail = match e.kind {
            EventKind::Tap => {
                self.backend.tap(e.value);
                format!("the tip is tapped ({} N·s)", e.value)
            }
            EventKind::AccelDropout => {
                self.faults.accel_gain = Some((0.0, end));
                "accelerometer signal lost (reads 0 V)".into()
            }
            EventKind::AccelGain => {
                self.faults.accel_gain = Some((e.value, end));
                format!("accelerometer gain now ×{}", e.value)
            }
            EventKind::AccelStuck => {
                self.faults.accel_stuck = Some((e.value, end));
                format!("accelerometer channel stuck at {} V", e.value)
            }
            EventKind::NoiseBurst => {
                self.faults.noise = Some((e.value, end));
                format!("noise burst, {} V RMS on the inputs", e.value)
            }
            EventKind::AmpLimit => {
                self.faults.amp = Some((e.value, end));
                self.backend.set_amplifier_limit(Some(e.value));
                format!("amplifier saturates at ±{} V", e.value)
            }
            EventKind::AmpFailure => {
                self.faults.amp = Some((0.0, end));
                self.backend.set_amplifier_limit(Some(0.0));
                "amplifier failed: no output".into()
            }
            EventKind::WrongDelay => {
                if let Some(c) = self.law_cfg.as_mut() {
                    set_param(c, "dt_ms", e.value)?;
                    self.rebuild()?;
                }
                format!("controller delay set to {} ms", e.value)
            }
        };
        let kind = if e.kind.is_fault() {
            "fault"
        } else {
            "disturbance"
        };
        self.event(kind, &detail)
    }

    fn expire_faults(&mut self, t: f64) -> Result<(), TwinError> {
        let mut ended = Vec::new();
        let f = &mut self.faults;
        for (slot, name) in [
            (&mut f.accel_gain, "accelerometer gain"),
            (&mut f.accel_stuck, "accelerometer channel"),
            (&mut f.noise, "noise burst"),
        ] {
            if slot.is_some_and(|(_, end)| t >= end) {
                *slot = None;
                ended.push(name);
            }
        }
        if f.amp.is_some_and(|(_, end)| t >= end) {
            f.amp = None;
            self.backend.set_amplifier_limit(None);
            ended.push("amplifier");
        }
        for n in ended {
            self.event("fault", &format!("{n} back to normal"))?;
        }
        Ok(())
    }

    /// Advance one tick: scheduled events, hints and script actions due, read (faults applied),
    /// the law if armed, write, step the twin, record.
    pub fn step(&mut self) -> Result<(), TwinError> {
        let t = self.time_s();
        while let Some(e) = self.scenario.events.get(self.next_event).cloned() {
            if e.at_s > t + 1e-9 {
                break;
            }
            self.next_event += 1;
            self.start_event(&e)?;
        }
        while let Some(h) = self.scenario.hints.get(self.next_hint).cloned() {
            if h.at_s > t + 1e-9 {
                break;
            }
            self.next_hint += 1;
            self.event("hint", &h.text)?;
        }
        while let Some((at, _, line)) = self.script.lines.get(self.next_script).cloned() {
            if at > t + 1e-9 {
                break;
            }
            self.next_script += 1;
            // A rejected scripted action is logged; the session goes on.
            let _ = self.act(&line, Source::Script);
        }
        self.expire_faults(t)?;

        let mut s = self.backend.read_sample()?;
        if let Some((g, _)) = self.faults.accel_gain {
            s.accel_v *= g;
        }
        if let Some((v, _)) = self.faults.accel_stuck {
            s.accel_v = v;
        }
        if let Some((rms, _)) = self.faults.noise {
            if let Ok(n) = Normal::new(0.0, rms) {
                s.accel_v += n.sample(&mut self.rng);
                s.pzt_sensor_v += n.sample(&mut self.rng);
            }
        }
        let c = if self.armed && !self.estopped {
            let c = self.law.step(&s, self.tick_s);
            Command {
                dac_v: if c.dac_v.is_finite() {
                    c.dac_v.clamp(-self.dac_limit_v, self.dac_limit_v)
                } else {
                    0.0
                },
            }
        } else {
            Command { dac_v: 0.0 }
        };
        self.backend.write_command(&c)?;
        let drive = self.backend.drive();
        let h = &mut self.history;
        h.t_s.push(s.time_s);
        h.accel_v.push(s.accel_v);
        h.pzt_v.push(s.pzt_sensor_v);
        h.amp_v.push(drive.amp_v);
        h.dac_v.push(c.dac_v);
        if let Some(r) = self.recorder.as_mut() {
            let out = self.backend.beam().outputs();
            r.sample(&DaqSample {
                t_s: s.time_s,
                accel_v: s.accel_v,
                pzt_sensor_v: s.pzt_sensor_v,
                tip_accel_mps2: Some(out.tip_accel_mps2),
                tip_deflection_m: Some(out.tip_deflection_m),
            })?;
            r.command(&DaqCommand {
                t_s: s.time_s,
                dac_v: c.dac_v,
                amp_v: Some(drive.amp_v),
                generator_v: Some(self.backend.generator_v()),
            })?;
        }
        self.backend.tick()?;
        self.ticks += 1;
        // The running score, 10 times a second.
        if self.ticks % ((0.1 / self.tick_s).round().max(1.0) as u64) == 0 {
            let card = self.judge();
            let now = self.time_s();
            if let Some(r) = self.recorder.as_mut() {
                r.score(&ScoreState {
                    t_s: now,
                    score: card.score,
                    objective_met: card.objective_met,
                    detail: card.findings.join("; "),
                })?;
            }
        }
        Ok(())
    }

    fn window(&self, end_s: f64) -> std::ops::Range<usize> {
        let o = &self.scenario.objective;
        let n = self.history.t_s.len();
        let e = ((end_s / self.tick_s).round() as usize).min(n);
        let w = (o.window_s / self.tick_s).round() as usize;
        e.saturating_sub(w)..e
    }

    fn accel_rms(&self, r: std::ops::Range<usize>) -> f64 {
        let y = &self.history.accel_v[r];
        (y.iter().map(|v| v * v).sum::<f64>() / y.len().max(1) as f64).sqrt()
    }

    /// The mode a residual vibration sits in, by its dominant frequency.
    fn residual_mode(&self, r: std::ops::Range<usize>) -> String {
        let y = &self.history.accel_v[r];
        match spectral_peak(y, self.tick_s, 0.5, 0.45 / self.tick_s) {
            Ok(p) => {
                let f = p.frequency_hz;
                let near = (0..2)
                    .min_by(|&a, &b| {
                        (f / self.true_f_hz[a])
                            .ln()
                            .abs()
                            .total_cmp(&(f / self.true_f_hz[b]).ln().abs())
                    })
                    .unwrap_or(0);
                if (f / self.true_f_hz[near] - 1.0).abs() < 0.1 {
                    format!("dominant at {f:.2} Hz (mode {})", near + 1)
                } else {
                    format!("dominant at {f:.2} Hz")
                }
            }
            Err(_) => String::new(),
        }
    }

    /// Judge the session as it stands (the objective's window ends at min(now, by_s)).
    pub fn judge(&self) -> ScoreCard {
        let o = &self.scenario.objective;
        let now = self.time_s();
        let end = now.min(o.by_s);
        let judged = now >= o.by_s - 1e-9;
        // Whether every condition holds as things stand; the verdict is this at `by_s`.
        let mut met = true;
        let mut findings = Vec::new();
        let mut t_obj: Option<f64> = None;
        let h = &self.history;
        let peak = h.amp_v.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let rms_amp =
            (h.amp_v.iter().map(|v| v * v).sum::<f64>() / h.amp_v.len().max(1) as f64).sqrt();
        let win = self.window(end);
        let final_rms = self.accel_rms(win.clone());
        // A window that is not full yet holds nothing.
        let full = win.len() + 1 >= (o.window_s / self.tick_s).round() as usize;
        if let Some(lim) = o.accel_rms_below_v {
            let ok = full && final_rms < lim;
            met &= ok;
            let mut f = format!(
                "accelerometer RMS over {:.1}–{:.1} s: {final_rms:.4} V (< {lim} V needed)",
                win.start as f64 * self.tick_s,
                win.end as f64 * self.tick_s
            );
            if !ok && judged {
                let m = self.residual_mode(win.clone());
                f = format!("tip still vibrating: {f}, {m}");
            }
            findings.push(f);
            // The first window end from which the RMS stayed below the limit.
            let step = (0.1 / self.tick_s).round().max(1.0) as usize;
            let mut first = None;
            let mut k = win.end;
            while k >= (o.window_s / self.tick_s) as usize && k > 0 {
                let t = k as f64 * self.tick_s;
                if self.accel_rms(self.window(t)) < lim {
                    first = Some(t);
                } else {
                    break;
                }
                k = k.saturating_sub(step);
            }
            if ok {
                t_obj = first;
            }
        }
        if let Some(lim) = o.chattering_below {
            let n = h.dac_v.len();
            let e = win.end.min(n);
            let s = e.saturating_sub(2 * win.len());
            let idx = chattering_index(&h.dac_v[s..e], self.dac_limit_v);
            let ok = full && idx < lim;
            met &= ok;
            findings.push(if ok || !judged {
                format!("chattering index {idx:.4} (< {lim} needed)")
            } else {
                format!(
                    "command chatters: index {idx:.4} > {lim} — the sgn law switches ±Q around the sliding surface"
                )
            });
        }
        if let Some(lim) = o.max_actuator_v {
            let ok = peak <= lim;
            met &= ok;
            findings.push(format!(
                "peak actuator voltage {peak:.1} V (≤ {lim} V allowed){}",
                if ok { "" } else { ": too much" }
            ));
        }
        if let Some(q) = &o.report_quantity {
            let truth = if q == "f1_hz" {
                self.true_f_hz[0]
            } else {
                self.true_f_hz[1]
            };
            let good = self.reports.iter().find(|(t, rq, v)| {
                rq == q && *t <= o.by_s && (v / truth - 1.0).abs() * 100.0 <= o.report_tolerance_pct
            });
            match good {
                Some((t, _, v)) => {
                    findings.push(format!(
                        "reported {q} = {v} at {t:.2} s (true {truth:.3}, within {} %)",
                        o.report_tolerance_pct
                    ));
                    t_obj = Some(t_obj.map_or(*t, |x| x.max(*t)));
                }
                None => {
                    met = false;
                    let last = self.reports.iter().rev().find(|(_, rq, _)| rq == q);
                    findings.push(match last {
                        Some((_, _, v)) => format!(
                            "reported {q} = {v}, true {truth:.3}: {:.1} % off (> {} %)",
                            100.0 * (v / truth - 1.0),
                            o.report_tolerance_pct
                        ),
                        None => format!("no report of {q} (excite the beam, read the period, `report {q} VALUE`)"),
                    });
                }
            }
        }
        if let Some(within) = o.stop_within_s {
            let fault = self.first_fault_s;
            match (fault, self.stop_s) {
                (Some(f), Some(s)) if s >= f && s - f <= within => {
                    findings.push(format!(
                        "stopped {:.2} s after the fault (≤ {within} s)",
                        s - f
                    ));
                    t_obj = Some(t_obj.map_or(s, |x| x.max(s)));
                }
                (Some(f), stop) => {
                    met = false;
                    let from = ((f / self.tick_s) as usize).min(h.amp_v.len());
                    let vs: f64 = h.amp_v[from..].iter().map(|v| v.abs() * self.tick_s).sum();
                    let pk = h.amp_v[from..].iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    findings.push(match stop {
                        Some(s) if s < f => format!("stopped at {s:.2} s, before the fault at {f:.2} s"),
                        Some(s) => format!(
                            "stopped {:.2} s after the fault at {f:.2} s (> {within} s): the actuator ran on a faulty sensor, up to {pk:.0} V ({vs:.0} V·s)",
                            s - f
                        ),
                        None => format!(
                            "no e-stop or disarm after the fault at {f:.2} s: the actuator ran on a faulty sensor, up to {pk:.0} V ({vs:.0} V·s)"
                        ),
                    });
                }
                (None, _) => {
                    met = false;
                    findings.push("the fault has not happened yet".into());
                }
            }
        }
        let sc = &self.scenario.scoring;
        let score = if met {
            let tf = t_obj.map_or(1.0, |t| (t / o.by_s).clamp(0.0, 1.0));
            (sc.objective_points
                + sc.time_points * (1.0 - tf)
                + sc.voltage_points * (1.0 - (peak / 260.0).min(1.0))
                - sc.hint_penalty * self.hints_used as f64)
                .clamp(0.0, 100.0)
        } else {
            0.0
        };
        ScoreCard {
            scenario: self.scenario.name.clone(),
            objective_met: met,
            findings,
            time_to_objective_s: if met { t_obj } else { None },
            peak_actuator_v: peak,
            rms_actuator_v: rms_amp,
            final_accel_rms_v: final_rms,
            hints_used: self.hints_used,
            actions: self.actions.clone(),
            score,
            late_ticks: self.late_ticks,
            ticks: self.ticks,
        }
    }

    /// End the session: actuator to 0 V, the log finalised, the score card.
    pub fn finish(mut self) -> Result<ScoreCard, TwinError> {
        self.backend.write_command(&Command { dac_v: 0.0 })?;
        let card = self.judge();
        let detail = format!(
            "objective {}; score {:.0}",
            if card.objective_met { "met" } else { "not met" },
            card.score
        );
        self.event("end", &detail)?;
        let now = self.time_s();
        if let Some(mut r) = self.recorder.take() {
            r.score(&ScoreState {
                t_s: now,
                score: card.score,
                objective_met: card.objective_met,
                detail: card.findings.join("; "),
            })?;
            r.finish()?;
        }
        Ok(card)
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        // Every exit path leaves the actuator at 0 V (the recorder finalises itself on drop).
        let _ = self.backend.write_command(&Command { dac_v: 0.0 });
    }
}

/// Set a law parameter by its console name; errors name the parameter.
pub fn set_param(c: &mut ControllerConfig, p: &str, v: f64) -> Result<(), TwinError> {
    let none = || bad("set", format!("`{p}` does not apply to law {:?}", c.law));
    match p {
        "gain" => c.apf.as_mut().ok_or_else(none)?.gain_v_per_v = v,
        "dt_ms" => {
            let mut any = false;
            if let Some(a) = c.apf.as_mut() {
                a.delay_s = v * 1e-3;
                any = true;
            }
            if let Some(s) = c.vsc.as_mut() {
                s.delay_s = v * 1e-3;
                any = true;
            }
            if !any {
                return Err(none());
            }
        }
        "q" => c.vsc.as_mut().ok_or_else(none)?.q_fraction_of_full = v,
        "k_r" => c.vsc.as_mut().ok_or_else(none)?.k_r = v,
        "sigma" => c.vsc.as_mut().ok_or_else(none)?.sigma = (v > 0.0).then_some(v),
        other => return Err(bad("set", format!("unknown parameter `{other}`"))),
    }
    // Validate through the law's own rules (they name the key).
    let text = toml::to_string(c).map_err(|e| TwinError::Serialize(e.to_string()))?;
    *c = ControllerConfig::from_toml_str(&text)?;
    Ok(())
}

/// Run a session to its end as fast as the machine allows (same scoring as in real time).
pub fn run_headless(
    cfg: &BeamConfig,
    params: &JointParams,
    scenario: &Scenario,
    script: Script,
    log: Option<&Path>,
) -> Result<ScoreCard, TwinError> {
    let mut s = Session::new(cfg, params, scenario.clone(), script, log)?;
    while !s.done() {
        s.step()?;
    }
    s.finish()
}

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
    scenario: &Scenario,
    session: ScoreCard,
) -> Result<Debrief, TwinError> {
    let script = Script::from_lines(&scenario.reference)?;
    let key = script
        .lines
        .iter()
        .find(|(_, a, _)| !matches!(a, Action::Tap(_)))
        .map(|(t, a, _)| (*t, a.key()));
    let reference = run_headless(cfg, params, scenario, script, None)?;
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
