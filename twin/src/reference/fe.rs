//! Finite-element Euler–Bernoulli reference: cubic Hermite beam elements with consistent mass,
//! the accelerometer as a nodal point mass with rotary inertia, optional PZT patch
//! mass/stiffness, a rigid or rotationally elastic clamp; generalized
//! eigenproblem K φ = ω² M φ solved by Cholesky reduction (nalgebra). Independent of rapier.

use nalgebra::{DMatrix, DVector};

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::reference::eigen::generalized_symmetric_eigen;

/// What to include in the FE model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeOptions {
    /// Number of (nearly uniform) elements; patch ends and the mass position are nodes.
    pub elements: usize,
    /// Where the accelerometer mass sits (None: left off).
    pub point_mass_at_m: Option<f64>,
    /// Include the PZT patches' mass.
    pub patch_mass: bool,
    /// Include the PZT patches' bending stiffness.
    pub patch_stiffness: bool,
    /// Include the accelerometer's rotary inertia (`accelerometer.rotary_inertia_kgm2`).
    pub tip_rotary_inertia: bool,
    /// Include the clamp's rotational stiffness (`beam.clamp_rotational_stiffness_nm_per_rad`;
    /// absent or `false`: a rigid clamp).
    pub clamp_spring: bool,
}

impl FeOptions {
    /// The paper's FE case: accelerometer at its real position, patches neglected, 120 elements.
    pub fn paper(cfg: &BeamConfig) -> Self {
        FeOptions {
            elements: 120,
            point_mass_at_m: Some(cfg.accelerometer.position_m),
            patch_mass: false,
            patch_stiffness: false,
            tip_rotary_inertia: false,
            clamp_spring: false,
        }
    }

    /// The physical model (`[model]`): patches as configured, the accelerometer's mass and
    /// rotary inertia, the clamp's stiffness, `model.fe_elements` elements.
    pub fn physical(cfg: &BeamConfig) -> Self {
        FeOptions {
            elements: cfg.model.fe_elements,
            point_mass_at_m: Some(cfg.accelerometer.position_m),
            patch_mass: cfg.model.patch_mass,
            patch_stiffness: cfg.model.patch_stiffness,
            tip_rotary_inertia: true,
            clamp_spring: true,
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
    /// Stiffness matrix on the free DoFs (w, w' per node; the clamp's w removed, and its w'
    /// too unless the clamp is elastic).
    pub k: DMatrix<f64>,
    /// Whether the clamp node's slope is a DoF (an elastic clamp).
    pub clamp_slope_free: bool,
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
        model_cfg.model.patch_mass = opt.patch_mass;
        model_cfg.model.patch_stiffness = opt.patch_stiffness;
        // Breakpoints (clamp, patch ends, the accelerometer, tip), each interval split into
        // elements of nearly the mean length: no sliver element to spoil K's conditioning.
        let mut breaks = vec![
            0.0,
            l,
            cfg.actuator.x1_m,
            cfg.actuator.x2_m,
            cfg.sensor.x3_m,
            cfg.sensor.x4_m,
        ];
        if let Some(x) = opt.point_mass_at_m {
            breaks.push(x);
        }
        breaks.retain(|x| (0.0..=l).contains(x));
        breaks.sort_by(f64::total_cmp);
        breaks.dedup_by(|a, b| (*a - *b).abs() < 1e-9 * l);
        let mean = l / opt.elements as f64;
        let mut nodes = vec![0.0];
        for w in breaks.windows(2) {
            let k = ((w[1] - w[0]) / mean).round().max(1.0) as usize;
            for i in 1..=k {
                nodes.push(if i == k {
                    w[1]
                } else {
                    w[0] + (w[1] - w[0]) * i as f64 / k as f64
                });
            }
        }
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
            if opt.tip_rotary_inertia {
                mg[(2 * idx + 1, 2 * idx + 1)] += cfg.accelerometer.rotary_inertia_kgm2;
            }
        }
        // Clamp: w = 0 at node 0; w' = 0 too for a rigid clamp, else a rotational spring.
        let clamp = cfg
            .beam
            .clamp_rotational_stiffness_nm_per_rad
            .filter(|_| opt.clamp_spring);
        let first = match clamp {
            Some(kc) => {
                kg[(1, 1)] += kc;
                1
            }
            None => 2,
        };
        let k = kg
            .view((first, first), (ndof - first, ndof - first))
            .into_owned();
        let m = mg
            .view((first, first), (ndof - first, ndof - first))
            .into_owned();
        Ok(FeBeam {
            nodes_m: nodes,
            k,
            m,
            clamp_slope_free: first == 1,
        })
    }

    /// The lowest `n` modes, ascending.
    pub fn modes(&self, n: usize) -> Result<Vec<FeMode>, TwinError> {
        let (omega2, vecs) = generalized_symmetric_eigen(&self.k, &self.m)?;
        let mut out = Vec::with_capacity(n);
        for (w2, v) in omega2.iter().zip(vecs.column_iter()).take(n) {
            // The reduced problem's round-off (ε·λ_max) is far above ε·λ1 for the low modes:
            // one step of shifted inverse iteration on K − σM refines the vector, and the
            // Rayleigh quotient of the refined vector the frequency (error: that squared).
            let (rq, v) = if out.len() < REFINED_MODES {
                self.refine(*w2, v.into_owned())
            } else {
                (*w2, v.into_owned())
            };
            let v = &v;
            let w2 = if rq.is_finite() && rq > 0.0 { rq } else { *w2 };
            // Prepend the clamp node's fixed DoFs so every vector has (w, w') per node.
            let mut full: Vec<f64> = vec![0.0; 2 * self.nodes_m.len() - v.len()];
            full.extend(v.iter());
            let w: Vec<f64> = full.iter().step_by(2).copied().collect();
            let slope: Vec<f64> = full.iter().skip(1).step_by(2).copied().collect();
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

impl FeBeam {
    /// The lowest two natural frequencies alone (Hz), by subspace iteration on K⁻¹M with four
    /// vectors, Rayleigh–Ritz and the same refinement as [`FeBeam::modes`]: what calibration
    /// evaluates many times, at a fraction of the full eigen-solution's cost.
    pub fn first_two_hz(&self) -> Result<[f64; 2], TwinError> {
        let n = self.k.nrows();
        if n < 8 {
            let m = self.modes(2)?;
            return Ok([m[0].frequency_hz, m[1].frequency_hz]);
        }
        let chol = self.k.clone().cholesky().ok_or(TwinError::Numerical {
            what: "FE subspace iteration",
            message: "stiffness matrix is not positive definite".into(),
        })?;
        let p = 4;
        // Start from static shapes: deflection under loads at four stations (smooth, and rich
        // in the low modes).
        let mut x = DMatrix::<f64>::zeros(n, p);
        for c in 0..p {
            for r in 0..n {
                x[(r, c)] = ((r + 1) as f64 * (c + 1) as f64 * 0.7).sin() + 1.0;
            }
        }
        let mut vals = [0.0; 2];
        for _ in 0..12 {
            let y = chol.solve(&(&self.m * &x));
            let kr = y.transpose() * &self.k * &y;
            let mr = y.transpose() * &self.m * &y;
            let (w2, q) = generalized_symmetric_eigen(
                &(0.5 * (&kr + kr.transpose())),
                &(0.5 * (&mr + mr.transpose())),
            )?;
            x = &y * q;
            let converged =
                (w2[0] / vals[0] - 1.0).abs() < 1e-12 && (w2[1] / vals[1] - 1.0).abs() < 1e-12;
            vals = [w2[0], w2[1]];
            if converged {
                break;
            }
        }
        let mut out = [0.0; 2];
        for (i, o) in out.iter_mut().enumerate() {
            let (rq, _) = self.refine(vals[i], x.column(i).into_owned());
            *o = rq.max(0.0).sqrt() / (2.0 * std::f64::consts::PI);
        }
        Ok(out)
    }
}

/// Modes whose vector and frequency [`FeBeam::modes`] refines by inverse iteration.
const REFINED_MODES: usize = 10;

impl FeBeam {
    /// One step of inverse iteration at σ just below λ, then the Rayleigh quotient.
    fn refine(&self, lambda: f64, v: DVector<f64>) -> (f64, DVector<f64>) {
        let sigma = lambda * (1.0 - 1e-8);
        let lu = (&self.k - &self.m * sigma).lu();
        let x = match lu.solve(&(&self.m * &v)) {
            Some(x) if x.iter().all(|e| e.is_finite()) => x,
            _ => return (lambda, v),
        };
        let mx = &self.m * &x;
        let norm = x.dot(&mx).sqrt();
        let x = x / norm;
        let rq = x.dot(&(&self.k * &x)) / x.dot(&(&self.m * &x));
        (rq, x)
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
