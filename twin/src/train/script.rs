//! Operator actions (console keys or script lines `T_S ACTION ARGS`) and scripts of them.

use std::path::Path;

use crate::error::TwinError;

/// A training file or action error naming its key.
pub(super) fn bad(key: &str, message: impl Into<String>) -> TwinError {
    TwinError::Config {
        key: key.into(),
        message: message.into(),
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
        let mut total_tap_n_s = 0.0;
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
            if let Action::Tap(j) = a {
                total_tap_n_s += j.abs();
                check_tap(j, total_tap_n_s).map_err(|m| bad(&key, m))?;
            }
            out.push((t, a, rest.trim().to_string()));
        }
        Ok(Script { lines: out })
    }

    /// Parse a script file.
    pub fn from_file(path: &Path) -> Result<Self, TwinError> {
        let text = hw::files::read_input_text(path, hw::files::InputKind::Script)?;
        let lines: Vec<&str> = text.lines().collect();
        Self::from_lines(&lines)
    }
}

/// The most a session's taps may give together (N·s): two of the largest tap
/// ([`crate::model::excitation::MAX_TAP_N_S`]). Taps that add up (at once, or in phase) drive the
/// beam further than one tap can (#24 item 13: a scenario's taps drove the beam state
/// non-finite). On the default rig without control, taps of 0.3 N·s together stayed finite and
/// 0.4 N·s did not; 0.2 N·s keeps a margin. A script's taps, a scenario's tap events and the
/// trainee's taps during a session obey the same two bounds.
pub const MAX_TOTAL_TAP_N_S: f64 = 2.0 * crate::model::excitation::MAX_TAP_N_S;

/// One tap's bounds — in (0, [`crate::model::excitation::MAX_TAP_N_S`]] N·s — and, with `total_n_s`
/// the sum of the taps so far with this one, [`MAX_TOTAL_TAP_N_S`].
pub fn check_tap(impulse_n_s: f64, total_n_s: f64) -> Result<(), String> {
    let max = crate::model::excitation::MAX_TAP_N_S;
    if !(impulse_n_s.is_finite() && impulse_n_s > 0.0 && impulse_n_s <= max) {
        return Err(format!(
            "a tap of {impulse_n_s} N·s: must be in (0, {max}] N·s"
        ));
    }
    if total_n_s > MAX_TOTAL_TAP_N_S + 1e-12 {
        return Err(format!(
            "the taps add up to {total_n_s} N·s: at most {MAX_TOTAL_TAP_N_S} N·s in one session"
        ));
    }
    Ok(())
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
    pub(super) fn label(self) -> &'static str {
        match self {
            Source::Operator => "operator",
            Source::Script => "script",
        }
    }
}
