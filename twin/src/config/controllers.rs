//! Controller files: the ones shipped in `assets/controllers/` (embedded, so `beamtwin demo`
//! runs on a fresh checkout with no paths to give) and the one resolver every command uses to
//! turn a name or a path into a validated controller.

use std::path::Path;

use controller::ControllerConfig;

use crate::error::TwinError;

/// (name, TOML) of every shipped controller.
pub const CONTROLLERS: [(&str, &str); 7] = [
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
    /// Parse a controller file's text.
    pub fn from_toml(text: &str) -> Result<Self, TwinError> {
        Ok(ControllerSpec {
            config: ControllerConfig::from_toml_str(text)?,
            toml: text.to_string(),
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
    ControllerSpec::from_toml(&text)
        .map(Some)
        .map_err(|e| TwinError::Context {
            context: format!("controller {arg}"),
            source: Box::new(e),
        })
}
