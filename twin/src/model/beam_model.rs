//! What the twin backend and the excitations need of a beam: one trait, [`BeamModel`], with two
//! implementations: the rapier chain ([`Beam`]) and its linearisation ([`LinearBeam`]).

use hw::log::Pose;

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::chain::{Beam, BeamOutputs, ChainState};
use crate::model::layout::ChainLayout;
use crate::model::linear_twin::{LinearBeam, LinearModel};
use crate::model::params::JointParams;

/// A beam stepped one control tick at a time: the rapier chain or the linear twin. The twin
/// backend, the excitations and the runs see only this.
pub trait BeamModel: Send {
    /// The config the beam was built from (calibrated values applied).
    fn config(&self) -> &BeamConfig;
    /// The lumped layout.
    fn layout(&self) -> &ChainLayout;
    /// The joint parameters.
    fn joint_params(&self) -> &JointParams;
    /// Overwrite the joint angles and rates (an initial deflection).
    fn set_state(&mut self, s: &ChainState) -> Result<(), TwinError>;
    /// Deflection w(x) along z at undeformed x.
    fn deflection_at(&self, x_m: f64) -> f64;
    /// Command the PZT actuator voltage (held over the following ticks).
    fn set_actuator_voltage(&mut self, volts: f64);
    /// Hold a z force at the accelerometer point.
    fn set_tip_force(&mut self, newtons: f64);
    /// Advance one control tick.
    fn step(&mut self) -> BeamOutputs;
    /// Outputs at the end of the last tick.
    fn outputs(&self) -> BeamOutputs;
    /// Simulated time.
    fn time_s(&self) -> f64;
    /// Segment poses (rendering, the log's `/twin/shape`).
    fn segment_poses(&self) -> Vec<Pose>;
    /// The model's name in logs and reports: `rapier` or `linear`.
    fn model_name(&self) -> &'static str;
}

impl BeamModel for Beam {
    fn config(&self) -> &BeamConfig {
        Beam::config(self)
    }
    fn layout(&self) -> &ChainLayout {
        Beam::layout(self)
    }
    fn joint_params(&self) -> &JointParams {
        Beam::joint_params(self)
    }
    fn set_state(&mut self, s: &ChainState) -> Result<(), TwinError> {
        Beam::set_state(self, s)
    }
    fn deflection_at(&self, x_m: f64) -> f64 {
        Beam::deflection_at(self, x_m)
    }
    fn set_actuator_voltage(&mut self, volts: f64) {
        Beam::set_actuator_voltage(self, volts);
    }
    fn set_tip_force(&mut self, newtons: f64) {
        Beam::set_tip_force(self, newtons);
    }
    fn step(&mut self) -> BeamOutputs {
        Beam::step(self)
    }
    fn outputs(&self) -> BeamOutputs {
        Beam::outputs(self)
    }
    fn time_s(&self) -> f64 {
        Beam::time_s(self)
    }
    fn segment_poses(&self) -> Vec<Pose> {
        Beam::segment_poses(self)
    }
    fn model_name(&self) -> &'static str {
        "rapier"
    }
}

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

impl BeamModel for LinearBeam {
    fn config(&self) -> &BeamConfig {
        LinearBeam::config(self)
    }
    fn layout(&self) -> &ChainLayout {
        LinearBeam::layout(self)
    }
    fn joint_params(&self) -> &JointParams {
        LinearBeam::joint_params(self)
    }
    fn set_state(&mut self, s: &ChainState) -> Result<(), TwinError> {
        LinearBeam::set_state(self, s)
    }
    fn deflection_at(&self, x_m: f64) -> f64 {
        LinearBeam::deflection_at(self, x_m)
    }
    fn set_actuator_voltage(&mut self, volts: f64) {
        LinearBeam::set_actuator_voltage(self, volts);
    }
    fn set_tip_force(&mut self, newtons: f64) {
        LinearBeam::set_tip_force(self, newtons);
    }
    fn step(&mut self) -> BeamOutputs {
        LinearBeam::step(self)
    }
    fn outputs(&self) -> BeamOutputs {
        LinearBeam::outputs(self)
    }
    fn time_s(&self) -> f64 {
        LinearBeam::time_s(self)
    }
    fn segment_poses(&self) -> Vec<Pose> {
        LinearBeam::segment_poses(self)
    }
    fn model_name(&self) -> &'static str {
        LinearBeam::model_name(self)
    }
}
