//! Controller files: the ones shipped in `assets/controllers/` (embedded, so `beamtwin demo`
//! runs on a fresh checkout with no paths to give) and the one resolver every command uses to
//! turn a name or a path into a validated controller — reading, for a `state_space` law, its
//! `matrices = "FILE"` (JSON as MATLAB's `jsonencode` or Python's `json.dump` write it, or
//! NumPy's `np.savez`), next to the controller file, and inlining them, so the law the pure
//! `controller` crate builds and the text the log keeps are self-contained.

use std::path::Path;

use controller::ControllerConfig;

use crate::error::TwinError;

/// (name, TOML) of every shipped controller.
pub const CONTROLLERS: [(&str, &str); 8] = [
    ("apf", include_str!("../../../assets/controllers/apf.toml")),
    (
        "apf_high_gain",
        include_str!("../../../assets/controllers/apf_high_gain.toml"),
    ),
    (
        "apf_no_delay",
        include_str!("../../../assets/controllers/apf_no_delay.toml"),
    ),
    (
        "vsc_switching",
        include_str!("../../../assets/controllers/vsc_switching.toml"),
    ),
    (
        "vsc_saturated",
        include_str!("../../../assets/controllers/vsc_saturated.toml"),
    ),
    (
        "apf_vsc",
        include_str!("../../../assets/controllers/apf_vsc.toml"),
    ),
    ("ppf", include_str!("../../../assets/controllers/ppf.toml")),
    ("lqg", include_str!("../../../assets/controllers/lqg.toml")),
];

/// A shipped controller's TOML by name.
pub fn preset(name: &str) -> Option<&'static str> {
    CONTROLLERS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
}

/// A controller and the TOML text it came from (the log keeps the text).
#[derive(Debug, Clone)]
pub struct ControllerSpec {
    /// Parsed, validated parameters.
    pub config: ControllerConfig,
    /// Source text.
    pub toml: String,
}

impl ControllerSpec {
    /// Parse a self-contained controller file's text (a `matrices = "FILE"` is refused: there
    /// is no folder to read it from; see [`ControllerSpec::from_toml_in`]).
    pub fn from_toml(text: &str) -> Result<Self, TwinError> {
        Self::from_toml_in(text, None)
    }

    /// Parse a controller file's text; a `[state_space] matrices = "FILE"` is read from `dir`
    /// (the controller file's folder) and replaced by the inline matrices, so [`Self::toml`]
    /// is self-contained. Nothing is half-loaded: any error leaves no spec.
    pub fn from_toml_in(text: &str, dir: Option<&Path>) -> Result<Self, TwinError> {
        let text = match dir {
            Some(d) => super::matrices::inline_matrices(text, d)?,
            None => text.to_string(),
        };
        Ok(ControllerSpec {
            config: ControllerConfig::from_toml_str(&text)?,
            toml: text,
        })
    }

    /// What a command says on loading this law (a state-space law's spectral radius, and
    /// whether the controller alone is unstable); `None` for the other laws.
    pub fn load_report(&self, tick_s: f64) -> Option<String> {
        let p = self.config.state_space.as_ref()?;
        if self.config.law != controller::Law::StateSpace {
            return None;
        }
        let law = p.build(tick_s, self.config.dac_limit_v).ok()?;
        let r = law.spectral_radius();
        Some(if r >= 1.0 {
            format!(
                "warning: state_space: the controller is unstable on its own (order {}, \
                 spectral radius of A {r:.6} ≥ 1); allowed, but check the closed loop \
                 (`beamtwin analyse`)",
                law.order()
            )
        } else {
            format!(
                "state_space: order {}, spectral radius of A {r:.6} (stable on its own)",
                law.order()
            )
        })
    }
}

/// The one controller resolver: `none` (open loop: `None`), a controller file, or a shipped
/// preset name. Errors name the argument as given and list the presets.
pub fn resolve(arg: &str) -> Result<Option<ControllerSpec>, TwinError> {
    if arg == "none" {
        return Ok(None);
    }
    let path = Path::new(arg);
    let dir = path.parent().filter(|_| path.exists());
    let text = if path.exists() {
        hw::files::read_input_text(path, hw::files::InputKind::Toml)?
    } else if let Some(t) = preset(arg) {
        t.to_string()
    } else {
        let names: Vec<&str> = CONTROLLERS.iter().map(|(n, _)| *n).collect();
        return Err(TwinError::Config {
            key: "controller".into(),
            message: format!(
                "`{arg}`: no such file, and not a shipped controller ({}, or none)",
                names.join(", ")
            ),
        });
    };
    // A file's matrices sit next to it; a preset has none.
    ControllerSpec::from_toml_in(&text, Some(dir.unwrap_or(Path::new("."))))
        .map(Some)
        .map_err(|e| TwinError::Context {
            context: format!("controller {arg}"),
            source: Box::new(e),
        })
}
