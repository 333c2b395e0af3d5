//! One training session: the scenario run tick by tick on the twin, actions, events, faults,
//! the recorded history and the log.

use std::collections::VecDeque;
use std::path::Path;

use controller::{Command, Controller, ControllerConfig, OpenLoop};
use hw::log::{OperatorAction, Recorder, RunMeta, ScenarioEvent, ScoreState};
use hw::log::{TickMessages, Trace};
use hw::safety::SafetyLimits;
use hw::{Backend, Ticker};

use super::*;
use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::backend::TwinBackend;
use crate::model::excitation::Excitation;
use crate::model::{Beam, JointParams};

/// The law, or 0 V when the session has it off (disarmed or e-stopped): what the loop steps.
struct Gate<'a> {
    law: &'a mut (dyn Controller + Send),
    on: bool,
}

impl Controller for Gate<'_> {
    fn name(&self) -> &str {
        self.law.name()
    }
    fn step(&mut self, sample: &controller::Sample, dt_s: f64) -> Command {
        if self.on {
            self.law.step(sample, dt_s)
        } else {
            Command { dac_v: 0.0 }
        }
    }
    fn reset(&mut self) {
        self.law.reset()
    }
    fn internals(&self) -> controller::Internals {
        self.law.internals()
    }
}

/// One training session on the twin.
pub struct Session {
    pub(super) scenario: Scenario,
    pub(super) backend: FaultyDaq<TwinBackend>,
    pub(super) ticker: Option<Ticker>,
    pub(super) law: Box<dyn Controller + Send>,
    pub(super) law_cfg: Option<ControllerConfig>,
    pub(super) law_name: String,
    pub(super) armed: bool,
    pub(super) estopped: bool,
    pub(super) script: Script,
    pub(super) next_script: usize,
    pub(super) next_event: usize,
    pub(super) next_hint: usize,
    pub(super) history: Trace,
    pub(super) log: VecDeque<String>,
    pub(super) recorder: Option<Recorder>,
    pub(super) reports: Vec<(f64, String, f64)>,
    pub(super) first_fault_s: Option<f64>,
    pub(super) stop_s: Option<f64>,
    pub(super) hints_used: usize,
    pub(super) actions: Vec<(f64, String)>,
    pub(super) ticks: u64,
    pub(super) ticks_total: u64,
    pub(super) tick_s: f64,
    pub(super) true_f_hz: [f64; 2],
    pub(super) amp_gain: f64,
    pub(super) dac_limit_v: f64,
    pub(super) segment_length_m: f64,
    /// Ticks that ran late (set by the paced runner).
    pub late_ticks: u64,
}

/// The law a name selects (`none`, a shipped controller or a controller file), through the one
/// resolver, as the configuration a session edits.
fn law_config(name: &str) -> Result<Option<ControllerConfig>, TwinError> {
    Ok(crate::config::resolve(name)?.map(|c| c.config))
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
        let backend = FaultyDaq::new(
            TwinBackend::new(beam, excitation.clone())?,
            cfg.signal_chain.seed ^ 0x5eed,
        );
        // The D/A's range bounds every command (the law clamps to its own limit first).
        let ticker = Ticker::new(
            &backend,
            SafetyLimits {
                dac_limit_v: cfg.signal_chain.dac.range_v,
                slew_v_per_s: f64::INFINITY,
            },
            false,
        );
        let tick_s = cfg.twin.tick_s;
        let mut law_cfg = law_config(&scenario.initial.controller)?;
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
            ticker: Some(ticker),
            law,
            law_cfg,
            script,
            next_script: 0,
            next_event: 0,
            next_hint: 0,
            history: Trace::default(),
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
            amp_gain: cfg.signal_chain.amplifier.gain,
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
    pub fn history(&self) -> &Trace {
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
    pub fn poses(&self) -> Vec<hw::log::Pose> {
        self.backend.inner().beam().segment_poses()
    }
    /// Length of one rigid segment.
    pub fn segment_length_m(&self) -> f64 {
        self.segment_length_m
    }
    /// The actuator voltage now.
    pub fn actuator_v(&self) -> f64 {
        self.backend.inner().drive().amp_v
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
                self.backend.inner_mut().tap(*j);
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
                self.law_cfg = law_config(n)?;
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
                self.backend.inner_mut().tap(e.value);
                format!("the tip is tapped ({} N·s)", e.value)
            }
            EventKind::AccelDropout => {
                self.backend.faults.accel_gain = Some((0.0, end));
                "accelerometer signal lost (reads 0 V)".into()
            }
            EventKind::AccelGain => {
                self.backend.faults.accel_gain = Some((e.value, end));
                format!("accelerometer gain now ×{}", e.value)
            }
            EventKind::AccelStuck => {
                self.backend.faults.accel_stuck = Some((e.value, end));
                format!("accelerometer channel stuck at {} V", e.value)
            }
            EventKind::NoiseBurst => {
                self.backend.faults.noise = Some((e.value, end));
                format!("noise burst, {} V RMS on the inputs", e.value)
            }
            EventKind::AmpLimit => {
                self.backend.faults.amp = Some((e.value, end));
                self.backend.inner_mut().set_amplifier_limit(Some(e.value));
                format!("amplifier saturates at ±{} V", e.value)
            }
            EventKind::AmpFailure => {
                self.backend.faults.amp = Some((0.0, end));
                self.backend.inner_mut().set_amplifier_limit(Some(0.0));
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
        let f = &mut self.backend.faults;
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
            self.backend.inner_mut().set_amplifier_limit(None);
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

        let mut gate = Gate {
            law: self.law.as_mut(),
            on: self.armed && !self.estopped,
        };
        let ticker = self
            .ticker
            .as_mut()
            .ok_or_else(|| bad("session", "already finished"))?;
        let (trace, recorder) = (&mut self.history, &mut self.recorder);
        let shape_every = ((0.02 / self.tick_s).round() as u64).max(1);
        let (k, amp_gain) = (self.ticks, self.amp_gain);
        let mut log_error = None;
        ticker.tick(&mut self.backend, &mut gate, |b, l, tick| {
            let probes = b.probes();
            trace.push(tick, &probes, amp_gain);
            if let Some(r) = recorder.as_mut().filter(|_| log_error.is_none()) {
                let shape = (k % shape_every == 0).then(|| b.shape()).flatten();
                let m = TickMessages::new(tick, &probes, l.name(), &l.internals(), false, shape);
                if let Err(e) = r.tick(&m) {
                    log_error = Some(e);
                }
            }
        })?;
        if let Some(e) = log_error {
            return Err(e.into());
        }
        self.ticks += 1;
        // The running score, 10 times a second.
        if self.ticks % ((0.1 / self.tick_s).round().max(1.0) as u64) == 0 {
            let card = self.judge();
            self.log_score(&card)?;
        }
        Ok(())
    }

    /// End the session: actuator to 0 V, the log finalised, the score card.
    pub fn finish(mut self) -> Result<ScoreCard, TwinError> {
        if let Some(t) = self.ticker.take() {
            t.finish(&mut self.backend)?;
        }
        let card = self.judge();
        let detail = format!(
            "objective {}; score {:.0}",
            if card.objective_met { "met" } else { "not met" },
            card.score
        );
        self.event("end", &detail)?;
        self.log_score(&card)?;
        if let Some(r) = self.recorder.take() {
            r.finish()?;
        }
        Ok(card)
    }

    /// The score as it stands, on `/score`.
    fn log_score(&mut self, card: &ScoreCard) -> Result<(), TwinError> {
        let t_s = self.time_s();
        if let Some(r) = self.recorder.as_mut() {
            r.score(&ScoreState {
                t_s,
                score: card.score,
                objective_met: card.objective_met,
                detail: card.findings.join("; "),
            })?;
        }
        Ok(())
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
