//! Modal analysis of the twin: the chain's linear (M, K) model in joint coordinates, and the
//! eigen-analysis of the twin's *actual* discrete step map, linearised by finite differences
//! of one rapier substep.

use nalgebra::{Complex, DMatrix, DVector};

use crate::error::TwinError;
use crate::model::chain::{Beam, ChainState};
use crate::model::layout::ChainLayout;
use crate::reference::FeMode;

/// One mode of the twin's discrete step map.
#[derive(Debug, Clone, PartialEq)]
pub struct TwinMode {
    /// Damped natural frequency |s|/(2π)·√(1−ζ²) from s = ln(λ)/h.
    pub frequency_hz: f64,
    /// Damping ratio −Re(s)/|s| (includes the integrator's own numerical damping).
    pub damping_ratio: f64,
    /// Deflection shape at the joints and tip, x positions in `shape_x_m` (normalised, tip > 0
    /// for odd modes' convention: largest-magnitude entry positive).
    pub shape: Vec<f64>,
    /// Positions of `shape` samples (joint positions and the tip).
    pub shape_x_m: Vec<f64>,
    /// The step map's eigenvalue λ (upper half-plane), as (re, im).
    pub step_eigenvalue: (f64, f64),
}

/// Linearise one substep x⁺ = A x (x = [θ; θ̇]) of the beam around rest by central differences.
/// The beam is left at rest afterwards.
pub fn linearize_substep(beam: &mut Beam, eps_rad: f64) -> Result<DMatrix<f64>, TwinError> {
    let n = beam.layout().segments();
    let rest = ChainState {
        angle_rad: vec![0.0; n],
        rate_rad_s: vec![0.0; n],
    };
    // Probe velocities scaled by a typical frequency so both halves are equally well resolved.
    let h = beam.substep_s();
    let eps_v = eps_rad / h;
    let mut a = DMatrix::<f64>::zeros(2 * n, 2 * n);
    let probe = |beam: &mut Beam, k: usize, sign: f64| -> Result<Vec<f64>, TwinError> {
        let mut s = rest.clone();
        if k < n {
            s.angle_rad[k] = sign * eps_rad;
        } else {
            s.rate_rad_s[k - n] = sign * eps_v;
        }
        beam.set_state(&s)?;
        beam.substep();
        let out = beam.state();
        Ok(out.angle_rad.into_iter().chain(out.rate_rad_s).collect())
    };
    for k in 0..2 * n {
        let plus = probe(beam, k, 1.0)?;
        let minus = probe(beam, k, -1.0)?;
        let scale = if k < n { eps_rad } else { eps_v };
        for r in 0..2 * n {
            a[(r, k)] = (plus[r] - minus[r]) / (2.0 * scale);
        }
    }
    beam.set_state(&rest)?;
    Ok(a)
}

/// Eigen-analysis of a step map A with step h: modes sorted by frequency, with shapes.
pub fn discrete_modes(
    a: &DMatrix<f64>,
    h: f64,
    layout: &ChainLayout,
    length_m: f64,
    count: usize,
) -> Result<Vec<TwinMode>, TwinError> {
    let n = a.nrows() / 2;
    let eig = a.clone().complex_eigenvalues();
    let mut poles: Vec<(f64, f64, Complex<f64>)> = eig
        .iter()
        .filter(|l| l.im > 1e-12)
        .map(|l| {
            let s = l.ln() / h;
            let wn = s.norm();
            let zeta = -s.re / wn;
            (s.im / (2.0 * std::f64::consts::PI), zeta, *l)
        })
        .collect();
    poles.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut shape_x: Vec<f64> = layout.joint_x_m.clone();
    shape_x.push(length_m);
    let mut out = Vec::new();
    for (f, z, lambda) in poles.into_iter().take(count) {
        let v = eigenvector(a, lambda)?;
        // Joint angles → deflection at each joint and the tip (small-angle chain kinematics).
        let theta: Vec<Complex<f64>> = (0..n).map(|j| v[j]).collect();
        let defl: Vec<Complex<f64>> = shape_x
            .iter()
            .map(|&x| {
                theta
                    .iter()
                    .zip(&layout.joint_x_m)
                    .filter(|(_, xj)| **xj < x)
                    .map(|(t, xj)| *t * (x - xj))
                    .sum()
            })
            .collect();
        let (rot, big) = real_rotation(&defl);
        let shape: Vec<f64> = defl.iter().map(|d| (d * rot).re / big).collect();
        out.push(TwinMode {
            frequency_hz: f,
            damping_ratio: z,
            shape,
            shape_x_m: shape_x.clone(),
            step_eigenvalue: (lambda.re, lambda.im),
        });
    }
    Ok(out)
}

/// The unit phase that turns a complex shape's largest entry real and positive, and that
/// entry's magnitude.
pub(crate) fn real_rotation(v: &[Complex<f64>]) -> (Complex<f64>, f64) {
    let big = v
        .iter()
        .copied()
        .max_by(|p, q| p.norm().total_cmp(&q.norm()))
        .unwrap_or(Complex::new(1.0, 0.0));
    (big.conj() / big.norm().max(1e-300), big.norm())
}

/// Inverse iteration for the eigenvector of A at a (complex) eigenvalue.
pub(crate) fn eigenvector(
    a: &DMatrix<f64>,
    lambda: Complex<f64>,
) -> Result<DVector<Complex<f64>>, TwinError> {
    let n = a.nrows();
    let shift = lambda * Complex::new(1.0 + 1e-10, 1e-10);
    let mut ac: DMatrix<Complex<f64>> = a.map(|x| Complex::new(x, 0.0));
    for i in 0..n {
        ac[(i, i)] -= shift;
    }
    let lu = ac.lu();
    let mut v = DVector::from_element(n, Complex::new(1.0, 0.0));
    for _ in 0..4 {
        v = lu.solve(&v).ok_or(TwinError::Numerical {
            what: "inverse iteration",
            message: "singular shifted matrix".into(),
        })?;
        let norm = v.norm();
        v /= Complex::new(norm, 0.0);
    }
    Ok(v)
}

/// Modal analysis of a beam's step map: the lowest `count` modes.
pub fn twin_modes(beam: &mut Beam, count: usize) -> Result<Vec<TwinMode>, TwinError> {
    let a = linearize_substep(beam, 1e-7)?;
    let layout = beam.layout().clone();
    let length = beam.config().beam.length_m;
    discrete_modes(&a, beam.substep_s(), &layout, length, count)
}

/// MAC of two real shapes sampled at the same points.
pub fn mac(a: &[f64], b: &[f64]) -> f64 {
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
    let d = dot(a, a) * dot(b, b);
    if d > 0.0 {
        dot(a, b).powi(2) / d
    } else {
        0.0
    }
}

/// `w` (sampled at `x_m`, increasing) interpolated linearly at `at_m`.
pub fn interpolate(x_m: &[f64], w: &[f64], at_m: f64) -> f64 {
    let i = x_m.partition_point(|x| *x < at_m).clamp(1, x_m.len() - 1);
    let (x0, x1) = (x_m[i - 1], x_m[i]);
    let f = if x1 > x0 {
        (at_m - x0) / (x1 - x0)
    } else {
        0.0
    };
    w[i - 1] + f * (w[i] - w[i - 1])
}

/// MAC of a twin mode's deflection shape against an FE mode's, at the twin's joints and tip.
pub fn fe_shape_mac(t: &TwinMode, f: &FeMode) -> f64 {
    let fe: Vec<f64> = t
        .shape_x_m
        .iter()
        .map(|x| interpolate(&f.x_m, &f.w, *x))
        .collect();
    mac(&t.shape, &fe)
}

/// Pair each FE mode, in order, with the not yet taken step-map mode of best MAC among `twin`
/// (at high ωh the integrator can reorder frequencies, so order alone will not do); a mode whose
/// best MAC is below `min_mac` (or with no mode left) stays unpaired: `None`.
pub fn pair_by_mac<'a>(
    twin: &[TwinMode],
    fe: impl IntoIterator<Item = &'a FeMode>,
    min_mac: f64,
) -> Vec<Option<(usize, f64)>> {
    let mut used = vec![false; twin.len()];
    fe.into_iter()
        .map(|f| {
            let (j, m) = twin
                .iter()
                .enumerate()
                .filter(|(j, _)| !used[*j])
                .map(|(j, t)| (j, fe_shape_mac(t, f)))
                .max_by(|a, b| a.1.total_cmp(&b.1))?;
            (m >= min_mac).then(|| {
                used[j] = true;
                (j, m)
            })
        })
        .collect()
}
