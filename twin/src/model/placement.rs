//! Placing the band modes' eigenvalues of the twin's substep map at the physical model's.
//!
//! The chain's substep map A (linearised at rest, x = [θ; θ̇]) has eigenvalues λ_k that the
//! integrator warps in frequency (atan(ωh)/h) and damps (ζ ≈ ln(1+(ωh)²)/(2ωh)), and the rigid
//! segments shift a little. For each mode k below the sampling Nyquist frequency the correction
//! x ← (I + P) x after every substep, P = Σ_k 2·Re(μ_k v_k w_kᵀ) with A v_k = λ_k v_k,
//! w_kᵀ A = λ_k w_kᵀ, w_kᵀ v_k = 1 and μ_k = λ*_k/λ_k − 1, gives (I + P) A the eigenvalue
//! λ*_k = exp(s*_k h), s*_k = ω_k(−ζ_k + i√(1−ζ_k²)) from the physical model, with the same
//! eigenvector; every other eigenvalue (w_kᵀ v_j = 0) and every eigenvector stays as it was.
//! Modes above the band keep the integrator's numerical damping.

use nalgebra::{Complex, DVector};

use crate::error::TwinError;
use crate::model::chain::Beam;
use crate::model::modal::{discrete_modes, eigenvector, linearize_substep, pair_by_mac};
use crate::model::params::{PlacedMode, StepPlacement};
use crate::reference::PhysicalModel;

/// The least MAC at which a step-map mode counts as a model mode's partner.
pub const MIN_MAC: f64 = 0.5;

/// The placement for `beam` (built without one) that gives its band modes the frequencies
/// and damping of `model`. The beam is left at rest.
pub fn place_band_modes(
    beam: &mut Beam,
    model: &PhysicalModel,
) -> Result<StepPlacement, TwinError> {
    let h = beam.substep_s();
    let nyquist_hz = 0.5 / beam.config().twin.tick_s;
    let a = linearize_substep(beam, 1e-7)?;
    let layout = beam.layout().clone();
    let band: Vec<_> = model.modes_below(nyquist_hz).collect();
    let twin = discrete_modes(&a, h, &layout, beam.config().beam.length_m, usize::MAX)?;
    // Each model mode takes the step map's mode of best MAC; a mode with no recognisable
    // partner is left unplaced.
    let pairs: Vec<(f64, f64, Complex<f64>)> = pair_by_mac(&twin, band.iter().copied(), MIN_MAC)
        .into_iter()
        .enumerate()
        .filter_map(|(i, p)| {
            let (j, _) = p?;
            let (re, im) = twin[j].step_eigenvalue;
            Some((
                band[i].frequency_hz,
                model.damping_ratio(i + 1),
                Complex::new(re, im),
            ))
        })
        .collect();
    let at = a.transpose();
    let mut terms = Vec::with_capacity(2 * pairs.len());
    let mut modes = Vec::with_capacity(pairs.len());
    for (f_hz, zeta, lambda) in pairs {
        let v = eigenvector(&a, lambda)?;
        let w = eigenvector(&at, lambda)?;
        let norm: Complex<f64> = w.iter().zip(v.iter()).map(|(p, q)| p * q).sum();
        if norm.norm() < 1e-12 {
            return Err(TwinError::Numerical {
                what: "eigenvalue placement",
                message: format!("left and right eigenvectors at {f_hz:.3} Hz are orthogonal"),
            });
        }
        let w: DVector<Complex<f64>> = w / norm;
        let omega = 2.0 * std::f64::consts::PI * f_hz;
        let target = (Complex::new(-zeta, (1.0 - zeta * zeta).sqrt()) * omega * h).exp();
        let mu = target / lambda - Complex::new(1.0, 0.0);
        let mv: Vec<Complex<f64>> = v.iter().map(|x| mu * x).collect();
        terms.push((
            mv.iter().map(|c| 2.0 * c.re).collect(),
            w.iter().map(|c| c.re).collect(),
        ));
        terms.push((
            mv.iter().map(|c| -2.0 * c.im).collect(),
            w.iter().map(|c| c.im).collect(),
        ));
        let s = lambda.ln() / h;
        modes.push(PlacedMode {
            from_hz: s.im / (2.0 * std::f64::consts::PI),
            from_damping_ratio: -s.re / s.norm(),
            to_hz: f_hz,
            to_damping_ratio: zeta,
        });
    }
    Ok(StepPlacement { terms, modes })
}
