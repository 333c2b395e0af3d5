//! The linear model of the rigid chain at rest, M q̈ + K q = τ in joint angles, and its
//! undamped modes.

use nalgebra::{DMatrix, DVector};

use crate::error::TwinError;
use crate::model::layout::ChainLayout;
use crate::reference::eigen::generalized_symmetric_eigen;

/// Linear model of the rigid chain at rest: M q̈ + K q = τ in joint angles.
#[derive(Debug, Clone)]
pub struct LinearChain {
    /// Joint-space mass matrix (small-angle kinematics of the planar chain).
    pub m: DMatrix<f64>,
    /// Diagonal joint stiffness.
    pub k: DMatrix<f64>,
}

impl LinearChain {
    /// Assemble M from the layout's segment masses and inertias, K from the given stiffnesses.
    ///
    /// Body b's centre moves by ż_b = Σ_{j≤b} (x_cb − x_j) θ̇_j and turns at Σ_{j≤b} θ̇_j, so
    /// M_jk = Σ_{b ≥ max(j,k)} m_b (x_cb − x_j)(x_cb − x_k) + I_b.
    pub fn new(layout: &ChainLayout, stiffness: &[f64]) -> Self {
        let n = layout.segments();
        let mut m = DMatrix::<f64>::zeros(n, n);
        for b in 0..n {
            let mb = layout.segment_mass_kg[b];
            let xc = layout.segment_com_x_m[b];
            let ib = layout.segment_inertia_kgm2[b];
            for j in 0..=b {
                for k in 0..=b {
                    m[(j, k)] += mb * (xc - layout.joint_x_m[j]) * (xc - layout.joint_x_m[k]) + ib;
                }
            }
        }
        let k = DMatrix::from_diagonal(&DVector::from_column_slice(stiffness));
        LinearChain { m, k }
    }

    /// Undamped continuous-time modes: (ω² ascending, M-normalised shapes in joint angles).
    pub fn modes(&self) -> Result<(Vec<f64>, DMatrix<f64>), TwinError> {
        generalized_symmetric_eigen(&self.k, &self.m)
    }
}
