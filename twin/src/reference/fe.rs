//! Finite-element Euler–Bernoulli reference: cubic Hermite beam elements with consistent mass,
//! the accelerometer as a nodal point mass, optional PZT patch mass/stiffness; generalized
//! eigenproblem K φ = ω² M φ solved by Cholesky reduction (nalgebra). Independent of rapier.

use nalgebra::DMatrix;

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::reference::eigen::generalized_symmetric_eigen;

/// What to include in the FE model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeOptions {
    /// Number of (roughly uniform) elements; patch ends and the mass position become nodes too.
    pub elements: usize,
    /// Where the accelerometer mass sits (None: left off).
    pub point_mass_at_m: Option<f64>,
    /// Include the PZT patches' mass.
    pub patch_mass: bool,
    /// Include the PZT patches' bending stiffness.
    pub patch_stiffness: bool,
}

impl FeOptions {
    /// The paper's FE case: accelerometer at its real position, patches neglected, 120 elements.
    pub fn paper(cfg: &BeamConfig) -> Self {
        FeOptions {
            elements: 120,
            point_mass_at_m: Some(cfg.accelerometer.position_m),
            patch_mass: false,
            patch_stiffness: false,
        }
    }
}

/// One FE mode.
#[derive(Debug, Clone, PartialEq)]
pub struct FeMode {
    /// Natural frequency.
    pub frequency_hz: f64,
    /// Node positions.
    pub x_m: Vec<f64>,
    /// Deflection at the nodes (mass-normalised, sign fixed so the tip is positive for mode 1).
    pub w: Vec<f64>,
    /// Slope at the nodes.
    pub slope: Vec<f64>,
}

/// Assembled FE model.
#[derive(Debug, Clone)]
pub struct FeBeam {
    /// Node positions including the clamp node.
    pub nodes_m: Vec<f64>,
    /// Stiffness matrix on the free DoFs (w, w' per node, clamp removed).
    pub k: DMatrix<f64>,
    /// Mass matrix on the free DoFs.
    pub m: DMatrix<f64>,
}

impl FeBeam {
    /// Assemble the model.
    pub fn new(cfg: &BeamConfig, opt: FeOptions) -> Result<Self, TwinError> {
        if opt.elements == 0 {
            return Err(TwinError::Numerical {
                what: "FE mesh",
                message: "needs at least one element".into(),
            });
        }
        let l = cfg.beam.length_m;
        let mut model_cfg = cfg.clone();
        model_cfg.twin.patch_mass = opt.patch_mass;
        model_cfg.twin.patch_stiffness = opt.patch_stiffness;
        let mut nodes: Vec<f64> = (0..=opt.elements)
            .map(|i| l * i as f64 / opt.elements as f64)
            .collect();
        let mut extra = vec![
            cfg.actuator.x1_m,
            cfg.actuator.x2_m,
            cfg.sensor.x3_m,
            cfg.sensor.x4_m,
        ];
        if let Some(x) = opt.point_mass_at_m {
            extra.push(x);
        }
        let tol = l / opt.elements as f64 * 0.05;
        for x in extra {
            if let Some(n) = nodes.iter_mut().find(|n| (**n - x).abs() < tol) {
                *n = x;
            } else {
                nodes.push(x);
            }
        }
        nodes.sort_by(f64::total_cmp);
        nodes.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        let ndof = 2 * nodes.len();
        let mut kg = DMatrix::<f64>::zeros(ndof, ndof);
        let mut mg = DMatrix::<f64>::zeros(ndof, ndof);
        for e in 0..nodes.len() - 1 {
            let (a, b) = (nodes[e], nodes[e + 1]);
            let le = b - a;
            let sec = model_cfg.distributed_at(0.5 * (a + b));
            let ke = element_stiffness(sec.ei_nm2, le);
            let me = element_mass(sec.mass_per_length_kg_m, le);
            for i in 0..4 {
                for j in 0..4 {
                    kg[(2 * e + i, 2 * e + j)] += ke[i][j];
                    mg[(2 * e + i, 2 * e + j)] += me[i][j];
                }
            }
        }
        if let Some(x) = opt.point_mass_at_m {
            let idx =
                nodes
                    .iter()
                    .position(|n| (*n - x).abs() < 1e-12)
                    .ok_or(TwinError::Numerical {
                        what: "FE mesh",
                        message: "point-mass node missing".into(),
                    })?;
            mg[(2 * idx, 2 * idx)] += cfg.accelerometer.mass_kg;
        }
        // Clamp: remove w and w' at node 0.
        let k = kg.view((2, 2), (ndof - 2, ndof - 2)).into_owned();
        let m = mg.view((2, 2), (ndof - 2, ndof - 2)).into_owned();
        Ok(FeBeam {
            nodes_m: nodes,
            k,
            m,
        })
    }

    /// The lowest `n` modes, ascending.
    pub fn modes(&self, n: usize) -> Result<Vec<FeMode>, TwinError> {
        let (omega2, vecs) = generalized_symmetric_eigen(&self.k, &self.m)?;
        let mut out = Vec::with_capacity(n);
        for (w2, v) in omega2.iter().zip(vecs.column_iter()).take(n) {
            let mut w = vec![0.0];
            let mut slope = vec![0.0];
            for i in 0..(v.len() / 2) {
                w.push(v[2 * i]);
                slope.push(v[2 * i + 1]);
            }
            let tip = w.last().copied().unwrap_or(1.0);
            let sgn = if tip < 0.0 { -1.0 } else { 1.0 };
            out.push(FeMode {
                frequency_hz: w2.max(0.0).sqrt() / (2.0 * std::f64::consts::PI),
                x_m: self.nodes_m.clone(),
                w: w.iter().map(|x| x * sgn).collect(),
                slope: slope.iter().map(|x| x * sgn).collect(),
            });
        }
        Ok(out)
    }
}

fn element_stiffness(ei: f64, l: f64) -> [[f64; 4]; 4] {
    let c = ei / l.powi(3);
    let l2 = l * l;
    [
        [12.0 * c, 6.0 * l * c, -12.0 * c, 6.0 * l * c],
        [6.0 * l * c, 4.0 * l2 * c, -6.0 * l * c, 2.0 * l2 * c],
        [-12.0 * c, -6.0 * l * c, 12.0 * c, -6.0 * l * c],
        [6.0 * l * c, 2.0 * l2 * c, -6.0 * l * c, 4.0 * l2 * c],
    ]
}

fn element_mass(mu: f64, l: f64) -> [[f64; 4]; 4] {
    let c = mu * l / 420.0;
    let l2 = l * l;
    [
        [156.0 * c, 22.0 * l * c, 54.0 * c, -13.0 * l * c],
        [22.0 * l * c, 4.0 * l2 * c, 13.0 * l * c, -3.0 * l2 * c],
        [54.0 * c, 13.0 * l * c, 156.0 * c, -22.0 * l * c],
        [-13.0 * l * c, -3.0 * l2 * c, -22.0 * l * c, 4.0 * l2 * c],
    ]
}
