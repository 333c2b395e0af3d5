//! `modelDescription.xml` for FMI 2.0 and 3.0 co-simulation, generated from
//! [`super::variables::VARIABLES`] and the FMU's settings ([`FmuSettings`], packed as
//! `resources/fmu.toml` beside `resources/rig.toml`), and the GUID / instantiation token: a
//! hash of both resource files and the variable table, which the library recomputes when a host
//! instantiates it, so a description, resources and library that do not belong together are
//! refused.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::variables::{Causality, Kind, Variable, UNITS, VARIABLES};
use crate::config::BeamConfig;
use crate::error::TwinError;

/// Which FMI standard an FMU follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum FmiVersion {
    /// FMI 2.0 (what most tools import today).
    Fmi2,
    /// FMI 3.0.
    Fmi3,
}

impl TryFrom<u8> for FmiVersion {
    type Error = String;
    fn try_from(v: u8) -> Result<Self, String> {
        match v {
            2 => Ok(FmiVersion::Fmi2),
            3 => Ok(FmiVersion::Fmi3),
            _ => Err(format!("FMI version {v}: expected 2 or 3")),
        }
    }
}

impl From<FmiVersion> for u8 {
    fn from(v: FmiVersion) -> u8 {
        match v {
            FmiVersion::Fmi2 => 2,
            FmiVersion::Fmi3 => 3,
        }
    }
}

impl FmiVersion {
    /// `2.0` or `3.0`, as `fmiVersion` spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            FmiVersion::Fmi2 => "2.0",
            FmiVersion::Fmi3 => "3.0",
        }
    }
}

/// What an FMU was packed with (`resources/fmu.toml`): its FMI version and the start values
/// of its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FmuSettings {
    /// The FMI version of its description and ABI.
    pub fmi_version: FmiVersion,
    /// Start of `model`.
    pub model: String,
    /// Start of `excitation`.
    pub excitation: String,
    /// Start of `seed`.
    pub seed: u32,
    /// Start of `noise`.
    pub noise: bool,
    /// Start of `quantise`.
    pub quantise: bool,
    /// The beamtwin version that packed it.
    pub generated_by: String,
}

impl FmuSettings {
    /// The settings of an FMU of `cfg` on `model` (checked): excitation none, the rig's seed,
    /// noise and quantisation on.
    pub fn new(cfg: &BeamConfig, fmi_version: FmiVersion, model: &str) -> Result<Self, TwinError> {
        crate::model::TwinModel::parse(model)?;
        let seed = u32::try_from(cfg.signal_chain.seed)
            .ok()
            .filter(|s| i32::try_from(*s).is_ok())
            .ok_or_else(|| TwinError::Config {
                key: "signal_chain.seed".into(),
                message: format!(
                    "{} does not fit the FMU's seed parameter (an FMI Integer, 0 to {})",
                    cfg.signal_chain.seed,
                    i32::MAX
                ),
            })?;
        Ok(FmuSettings {
            fmi_version,
            model: model.to_string(),
            excitation: "none".into(),
            seed,
            noise: true,
            quantise: true,
            generated_by: format!("beamtwin {}", env!("CARGO_PKG_VERSION")),
        })
    }

    /// Parse `resources/fmu.toml`.
    pub fn from_toml_str(text: &str) -> Result<Self, TwinError> {
        toml::from_str(text).map_err(|e| TwinError::Parse {
            key: String::new(),
            line: e.span().map_or(0, |s| {
                text[..s.start.min(text.len())].lines().count().max(1)
            }),
            message: format!("resources/fmu.toml: {}", e.message()),
        })
    }

    /// Write `resources/fmu.toml`.
    pub fn to_toml_string(&self) -> Result<String, TwinError> {
        toml::to_string(self).map_err(|e| TwinError::Serialize(e.to_string()))
    }
}

/// The GUID (FMI 2.0) / instantiation token (FMI 3.0) of an FMU whose resources are
/// `fmu_toml` and `rig_toml`: `{xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx}`, the first 128 bits of
/// SHA-256 over both files and the variable table.
pub fn token(fmu_toml: &str, rig_toml: &str) -> String {
    let mut h = Sha256::new();
    h.update(fmu_toml.as_bytes());
    h.update([0]);
    h.update(rig_toml.as_bytes());
    h.update([0]);
    h.update(format!("{VARIABLES:?}").as_bytes());
    let d = h.finalize();
    let hex: String = d[..16].iter().map(|b| format!("{b:02x}")).collect();
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &hex[0..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

/// Escape `s` for an XML attribute.
fn attr(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            _ => out.push(c),
        }
    }
    out
}

/// A parameter's start value as the description writes it.
fn start_of(v: &Variable, s: &FmuSettings) -> Option<String> {
    use super::variables::*;
    match v.vr {
        VR_DAC_V | VR_TIP_FORCE_N => Some("0".into()),
        VR_MODEL => Some(s.model.clone()),
        VR_EXCITATION => Some(s.excitation.clone()),
        VR_SEED => Some(s.seed.to_string()),
        VR_NOISE => Some(s.noise.to_string()),
        VR_QUANTISE => Some(s.quantise.to_string()),
        _ => None,
    }
}

fn causality(c: Causality) -> &'static str {
    match c {
        Causality::Independent => "independent",
        Causality::Input => "input",
        Causality::Output => "output",
        Causality::Parameter => "parameter",
    }
}

fn variability(v: &Variable) -> &'static str {
    match (v.causality, v.kind) {
        (Causality::Parameter, _) => "fixed",
        (_, Kind::Real) => "continuous",
        _ => "discrete",
    }
}

fn units_xml(out: &mut String) {
    out.push_str("  <UnitDefinitions>\n");
    for (name, [kg, m, s, a]) in UNITS {
        let mut base = String::new();
        for (k, e) in [("kg", kg), ("m", m), ("s", s), ("A", a)] {
            if *e != 0 {
                base.push_str(&format!(" {k}=\"{e}\""));
            }
        }
        out.push_str(&format!(
            "    <Unit name=\"{}\"><BaseUnit{base}/></Unit>\n",
            attr(name)
        ));
    }
    out.push_str("  </UnitDefinitions>\n");
}

/// The `modelDescription.xml` of an FMU with settings `s` (resources `fmu_toml`, the
/// serialised `s`, and `rig_toml`, the rig `cfg`).
pub fn model_description(
    s: &FmuSettings,
    cfg: &BeamConfig,
    fmu_toml: &str,
    rig_toml: &str,
) -> String {
    let tok = token(fmu_toml, rig_toml);
    let tick_s = cfg.twin.tick_s;
    let desc = format!(
        "The beamtwin cantilever twin (Qiu et al. 2009 rig, {} model), a tick of {} s",
        s.model, tick_s
    );
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let head = |token_attr: &str| {
        format!(
            "<fmiModelDescription fmiVersion=\"{}\" modelName=\"beamtwin\" {token_attr}=\"{tok}\" description=\"{}\" generationTool=\"{}\" variableNamingConvention=\"flat\"",
            s.fmi_version.as_str(),
            attr(&desc),
            attr(&s.generated_by),
        )
    };
    match s.fmi_version {
        FmiVersion::Fmi2 => {
            x.push_str(&head("guid"));
            x.push_str(" numberOfEventIndicators=\"0\">\n");
            x.push_str(&format!(
                "  <CoSimulation modelIdentifier=\"{}\" canHandleVariableCommunicationStepSize=\"true\" canGetAndSetFMUstate=\"false\" canSerializeFMUstate=\"false\" canNotUseMemoryManagementFunctions=\"true\" providesDirectionalDerivative=\"false\"/>\n",
                super::package::MODEL_IDENTIFIER
            ));
            units_xml(&mut x);
            x.push_str(&format!(
                "  <DefaultExperiment startTime=\"0\" stopTime=\"10\" stepSize=\"{tick_s}\"/>\n"
            ));
            x.push_str("  <ModelVariables>\n");
            for v in VARIABLES {
                let ty = match v.kind {
                    Kind::Real => "Real",
                    Kind::Integer => "Integer",
                    Kind::Boolean => "Boolean",
                    Kind::String => "String",
                };
                let mut inner = String::new();
                if let Some(st) = start_of(v, s) {
                    inner.push_str(&format!(" start=\"{}\"", attr(&st)));
                }
                if let Some(u) = v.unit {
                    inner.push_str(&format!(" unit=\"{}\"", attr(u)));
                }
                x.push_str(&format!(
                    "    <ScalarVariable name=\"{}\" valueReference=\"{}\" causality=\"{}\" variability=\"{}\" description=\"{}\"><{ty}{inner}/></ScalarVariable>\n",
                    attr(v.name),
                    v.vr,
                    causality(v.causality),
                    variability(v),
                    attr(v.description),
                ));
            }
            x.push_str("  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n");
            let outputs: Vec<usize> = VARIABLES
                .iter()
                .enumerate()
                .filter(|(_, v)| v.causality == Causality::Output)
                .map(|(i, _)| i + 1)
                .collect();
            for i in &outputs {
                x.push_str(&format!("      <Unknown index=\"{i}\"/>\n"));
            }
            x.push_str("    </Outputs>\n    <InitialUnknowns>\n");
            for i in &outputs {
                x.push_str(&format!("      <Unknown index=\"{i}\"/>\n"));
            }
            x.push_str("    </InitialUnknowns>\n  </ModelStructure>\n");
        }
        FmiVersion::Fmi3 => {
            x.push_str(&head("instantiationToken"));
            x.push_str(">\n");
            x.push_str(&format!(
                "  <CoSimulation modelIdentifier=\"{}\" canHandleVariableCommunicationStepSize=\"true\" canGetAndSetFMUState=\"false\" canSerializeFMUState=\"false\" providesIntermediateUpdate=\"false\" hasEventMode=\"false\"/>\n",
                super::package::MODEL_IDENTIFIER
            ));
            units_xml(&mut x);
            x.push_str(&format!(
                "  <DefaultExperiment startTime=\"0\" stopTime=\"10\" stepSize=\"{tick_s}\"/>\n"
            ));
            x.push_str("  <ModelVariables>\n");
            for v in VARIABLES {
                let ty = match v.kind {
                    Kind::Real => "Float64",
                    Kind::Integer => "Int32",
                    Kind::Boolean => "Boolean",
                    Kind::String => "String",
                };
                let mut inner = String::new();
                let start = start_of(v, s);
                if let (Some(st), false) = (&start, v.kind == Kind::String) {
                    inner.push_str(&format!(" start=\"{}\"", attr(st)));
                }
                if let Some(u) = v.unit {
                    inner.push_str(&format!(" unit=\"{}\"", attr(u)));
                }
                let open = format!(
                    "    <{ty} name=\"{}\" valueReference=\"{}\" causality=\"{}\" variability=\"{}\" description=\"{}\"{inner}",
                    attr(v.name),
                    v.vr,
                    causality(v.causality),
                    variability(v),
                    attr(v.description),
                );
                match (v.kind, start) {
                    (Kind::String, Some(st)) => x.push_str(&format!(
                        "{open}>\n      <Start value=\"{}\"/>\n    </{ty}>\n",
                        attr(&st)
                    )),
                    _ => x.push_str(&format!("{open}/>\n")),
                }
            }
            x.push_str("  </ModelVariables>\n  <ModelStructure>\n");
            for v in VARIABLES
                .iter()
                .filter(|v| v.causality == Causality::Output)
            {
                x.push_str(&format!("    <Output valueReference=\"{}\"/>\n", v.vr));
            }
            for v in VARIABLES
                .iter()
                .filter(|v| v.causality == Causality::Output)
            {
                x.push_str(&format!(
                    "    <InitialUnknown valueReference=\"{}\"/>\n",
                    v.vr
                ));
            }
            x.push_str("  </ModelStructure>\n");
        }
    }
    x.push_str("</fmiModelDescription>\n");
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_token_changes_with_either_resource() {
        let a = token("x", "y");
        assert_eq!(a.len(), 38);
        assert_eq!(a, token("x", "y"));
        assert_ne!(a, token("x", "y "));
        assert_ne!(a, token("x ", "y"));
    }

    #[test]
    fn settings_round_trip_and_the_description_carries_the_token() {
        let cfg = BeamConfig::qiu2009();
        for v in [FmiVersion::Fmi2, FmiVersion::Fmi3] {
            let s = FmuSettings::new(&cfg, v, "linear").expect("settings");
            let text = s.to_toml_string().expect("toml");
            assert_eq!(FmuSettings::from_toml_str(&text).expect("parse"), s);
            let rig = cfg.to_toml_string().expect("rig");
            let xml = model_description(&s, &cfg, &text, &rig);
            assert!(xml.contains(&token(&text, &rig)), "{xml}");
            assert!(xml.contains(&format!("fmiVersion=\"{}\"", v.as_str())));
        }
        assert!(FmuSettings::new(&cfg, FmiVersion::Fmi2, "spline").is_err());
    }
}
