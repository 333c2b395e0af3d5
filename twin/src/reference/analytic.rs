//! Analytic Euler–Bernoulli cantilever with an optional tip mass (paper Eqs. 2, 3, 11), and the
//! static solution for a pure PZT moment. Independent of rapier.

use crate::config::BeamConfig;
use crate::error::TwinError;

/// A clamped–free Euler–Bernoulli beam with a concentrated mass at its free end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cantilever {
    /// Length L.
    pub length_m: f64,
    /// Bending stiffness EI.
    pub ei_nm2: f64,
    /// Mass per length ρA.
    pub mass_per_length_kg_m: f64,
    /// Tip mass m_t at x = L (0 for none).
    pub tip_mass_kg: f64,
}

/// One analytic mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalyticMode {
    /// Root β_i of Eq. 3.
    pub beta: f64,
    /// Natural frequency f_i = β_i²/(2π)·√(EI/(ρA L⁴)) (Eq. 11, in Hz).
    pub frequency_hz: f64,
}

impl Cantilever {
    /// The config's beam with the accelerometer moved to the tip (the paper's analytic case).
    pub fn with_tip_mass(cfg: &BeamConfig) -> Self {
        let s = cfg.section();
        Cantilever {
            length_m: cfg.beam.length_m,
            ei_nm2: s.ei_nm2,
            mass_per_length_kg_m: s.mass_per_length_kg_m,
            tip_mass_kg: cfg.accelerometer.mass_kg,
        }
    }

    /// The config's bare beam (accelerometer removed, patches neglected).
    pub fn bare(cfg: &BeamConfig) -> Self {
        Cantilever {
            tip_mass_kg: 0.0,
            ..Self::with_tip_mass(cfg)
        }
    }

    /// Mass ratio m_t / (ρ A L).
    pub fn mass_ratio(&self) -> f64 {
        self.tip_mass_kg / (self.mass_per_length_kg_m * self.length_m)
    }

    /// Left side of Eq. 3 at β.
    pub fn characteristic(&self, beta: f64) -> f64 {
        let mu = self.mass_ratio();
        1.0 + beta.cosh() * beta.cos()
            + mu * beta * (beta.sinh() * beta.cos() - beta.cosh() * beta.sin())
    }

    /// The first `n` positive roots of Eq. 3, bracketed on a fine grid and bisected.
    pub fn betas(&self, n: usize) -> Result<Vec<f64>, TwinError> {
        let mut roots = Vec::with_capacity(n);
        let step = 1e-3;
        let mut a = step;
        // Scale out cosh's growth so the sign test stays well conditioned at large β.
        let g = |b: f64| self.characteristic(b) / b.cosh();
        let mut fa = g(a);
        while roots.len() < n {
            let b = a + step;
            if b > 200.0 {
                return Err(TwinError::Numerical {
                    what: "Eq. 3 roots",
                    message: format!("found only {} roots below β = 200", roots.len()),
                });
            }
            let fb = g(b);
            if fa == 0.0 || fa.signum() != fb.signum() {
                let (mut lo, mut hi, mut flo) = (a, b, fa);
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    let fm = g(mid);
                    if flo.signum() == fm.signum() {
                        lo = mid;
                        flo = fm;
                    } else {
                        hi = mid;
                    }
                }
                roots.push(0.5 * (lo + hi));
            }
            a = b;
            fa = fb;
        }
        Ok(roots)
    }

    /// √(EI / (ρA L⁴)) in rad/s per β².
    fn omega_scale(&self) -> f64 {
        (self.ei_nm2 / (self.mass_per_length_kg_m * self.length_m.powi(4))).sqrt()
    }

    /// The first `n` modes.
    pub fn modes(&self, n: usize) -> Result<Vec<AnalyticMode>, TwinError> {
        let w = self.omega_scale();
        Ok(self
            .betas(n)?
            .into_iter()
            .map(|beta| AnalyticMode {
                beta,
                frequency_hz: beta * beta * w / (2.0 * std::f64::consts::PI),
            })
            .collect())
    }

    /// Mode shape Φ(x) of Eq. 2 with C_i = 1, and its first and second derivatives.
    pub fn shape(&self, beta: f64, x_m: f64) -> [f64; 3] {
        let l = self.length_m;
        let k = beta / l;
        let sigma = (beta.cosh() + beta.cos()) / (beta.sinh() + beta.sin());
        let z = k * x_m;
        let phi = z.cosh() - z.cos() - sigma * (z.sinh() - z.sin());
        let d1 = k * (z.sinh() + z.sin() - sigma * (z.cosh() - z.cos()));
        let d2 = k * k * (z.cosh() + z.cos() - sigma * (z.sinh() + z.sin()));
        [phi, d1, d2]
    }

    /// Slope difference Φ'(x2) − Φ'(x1) (C_i = 1), used in the paper's §3.1.
    pub fn slope_difference(&self, beta: f64, x1_m: f64, x2_m: f64) -> f64 {
        self.shape(beta, x2_m)[1] - self.shape(beta, x1_m)[1]
    }
}

/// Static deflection of a uniform cantilever under a pure internal moment `moment_nm` over
/// [x1, x2] (EI w'' = M there, 0 elsewhere; the PZT gives M = −c·V).
pub fn static_moment_deflection(
    ei_nm2: f64,
    x1_m: f64,
    x2_m: f64,
    moment_nm: f64,
    x_m: f64,
) -> f64 {
    let kappa = moment_nm / ei_nm2;
    if x_m <= x1_m {
        0.0
    } else if x_m <= x2_m {
        0.5 * kappa * (x_m - x1_m).powi(2)
    } else {
        let slope = kappa * (x2_m - x1_m);
        0.5 * kappa * (x2_m - x1_m).powi(2) + slope * (x_m - x2_m)
    }
}
