//! Which beam model a run steps ([`TwinModel`]: the rapier chain or the linear twin), parsed
//! from `--model` / a plan's `model`, and built.

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::beam_model::BeamModel;
use crate::model::chain::Beam;
use crate::model::linear_twin::{LinearBeam, LinearModel};
use crate::model::params::JointParams;

/// Which beam model a run steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TwinModel {
    /// The rapier3d multibody chain (the default).
    #[default]
    Rapier,
    /// The rapier chain's substep map linearised at rest, in modal coordinates: exact for small
    /// motion, orders of magnitude faster. `modes`: keep only the lowest that many modes
    /// (`None`: all).
    Linear {
        /// Modes kept (lowest first); `None` keeps every mode.
        modes: Option<usize>,
    },
}

impl TwinModel {
    /// Parse `rapier`, `linear` or `linear:K` (K lowest modes).
    pub fn parse(s: &str) -> Result<Self, TwinError> {
        let bad = |m: String| TwinError::Argument {
            name: "model",
            message: m,
        };
        match s.split_once(':') {
            None if s == "rapier" => Ok(TwinModel::Rapier),
            None if s == "linear" => Ok(TwinModel::Linear { modes: None }),
            Some(("linear", k)) => match k.parse::<usize>() {
                Ok(k) if k >= 1 => Ok(TwinModel::Linear { modes: Some(k) }),
                _ => Err(bad(format!(
                    "`{s}`: the mode count after `linear:` must be a whole number ≥ 1"
                ))),
            },
            _ => Err(bad(format!(
                "`{s}`: expected `rapier`, `linear` or `linear:K` (K lowest modes)"
            ))),
        }
    }

    /// The model's name (`rapier`, `linear`, `linear:K`).
    pub fn label(&self) -> String {
        match self {
            TwinModel::Rapier => "rapier".into(),
            TwinModel::Linear { modes: None } => "linear".into(),
            TwinModel::Linear { modes: Some(k) } => format!("linear:{k}"),
        }
    }

    /// Build this model of the beam for `cfg` with joint parameters `params` (the linear model
    /// is linearised once per rig and parameters and remembered, [`LinearModel::of`]).
    pub fn build(
        &self,
        cfg: &BeamConfig,
        params: &JointParams,
    ) -> Result<Box<dyn BeamModel>, TwinError> {
        match self {
            TwinModel::Rapier => Ok(Box::new(Beam::with_params(
                cfg,
                cfg.twin.segments,
                params.clone(),
            )?)),
            TwinModel::Linear { modes } => {
                let model = LinearModel::of(cfg, params)?;
                let model = match modes {
                    Some(k) => std::sync::Arc::new(model.truncated(*k)?),
                    None => model,
                };
                Ok(Box::new(LinearBeam::new(model)))
            }
        }
    }
}
