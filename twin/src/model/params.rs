//! The joint parameters actually given to rapier: spring stiffness and damping per joint, and
//! the explicit rank-one modal damping terms.

use crate::config::TuningParams;
use crate::error::TwinError;
use crate::model::layout::ChainLayout;
use crate::model::linear::LinearChain;

/// Joint stiffness and damping actually given to rapier.
#[derive(Debug, Clone, PartialEq)]
pub struct JointParams {
    /// Spring stiffness per joint (N·m/rad).
    pub stiffness_nm_per_rad: Vec<f64>,
    /// Viscous damping per joint DoF (N·m·s/rad), given to rapier (implicit).
    pub damping_nms_per_rad: Vec<f64>,
    /// Explicit modal damping corrections: (g = M·φ_i, c_i) adds the joint torque
    /// τ = −c_i·g·(gᵀθ̇), which changes mode i's damping only (φ_j ⟂_M φ_i).
    pub modal_corrections: Vec<ModalCorrection>,
}

/// One rank-one modal damping term.
#[derive(Debug, Clone, PartialEq)]
pub struct ModalCorrection {
    /// M·φ_i for the mass-normalised mode φ_i (joint coordinates).
    pub mass_times_shape: Vec<f64>,
    /// Added modal damping c_i = 2·Δζ_i·ω_i (1/s); negative removes damping.
    pub modal_damping_per_s: f64,
}

impl JointParams {
    /// Untuned: k_j from EI, no damping at all (rapier's default 0.1 removed).
    pub fn untuned(layout: &ChainLayout) -> Self {
        JointParams {
            stiffness_nm_per_rad: layout.base_stiffness_nm_per_rad.clone(),
            damping_nms_per_rad: vec![0.0; layout.segments()],
            modal_corrections: Vec::new(),
        }
    }

    /// Apply a tuning law to the layout's base stiffness.
    pub fn tuned(layout: &ChainLayout, t: &TuningParams, length_m: f64) -> Result<Self, TwinError> {
        let k: Vec<f64> = layout
            .base_stiffness_nm_per_rad
            .iter()
            .zip(&layout.joint_x_m)
            .map(|(k0, x)| k0 * t.stiffness_scale * (1.0 + t.stiffness_tilt * (x / length_m - 0.5)))
            .collect();
        let lin = LinearChain::new(layout, &k);
        let (_, shapes) = lin.modes()?;
        let modal_corrections = t
            .modal_damping_per_s
            .iter()
            .enumerate()
            .map(|(i, c)| ModalCorrection {
                mass_times_shape: (&lin.m * shapes.column(i)).iter().copied().collect(),
                modal_damping_per_s: *c,
            })
            .collect();
        Ok(JointParams {
            damping_nms_per_rad: vec![0.0; k.len()],
            stiffness_nm_per_rad: k,
            modal_corrections,
        })
    }
}
