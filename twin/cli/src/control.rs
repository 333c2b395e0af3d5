//! The operator's hand on a running law (#15), shared by the live view's WebSocket parameters
//! and the run console's keys, so both see and make the same changes: the law's gains (`gain`,
//! `dt_ms`, `q`, `k_r`, `sigma`, as the training console names them; `ppf_gain_1`, `ppf_gain_2`
//! for PPF's filters; `gain`, the output gain, for a state-space law), `armed` and `estop` (the
//! console's rules: e-stop latches 0 V and disarms; arming is refused while it is latched).
//! A change is validated like a config edit — out of range is refused with the reason, never
//! applied half — built into a new law here and handed to the loop, which takes it at the next
//! tick boundary, carrying the running law's state (bumpless: no restart from rest); every
//! change, accepted or refused, becomes an `/operator/action` with its source. Changes from the network are refused unless `--live-control` was given.

use std::sync::{Arc, Mutex};

use twin::runs::live_law::LawSlot;
use twin::train::OperatorAction;

/// Where a change came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// A WebSocket viewer (Foxglove's parameter panel).
    Live,
    /// The run console's keys.
    Console,
}

impl Source {
    fn name(self) -> &'static str {
        match self {
            Source::Live => "live",
            Source::Console => "console",
        }
    }
}

/// A parameter's value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A gain, a delay (ms), a fraction.
    Number(f64),
    /// `armed`, `estop`.
    Bool(bool),
    /// Anything else a viewer sent (refused), as it was shown.
    Other(String),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Number(v) => write!(f, "{v}"),
            Value::Bool(b) => write!(f, "{b}"),
            Value::Other(s) => write!(f, "{s}"),
        }
    }
}

/// The running law's parameters, arm state and the changes made to them.
pub struct Control {
    live_enabled: bool,
    config: Mutex<Option<controller::ControllerConfig>>,
    slot: Arc<LawSlot>,
    tick_s: f64,
    actions: Mutex<Vec<OperatorAction>>,
    refusals: Mutex<Refusals>,
}

/// At most this many refused changes from the network go on record per second; the rest are
/// counted and recorded as one line when the next second starts (#24: a viewer's flood of bad
/// sets grew a log by 47 MB in a second).
pub const REFUSALS_RECORDED_PER_S: u32 = 10;

/// The longest name or value text of a change put on record (characters; longer is cut, with
/// the length said).
pub const RECORDED_TEXT_CHARS: usize = 64;

/// Whether the second of refusals that began at `start_s` is over at `t_s` (also when the
/// times are not comparable: a new second starts).
fn second_over(t_s: f64, start_s: f64) -> bool {
    (t_s - start_s).partial_cmp(&1.0) != Some(std::cmp::Ordering::Less)
}

/// The network's refused changes in the current second.
#[derive(Default)]
struct Refusals {
    window_start_s: f64,
    recorded: u32,
    suppressed: u64,
}

/// Text a viewer sent, made safe to record and print: control characters escaped, at most
/// [`RECORDED_TEXT_CHARS`] characters kept.
pub fn bounded_text(s: &str) -> String {
    hw::text::printable(s, RECORDED_TEXT_CHARS)
}

/// A law's own message about a change, bounded like a viewer's text but longer (it may quote
/// the viewer's value).
fn bounded_detail(s: &str) -> String {
    hw::text::printable(s, 4 * RECORDED_TEXT_CHARS)
}

/// The parameters a law has, with their values.
fn law_parameters(c: &controller::ControllerConfig) -> Vec<(&'static str, f64)> {
    let mut v = Vec::new();
    if let Some(a) = &c.apf {
        v.push(("gain", a.gain_v_per_v));
        v.push(("dt_ms", a.delay_s * 1e3));
    }
    if let Some(s) = &c.vsc {
        if c.apf.is_none() {
            v.push(("dt_ms", s.delay_s * 1e3));
        }
        v.push(("q", s.q_fraction_of_full));
        v.push(("k_r", s.k_r));
        // The boundary layer belongs to the saturated law only (the switching law has none).
        if c.law == controller::Law::VscSaturated {
            v.push(("sigma", s.sigma.unwrap_or(0.0)));
        }
    }
    if let (controller::Law::StateSpace, Some(s)) = (c.law, &c.state_space) {
        v.push(("gain", s.gain));
    }
    if let Some(p) = &c.ppf {
        for (name, f) in ["ppf_gain_1", "ppf_gain_2"].into_iter().zip(&p.filter) {
            v.push((name, f.gain_v_per_v));
        }
    }
    v
}

impl Control {
    /// The parameters of `law` (`None`: open loop, only arm and e-stop) at tick `tick_s`;
    /// `live_enabled`: `--live-control` (changes from the network allowed).
    pub fn new(
        law: Option<controller::ControllerConfig>,
        tick_s: f64,
        live_enabled: bool,
    ) -> Arc<Control> {
        Arc::new(Control {
            live_enabled,
            config: Mutex::new(law),
            slot: Arc::new(LawSlot::default()),
            tick_s,
            actions: Mutex::new(Vec::new()),
            refusals: Mutex::new(Refusals::default()),
        })
    }

    /// Whether changes from the network are allowed (`--live-control`).
    pub fn live_enabled(&self) -> bool {
        self.live_enabled
    }

    /// Where the new laws, arm/disarm and e-stop go (the run's law slot).
    pub fn slot(&self) -> Arc<LawSlot> {
        self.slot.clone()
    }

    /// The actions since the last call.
    pub fn take_actions(&self) -> Vec<OperatorAction> {
        // A second after a flood of refusals, their count goes on record even if nothing
        // else happens.
        let t_s = self.slot.now_s();
        let flush = self
            .refusals
            .lock()
            .is_ok_and(|f| f.suppressed > 0 && second_over(t_s, f.window_start_s));
        if flush {
            self.note_suppressed(t_s);
        }
        self.actions
            .lock()
            .map(|mut a| std::mem::take(&mut *a))
            .unwrap_or_default()
    }

    /// Every parameter with its value: the law's, then `armed` and `estop`.
    pub fn values(&self) -> Vec<(&'static str, Value)> {
        let mut v: Vec<(&'static str, Value)> = self
            .config
            .lock()
            .ok()
            .and_then(|c| c.as_ref().map(law_parameters))
            .unwrap_or_default()
            .into_iter()
            .map(|(n, x)| (n, Value::Number(x)))
            .collect();
        v.push(("armed", Value::Bool(self.slot.armed())));
        v.push(("estop", Value::Bool(self.slot.estopped())));
        v
    }

    /// The current value of a number parameter.
    pub fn number(&self, name: &str) -> Option<f64> {
        self.values().into_iter().find_map(|(n, v)| match v {
            Value::Number(x) if n == name => Some(x),
            _ => None,
        })
    }

    /// Set `name` to `value` from `source`: what it did, or why not; on record either way.
    pub fn set(&self, name: &str, value: Value, source: Source) -> Result<String, String> {
        // The value of a name that is no parameter is not on record: it could be anything a
        // viewer typed, a mistyped `token` among them.
        let known = self.values().iter().any(|(n, _)| *n == name);
        let shown = if known {
            format!(
                "set {} {}",
                bounded_text(name),
                bounded_text(&value.to_string())
            )
        } else {
            format!("set {} (value not recorded)", bounded_text(name))
        };
        let r = self.apply(name, value, source);
        self.note(&shown, source, r.clone());
        r
    }

    /// Start a new second of refusals at `t_s`, putting the last one's uncounted refusals on
    /// record as one line.
    fn note_suppressed(&self, t_s: f64) {
        let n = match self.refusals.lock() {
            Ok(mut f) => {
                std::mem::replace(
                    &mut *f,
                    Refusals {
                        window_start_s: t_s,
                        ..Refusals::default()
                    },
                )
                .suppressed
            }
            Err(_) => return,
        };
        if n == 0 {
            return;
        }
        if let Ok(mut a) = self.actions.lock() {
            a.push(OperatorAction {
                t_s,
                action: "refused changes not recorded one by one".into(),
                source: Source::Live.name().into(),
                accepted: false,
                detail: format!(
                    "{n} more changes from the network were refused in the last second (at most {REFUSALS_RECORDED_PER_S} a second are recorded)"
                ),
            });
        }
    }

    /// Put `action` from `source` on record with its outcome (what it did, or why not); the
    /// network's refusals at most [`REFUSALS_RECORDED_PER_S`] a second, the rest counted.
    pub fn note(&self, action: &str, source: Source, outcome: Result<String, String>) {
        let t_s = self.slot.now_s();
        if source == Source::Live {
            let new_second = self
                .refusals
                .lock()
                .is_ok_and(|f| second_over(t_s, f.window_start_s));
            if new_second {
                self.note_suppressed(t_s);
            }
            let Ok(mut f) = self.refusals.lock() else {
                return;
            };
            if outcome.is_err() {
                if f.recorded >= REFUSALS_RECORDED_PER_S {
                    f.suppressed += 1;
                    return;
                }
                f.recorded += 1;
            }
        }
        if let Ok(mut a) = self.actions.lock() {
            a.push(OperatorAction {
                t_s,
                action: bounded_detail(action),
                source: source.name().into(),
                accepted: outcome.is_ok(),
                detail: bounded_detail(&outcome.unwrap_or_else(|e| e)),
            });
        }
    }

    fn apply(&self, name: &str, value: Value, source: Source) -> Result<String, String> {
        if source == Source::Live && !self.live_enabled {
            return Err("live control is off (start the run with --live-control)".into());
        }
        match (name, &value) {
            ("estop", &Value::Bool(on)) => {
                self.slot.set_estop(on);
                return Ok(if on {
                    "E-STOP: actuator at 0 V from the next tick, until cleared".into()
                } else {
                    "e-stop cleared; control stays off until armed".into()
                });
            }
            ("armed", &Value::Bool(on)) => {
                self.slot.set_armed(on)?;
                return Ok(if on {
                    "armed: the law runs from rest from the next tick".into()
                } else {
                    "disarmed: 0 V from the next tick".into()
                });
            }
            ("armed" | "estop", _) => return Err(format!("`{name}` takes true or false")),
            _ => {}
        }
        let Value::Number(v) = value else {
            return Err(format!("`{name}` takes a number"));
        };
        let mut guard = self
            .config
            .lock()
            .map_err(|_| "internal: lock".to_string())?;
        let Some(current) = guard.as_ref() else {
            return Err("open loop: no law parameters".into());
        };
        // On a copy: a refused value leaves the running law as it was.
        let mut next = current.clone();
        twin::train::set_param(&mut next, name, v).map_err(|e| e.to_string())?;
        let law = next.build(self.tick_s).map_err(|e| e.to_string())?;
        self.slot.offer(law);
        *guard = Some(next);
        Ok(format!("{name} = {v}, from the next tick"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_are_validated_recorded_with_their_source_and_gated_for_the_network_only() {
        let apf = twin::config::resolve("apf").unwrap().unwrap().config;
        let c = Control::new(Some(apf), 0.002, false);
        // The loop runs its tick at 1.5 s: the changes made now are stamped with it.
        let mut law =
            twin::runs::live_law::LiveLaw::new(Box::new(controller::OpenLoop), Some(c.slot()));
        controller::Controller::step(
            &mut law,
            &controller::Sample {
                time_s: 1.5,
                ..Default::default()
            },
            0.002,
        );
        assert!(c.set("gain", Value::Number(8.0), Source::Live).is_err());
        assert_eq!(c.number("gain"), Some(6.0), "refused from the network");
        assert!(c.set("gain", Value::Number(8.0), Source::Console).is_ok());
        assert_eq!(c.number("gain"), Some(8.0));
        let e = c
            .set("gain", Value::Number(-1.0), Source::Console)
            .unwrap_err();
        assert!(e.contains("gain_v_per_v"), "{e}");
        assert_eq!(c.number("gain"), Some(8.0), "never applied half");
        assert!(c.set("estop", Value::Bool(true), Source::Console).is_ok());
        assert!(c.set("armed", Value::Bool(true), Source::Console).is_err());
        let a = c.take_actions();
        assert_eq!(a.len(), 5);
        assert_eq!(
            a.iter().map(|a| a.accepted).collect::<Vec<_>>(),
            [false, true, false, true, false]
        );
        assert_eq!(a[0].source, "live");
        assert_eq!(a[1].source, "console");
        assert_eq!(a[1].action, "set gain 8");
        assert!(a.iter().all(|a| a.t_s == 1.5));
        assert!(c.take_actions().is_empty());
    }

    #[test]
    fn ppf_filter_gains_are_parameters_validated_by_the_law() {
        let ppf = twin::config::resolve("ppf").unwrap().unwrap().config;
        let g = [0, 1].map(|i| ppf.ppf.as_ref().unwrap().filter[i].gain_v_per_v);
        let c = Control::new(Some(ppf), 0.002, true);
        assert_eq!(c.number("ppf_gain_1"), Some(g[0]));
        assert_eq!(c.number("ppf_gain_2"), Some(g[1]));
        assert!(c
            .set("ppf_gain_2", Value::Number(0.3), Source::Live)
            .is_ok());
        assert_eq!(c.number("ppf_gain_2"), Some(0.3));
        let e = c
            .set("ppf_gain_1", Value::Number(1e6), Source::Live)
            .unwrap_err();
        assert!(e.contains("ppf.filter[0].gain_v_per_v"), "{e}");
        assert!(c
            .set("ppf_gain_3", Value::Number(0.3), Source::Live)
            .is_err());
        assert!(
            c.set("gain", Value::Number(2.0), Source::Live).is_err(),
            "no APF gain on PPF"
        );
        assert_eq!(c.number("ppf_gain_1"), Some(g[0]));
    }
}
