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
    pub(super) fn label(self) -> &'static str {
        match self {
            Source::Operator => "operator",
            Source::Script => "script",
        }
    }
}
