//! Controller parameters from TOML, validated; every error names its key.
//!
//! ```toml
//! law = "vsc_saturated"      # none | apf | vsc_switching | vsc_saturated | apf_vsc | ppf | state_space
//! dac_limit_v = 5.0          # full control value: the D/A range
//!
//! [apf]                      # Eq. 15 (also the APF part of apf_vsc, Eq. 41)
//! gain_v_per_v = 0.8         # K_a
//! invert_sign = false        # the paper's "gain multiplied by −1" near −180°
//! delay_s = 0.0288           # Δt, rounded to whole samples
//! corner_a_hz = 35.0
//! corner_b_hz = 20.0
//!
//! [vsc]                      # Eqs. 40–46
//! c1 = 1.0
//! q_fraction_of_full = 0.25  # Q_r = fraction × dac_limit_v (§3.2: 20–30 %)
//! k_r = 2.0
//! delay_s = 0.0288
//! epsilon_hz = 0.5           # ε: the small corner replacing an integrator
//! d_hz = 20.0
//! sigma = 0.05               # boundary layer of sat(·, σ), Eq. 45 (vsc_saturated only)
//!
//! [ppf]                      # law = "ppf": positive position feedback on the PZT sensor
//! invert_sign = false
//! [[ppf.filter]]
//! frequency_hz = 2.5
//! damping_ratio = 0.3
//! gain_v_per_v = 0.5
//!
//! [state_space]              # law = "state_space": any A, B, C, D (see crate::state_space)
//! inputs = ["accel_v"]
//! gain = 1.0
//! ts_s = 0.002
//! a = [[0.9]]
//! b = [[1.0]]
//! c = [[-0.5]]
//! d = [[0.0]]
//! ```

use serde::{Deserialize, Serialize};

use crate::blocks::Resonator;
use crate::error::{param, ControllerError};
use crate::laws::{Apf, Ppf, PpfFilter, SensingPath, SlidingMode, Switching};
use crate::seam::{Controller, OpenLoop};
use crate::signal::Input;
pub use crate::state_space::StateSpaceParams;

/// Which law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// Open loop.
    None,
    /// Eq. 15.
    Apf,
    /// Eq. 44.
    VscSwitching,
    /// Eq. 46.
    VscSaturated,
    /// Eq. 41–42: APF plus the switching term.
    ApfVsc,
    /// Positive position feedback on the PZT sensor (modern baseline).
    Ppf,
    /// A general linear law: any design tool's A, B, C, D (`[state_space]`).
    StateSpace,
}

/// One `[[ppf.filter]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpfFilterParams {
    /// Filter frequency (the targeted mode's).
    pub frequency_hz: f64,
    /// Filter damping ratio ζ_f.
    pub damping_ratio: f64,
    /// Gain (D/A volts per PZT-sensor volt at DC).
    pub gain_v_per_v: f64,
}

/// `[ppf]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpfParams {
    /// Flip the feedback sign.
    #[serde(default)]
    pub invert_sign: bool,
    /// One or two filters.
    pub filter: Vec<PpfFilterParams>,
}

/// `[apf]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApfParams {
    /// K_a (D/A volts per accelerometer volt).
    pub gain_v_per_v: f64,
    /// Multiply the gain by −1 (phase shift near −180°).
    #[serde(default)]
    pub invert_sign: bool,
    /// Δt.
    pub delay_s: f64,
    /// First low-pass corner a.
    pub corner_a_hz: f64,
    /// Second low-pass corner b.
    pub corner_b_hz: f64,
}

/// `[vsc]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VscParams {
    /// c1 of the sliding variable.
    pub c1: f64,
    /// Q_r as a fraction of the full control value.
    pub q_fraction_of_full: f64,
    /// k_r (volts per volt of s_a).
    #[serde(default)]
    pub k_r: f64,
    /// Δt.
    pub delay_s: f64,
    /// ε corner.
    pub epsilon_hz: f64,
    /// d corner.
    pub d_hz: f64,
    /// σ of Eq. 45 (needed by vsc_saturated).
    pub sigma: Option<f64>,
}

/// A whole controller file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// The law.
    pub law: Law,
    /// Full control value (D/A volts).
    pub dac_limit_v: f64,
    /// APF parameters.
    pub apf: Option<ApfParams>,
    /// Sliding-mode parameters.
    pub vsc: Option<VscParams>,
    /// PPF parameters.
    pub ppf: Option<PpfParams>,
    /// State-space parameters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_space: Option<StateSpaceParams>,
}

/// Prefix a block error's key with its TOML table.
fn within(table: &str, e: ControllerError) -> ControllerError {
    match e {
        ControllerError::Param { key, message } => ControllerError::Param {
            key: format!("{table}.{key}"),
            message,
        },
    }
}

/// Where a TOML parse error at `span` of `text` is: its line (from 1; 0 without a span) and
/// the dotted key at fault — the key the span covers (an unknown field: `[apf] gain = 6` →
/// `apf.gain`), the table whose header it covers (a missing field → `apf`), else the key whose
/// value failed (`apf.gain_v_per_v`); empty when there is none. Comments are never keys. The
/// one locator for every TOML file beamtwin reads (controller files here, the rig, scenarios
/// and import maps in `twin`).
pub fn toml_error_location(text: &str, span: Option<std::ops::Range<usize>>) -> (usize, String) {
    let Some(sp) = span else {
        return (0, String::new());
    };
    let before = text.get(..sp.start).unwrap_or("");
    let line = before.matches('\n').count() + 1;
    let at = text.get(sp).unwrap_or("").trim();
    let (table, last_key) = table_and_key_before(before);
    let is_key = !at.is_empty()
        && at
            .chars()
            .all(|c| c.is_alphanumeric() || c == '_' || c == '-')
        && at.parse::<f64>().is_err()
        && !matches!(at, "true" | "false");
    let key = if is_key {
        dotted(&table, at)
    } else if let Some(header) = at.strip_prefix('[') {
        // The span is a whole table (a missing field): its header names it.
        let name = header.lines().next().unwrap_or("");
        name.trim_matches(|c| c == '[' || c == ']')
            .trim()
            .to_string()
    } else {
        dotted(&table, &last_key)
    };
    (line, key)
}

fn dotted(table: &str, key: &str) -> String {
    match (table.is_empty(), key.is_empty()) {
        (true, _) => key.to_string(),
        (false, true) => table.to_string(),
        (false, false) => format!("{table}.{key}"),
    }
}

/// The table header and the last key assigned before the end of `prefix` (the failing span
/// starts at a value, so the current line's key is the last one seen).
fn table_and_key_before(prefix: &str) -> (String, String) {
    let mut table = String::new();
    let mut key = String::new();
    for line in prefix.lines() {
        // Comments are not keys (#16 item 9: "near key `# SI units…`").
        let l = line.split('#').next().unwrap_or("").trim();
        if l.starts_with('[') {
            table = l.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            key.clear();
        } else if let Some((k, _)) = l.split_once('=') {
            key = k.trim().to_string();
        }
    }
    let last = prefix.rsplit('\n').next().unwrap_or("");
    if let Some((k, _)) = last.split('#').next().unwrap_or("").split_once('=') {
        key = k.trim().to_string();
    }
    (table, key)
}

impl ControllerConfig {
    /// Parse and validate.
    pub fn from_toml_str(text: &str) -> Result<Self, ControllerError> {
        let cfg: ControllerConfig = toml::from_str(text).map_err(|e| {
            let (line, key) = toml_error_location(text, e.span());
            let key = if key.is_empty() { "(file)".into() } else { key };
            param(&key, format!("line {line}: {}", e.message()))
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check the parameters the chosen law needs.
    pub fn validate(&self) -> Result<(), ControllerError> {
        if !(self.dac_limit_v.is_finite() && self.dac_limit_v > 0.0) {
            return Err(param("dac_limit_v", "must be finite and > 0"));
        }
        let needs_apf = matches!(self.law, Law::Apf | Law::ApfVsc);
        let needs_vsc = matches!(
            self.law,
            Law::VscSwitching | Law::VscSaturated | Law::ApfVsc
        );
        if self.law == Law::StateSpace {
            let p = self
                .state_space
                .as_ref()
                .ok_or_else(|| param("state_space", "this law needs a [state_space] table"))?;
            p.validate()?;
            // The tick is the loop's: checked when the law is built for it.
            return self.build(p.period_s().unwrap_or(0.002)).map(|_| ());
        }
        if self.law == Law::Ppf && self.ppf.is_none() {
            return Err(param("ppf", "this law needs a [ppf] table"));
        }
        if needs_apf && self.apf.is_none() {
            return Err(param("apf", "this law needs an [apf] table"));
        }
        if needs_vsc {
            let v = self
                .vsc
                .as_ref()
                .ok_or_else(|| param("vsc", "this law needs a [vsc] table"))?;
            if !(v.q_fraction_of_full.is_finite()
                && v.q_fraction_of_full > 0.0
                && v.q_fraction_of_full <= 1.0)
            {
                return Err(param(
                    "vsc.q_fraction_of_full",
                    "must lie in (0, 1] (the paper uses 0.2–0.3)",
                ));
            }
            if self.law == Law::VscSaturated && v.sigma.is_none() {
                return Err(param(
                    "vsc.sigma",
                    "vsc_saturated needs the boundary layer σ",
                ));
            }
        }
        // Building checks every remaining number with its block's rules.
        self.build(0.002).map(|_| ())
    }

    /// Build the law for sample period `dt_s`.
    pub fn build(&self, dt_s: f64) -> Result<Box<dyn Controller + Send>, ControllerError> {
        let apf = |p: &ApfParams| -> Result<Apf, ControllerError> {
            let path = SensingPath::new(p.delay_s, p.corner_a_hz, p.corner_b_hz, dt_s)
                .map_err(|e| within("apf", rename_corner(e, "corner_a_hz/corner_b_hz")))?;
            Apf::new(p.gain_v_per_v, p.invert_sign, path, self.dac_limit_v)
                .map_err(|e| within("apf", e))
        };
        let vsc = |v: &VscParams, sw: Switching, extra: Option<Apf>| {
            let path = SensingPath::new(v.delay_s, v.epsilon_hz, v.d_hz, dt_s)
                .map_err(|e| within("vsc", rename_corner(e, "epsilon_hz/d_hz")))?;
            SlidingMode::new(
                path,
                v.c1,
                v.q_fraction_of_full * self.dac_limit_v,
                v.k_r,
                sw,
                extra,
                self.dac_limit_v,
            )
            .map_err(|e| within("vsc", e))
        };
        let missing = |k: &str| param(k, "missing table");
        Ok(match self.law {
            Law::None => Box::new(OpenLoop),
            Law::Apf => Box::new(apf(self.apf.as_ref().ok_or_else(|| missing("apf"))?)?),
            Law::VscSwitching => Box::new(vsc(
                self.vsc.as_ref().ok_or_else(|| missing("vsc"))?,
                Switching::Sign,
                None,
            )?),
            Law::VscSaturated => {
                let v = self.vsc.as_ref().ok_or_else(|| missing("vsc"))?;
                let sigma = v.sigma.ok_or_else(|| missing("vsc.sigma"))?;
                Box::new(vsc(v, Switching::Saturation { sigma }, None)?)
            }
            Law::Ppf => {
                let p = self.ppf.as_ref().ok_or_else(|| missing("ppf"))?;
                let mut filters = Vec::new();
                for (i, f) in p.filter.iter().enumerate() {
                    let at = |e: ControllerError| within(&format!("ppf.filter[{i}]"), e);
                    filters.push(PpfFilter {
                        resonator: Resonator::new(f.frequency_hz, f.damping_ratio, dt_s)
                            .map_err(at)?,
                        gain_v_per_v: f.gain_v_per_v,
                    });
                }
                Box::new(
                    Ppf::new(Input::PztSensor, filters, p.invert_sign, self.dac_limit_v)
                        .map_err(|e| within("ppf", e))?,
                )
            }
            Law::StateSpace => Box::new(
                self.state_space
                    .as_ref()
                    .ok_or_else(|| missing("state_space"))?
                    .build(dt_s, self.dac_limit_v)?,
            ),
            Law::ApfVsc => {
                let a = apf(self.apf.as_ref().ok_or_else(|| missing("apf"))?)?;
                Box::new(vsc(
                    self.vsc.as_ref().ok_or_else(|| missing("vsc"))?,
                    Switching::Sign,
                    Some(a),
                )?)
            }
        })
    }
}

/// The low-pass blocks call their corner `corner_hz`; a table names its two corners `keys`.
fn rename_corner(e: ControllerError, keys: &str) -> ControllerError {
    match e {
        ControllerError::Param { key, message } if key == "corner_hz" => ControllerError::Param {
            key: keys.into(),
            message,
        },
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAT: &str = r#"
law = "vsc_saturated"
dac_limit_v = 5.0
[vsc]
c1 = 1.0
q_fraction_of_full = 0.25
k_r = 2.0
delay_s = 0.0288
epsilon_hz = 0.5
d_hz = 20.0
sigma = 0.05
"#;

    fn key(text: &str) -> String {
        match ControllerConfig::from_toml_str(text).unwrap_err() {
            ControllerError::Param { key, .. } => key,
        }
    }

    /// Each `(from, to, key)`: `base` with `from` replaced by `to` is refused naming `key`.
    fn refused_naming(base: &str, cases: &[(&str, &str, &str)]) {
        for (from, to, want) in cases {
            assert!(base.contains(from), "{from}");
            assert_eq!(key(&base.replace(from, to)), *want, "{from} -> {to}");
        }
    }

    #[test]
    fn a_valid_file_builds_the_named_law() {
        let cfg = ControllerConfig::from_toml_str(SAT).unwrap();
        let law = cfg.build(0.002).unwrap();
        assert_eq!(law.name(), "vsc-saturated");
    }

    #[test]
    fn bad_values_name_their_keys() {
        refused_naming(
            SAT,
            &[
                ("0.25", "1.5", "vsc.q_fraction_of_full"),
                ("sigma = 0.05\n", "", "vsc.sigma"),
                ("delay_s = 0.0288", "delay_s = -1.0", "vsc.delay_s"),
                // #16 item 2: 1e20 overflowed the delay line's length (a segfault in `analyse`),
                // 1e9 ran out of memory.
                ("delay_s = 0.0288", "delay_s = 1e20", "vsc.delay_s"),
                ("delay_s = 0.0288", "delay_s = 1e9", "vsc.delay_s"),
                ("delay_s = 0.0288", "delay_s = 1.5", "vsc.delay_s"),
                ("d_hz = 20.0", "d_hz = 400.0", "vsc.epsilon_hz/d_hz"),
                ("k_r = 2.0", "k_r = -2.0", "vsc.k_r"),
                // #16 item 2: gains have a physical range too (beyond 1000 V/V a gain is a relay).
                ("k_r = 2.0", "k_r = 2e3", "vsc.k_r"),
                ("dac_limit_v = 5.0", "dac_limit_v = 0.0", "dac_limit_v"),
                ("vsc_saturated", "apf", "apf"),
                // Parse errors name the table's key and the line; a missing field names its table.
                ("c1 = 1.0", "c1 = 1.0\nc2 = 3.0", "vsc.c2"),
                ("sigma = 0.05", "sigma = \"x\"", "vsc.sigma"),
                ("c1 = 1.0\n", "", "vsc"),
            ],
        );
        refused_naming(PPF, &[("16.41", "400.0", "ppf.filter[1].frequency_hz")]);
        let e = ControllerConfig::from_toml_str(&SAT.replace("c1 = 1.0", "c1 = 1.0\nc2 = 3.0"))
            .unwrap_err();
        assert!(e.to_string().contains("c2"), "{e}");
    }

    const PPF: &str = r#"
law = "ppf"
dac_limit_v = 5.0
[ppf]
[[ppf.filter]]
frequency_hz = 2.5
damping_ratio = 0.3
gain_v_per_v = 0.5
[[ppf.filter]]
frequency_hz = 16.41
damping_ratio = 0.1
gain_v_per_v = 0.2
"#;

    #[test]
    fn ppf_file_builds_and_its_filter_errors_name_the_filter() {
        let law = ControllerConfig::from_toml_str(PPF)
            .unwrap()
            .build(0.002)
            .unwrap();
        assert_eq!(law.name(), "ppf");
        refused_naming(
            PPF,
            &[
                (
                    "damping_ratio = 0.1",
                    "damping_ratio = -0.1",
                    "ppf.filter[1].damping_ratio",
                ),
                (
                    "gain_v_per_v = 0.5",
                    "gain_v_per_v = 1e6",
                    "ppf.filter[0].gain_v_per_v",
                ),
                (
                    "gain_v_per_v = 0.5",
                    "gain_v_per_v = 0.0",
                    "ppf.filter[0].gain_v_per_v",
                ),
                ("16.41", "400.0", "ppf.filter[1].frequency_hz"),
            ],
        );
    }
}
