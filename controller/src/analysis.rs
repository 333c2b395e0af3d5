//! Linear analysis of the loop: discrete state-space blocks, series/feedback composition,
//! closed-loop eigenvalues, and the Hurwitz check the paper applies to Eq. 20.
//!
//! Every linear block of this crate reports its exact discrete model ([`Siso`]); a law's
//! small-signal model is the series of its blocks. Closing it around a plant model (the twin
//! supplies one from its own step map) gives the closed-loop eigenvalues, from which each
//! mode's frequency and damping follow by ζ = −ln|λ| / |ln λ|.

use nalgebra::{Complex, DMatrix, DVector, RowDVector};

use crate::error::{param, ControllerError};
use crate::signal::Input;

/// A discrete single-input single-output state-space model:
/// x(k+1) = A·x(k) + B·u(k), y(k) = C·x(k) + D·u(k).
#[derive(Debug, Clone, PartialEq)]
pub struct Siso {
    /// State matrix.
    pub a: DMatrix<f64>,
    /// Input column.
    pub b: DVector<f64>,
    /// Output row.
    pub c: RowDVector<f64>,
    /// Feed-through.
    pub d: f64,
}

impl Siso {
    /// A static gain (no state).
    pub fn gain(k: f64) -> Self {
        Siso {
            a: DMatrix::zeros(0, 0),
            b: DVector::zeros(0),
            c: RowDVector::zeros(0),
            d: k,
        }
    }

    /// A first-order section y = d·u + s, s(k+1) = b·u + a·s.
    pub fn first_order(a: f64, b: f64, d: f64) -> Self {
        Siso {
            a: DMatrix::from_element(1, 1, a),
            b: DVector::from_element(1, b),
            c: RowDVector::from_element(1, 1.0),
            d,
        }
    }

    /// Number of states.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// `self` followed by `next` (u → self → next → y).
    pub fn then(&self, next: &Siso) -> Siso {
        let (n1, n2) = (self.order(), next.order());
        let mut a = DMatrix::zeros(n1 + n2, n1 + n2);
        a.view_mut((0, 0), (n1, n1)).copy_from(&self.a);
        a.view_mut((n1, n1), (n2, n2)).copy_from(&next.a);
        a.view_mut((n1, 0), (n2, n1))
            .copy_from(&(&next.b * &self.c));
        let mut b = DVector::zeros(n1 + n2);
        b.rows_mut(0, n1).copy_from(&self.b);
        b.rows_mut(n1, n2).copy_from(&(&next.b * self.d));
        let mut c = RowDVector::zeros(n1 + n2);
        c.columns_mut(0, n1).copy_from(&(&self.c * next.d));
        c.columns_mut(n1, n2).copy_from(&next.c);
        Siso {
            a,
            b,
            c,
            d: next.d * self.d,
        }
    }

    /// `self` + `other` driven by the same input.
    pub fn plus(&self, other: &Siso) -> Siso {
        let (n1, n2) = (self.order(), other.order());
        let mut a = DMatrix::zeros(n1 + n2, n1 + n2);
        a.view_mut((0, 0), (n1, n1)).copy_from(&self.a);
        a.view_mut((n1, n1), (n2, n2)).copy_from(&other.a);
        let mut b = DVector::zeros(n1 + n2);
        b.rows_mut(0, n1).copy_from(&self.b);
        b.rows_mut(n1, n2).copy_from(&other.b);
        let mut c = RowDVector::zeros(n1 + n2);
        c.columns_mut(0, n1).copy_from(&self.c);
        c.columns_mut(n1, n2).copy_from(&other.c);
        Siso {
            a,
            b,
            c,
            d: self.d + other.d,
        }
    }

    /// Scale the output by `k`.
    pub fn scaled(&self, k: f64) -> Siso {
        Siso {
            a: self.a.clone(),
            b: self.b.clone(),
            c: &self.c * k,
            d: self.d * k,
        }
    }

    /// Frequency response H(e^{jωT}) at `f_hz` for period `dt_s`.
    pub fn response(&self, f_hz: f64, dt_s: f64) -> Complex<f64> {
        let n = self.order();
        let z = Complex::from_polar(1.0, 2.0 * std::f64::consts::PI * f_hz * dt_s);
        if n == 0 {
            return Complex::new(self.d, 0.0);
        }
        // (zI − A) x = B, H = C x + D.
        let m = DMatrix::from_fn(n, n, |i, j| {
            let a = Complex::new(-self.a[(i, j)], 0.0);
            if i == j {
                a + z
            } else {
                a
            }
        });
        let rhs = DVector::from_fn(n, |i, _| Complex::new(self.b[i], 0.0));
        let x = m.lu().solve(&rhs).unwrap_or_else(|| DVector::zeros(n));
        let cx: Complex<f64> = (0..n).map(|i| x[i] * self.c[i]).sum();
        cx + self.d
    }
}

/// A plant with a strictly proper output (no feed-through): what the loop can be closed around.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant(pub Siso);

/// Close u = K(y) around a plant (positive-sign convention: K includes the law's own minus).
/// Returns the closed-loop state matrix over [plant states; controller states].
pub fn close_loop(plant: &Plant, law: &Siso) -> Result<DMatrix<f64>, ControllerError> {
    let p = &plant.0;
    if p.d != 0.0 {
        return Err(param("plant.d", "the plant must have no feed-through"));
    }
    let (np, nk) = (p.order(), law.order());
    let mut a = DMatrix::zeros(np + nk, np + nk);
    a.view_mut((0, 0), (np, np))
        .copy_from(&(&p.a + &p.b * &p.c * law.d));
    a.view_mut((0, np), (np, nk)).copy_from(&(&p.b * &law.c));
    a.view_mut((np, 0), (nk, np)).copy_from(&(&law.b * &p.c));
    a.view_mut((np, np), (nk, nk)).copy_from(&law.a);
    Ok(a)
}

/// A law's discrete model from its input channels (in order) to D/A volts:
/// x(k+1) = A·x(k) + B·y(k), u(k) = C·x(k) + D·y(k), y the channels' A/D volts.
#[derive(Debug, Clone, PartialEq)]
pub struct LawModel {
    /// The input channels: the columns of B and D.
    pub inputs: Vec<Input>,
    /// State matrix (n×n).
    pub a: DMatrix<f64>,
    /// Input matrix (n×m).
    pub b: DMatrix<f64>,
    /// Output row (1×n).
    pub c: RowDVector<f64>,
    /// Feed-through (1×m).
    pub d: RowDVector<f64>,
}

impl LawModel {
    /// A single-input model on `input`.
    pub fn single(input: Input, m: &Siso) -> Self {
        LawModel {
            inputs: vec![input],
            a: m.a.clone(),
            b: DMatrix::from_column_slice(m.order(), 1, m.b.as_slice()),
            c: m.c.clone(),
            d: RowDVector::from_element(1, m.d),
        }
    }

    /// No control (u = 0, no state) on `inputs`: the open loop on the same plant.
    pub fn zero(inputs: &[Input]) -> Self {
        LawModel {
            inputs: inputs.to_vec(),
            a: DMatrix::zeros(0, 0),
            b: DMatrix::zeros(0, inputs.len()),
            c: RowDVector::zeros(0),
            d: RowDVector::zeros(inputs.len()),
        }
    }

    /// Number of states.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }
}

/// A plant with one output per channel a law reads, none with feed-through: the D/A volts in,
/// the channels' A/D volts out (rows of `c`, in the law's input order).
#[derive(Debug, Clone, PartialEq)]
pub struct MultiPlant {
    /// State matrix.
    pub a: DMatrix<f64>,
    /// Input column (D/A volts).
    pub b: DVector<f64>,
    /// One output row per channel.
    pub c: DMatrix<f64>,
}

/// Close u = K(y) around a multi-output plant (the plant's rows in the law's input order).
/// Returns the closed-loop state matrix over [plant states; controller states].
pub fn close_loop_multi(
    plant: &MultiPlant,
    law: &LawModel,
) -> Result<DMatrix<f64>, ControllerError> {
    let (np, nk, m) = (plant.a.nrows(), law.order(), law.inputs.len());
    if plant.c.nrows() != m || law.b.ncols() != m || law.d.len() != m {
        return Err(param(
            "plant.c",
            format!(
                "the plant has {} outputs, the law reads {m} channels",
                plant.c.nrows()
            ),
        ));
    }
    let mut a = DMatrix::zeros(np + nk, np + nk);
    let bd = &plant.b * &law.d;
    a.view_mut((0, 0), (np, np))
        .copy_from(&(&plant.a + &bd * &plant.c));
    a.view_mut((0, np), (np, nk))
        .copy_from(&(&plant.b * &law.c));
    a.view_mut((np, 0), (nk, np))
        .copy_from(&(&law.b * &plant.c));
    a.view_mut((np, np), (nk, nk)).copy_from(&law.a);
    Ok(a)
}

/// One discrete eigenvalue read as a continuous mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteMode {
    /// The eigenvalue λ.
    pub eigenvalue: Complex<f64>,
    /// Frequency |ln λ| / (2πT) (Hz).
    pub frequency_hz: f64,
    /// Damping ratio −ln|λ| / |ln λ| (negative: growing).
    pub damping_ratio: f64,
}

/// Eigenvalues of a discrete state matrix as (frequency, damping), sorted by frequency.
pub fn discrete_modes(a: &DMatrix<f64>, dt_s: f64) -> Vec<DiscreteMode> {
    let mut out: Vec<DiscreteMode> = a
        .complex_eigenvalues()
        .iter()
        .filter(|l| l.norm() > 1e-12)
        .map(|&l| {
            let s = l.ln() / dt_s;
            DiscreteMode {
                eigenvalue: l,
                frequency_hz: s.im.abs() / (2.0 * std::f64::consts::PI),
                damping_ratio: -s.re / s.norm(),
            }
        })
        .collect();
    out.sort_by(|x, y| x.frequency_hz.total_cmp(&y.frequency_hz));
    out
}

/// Largest |λ|: the loop is stable when it is below 1.
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    a.complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max)
}

/// Hurwitz criterion for a real polynomial a0·sⁿ + a1·sⁿ⁻¹ + … + an (highest power first,
/// a0 > 0): all leading principal minors of the Hurwitz matrix positive ⇔ all roots in the
/// open left half-plane.
pub fn hurwitz_stable(coeffs: &[f64]) -> bool {
    let n = coeffs.len().saturating_sub(1);
    if n == 0 || coeffs[0] <= 0.0 || coeffs.iter().any(|c| !c.is_finite()) {
        return false;
    }
    let at = |k: isize| -> f64 {
        if k < 0 || k as usize > n {
            0.0
        } else {
            coeffs[k as usize]
        }
    };
    let h = DMatrix::from_fn(n, n, |i, j| at(2 * j as isize - i as isize + 1));
    (1..=n).all(|k| h.view((0, 0), (k, k)).into_owned().determinant() > 0.0)
}

/// Roots of a real polynomial (highest power first) from its companion matrix.
pub fn polynomial_roots(coeffs: &[f64]) -> Vec<Complex<f64>> {
    let n = coeffs.len().saturating_sub(1);
    if n == 0 || coeffs[0] == 0.0 {
        return Vec::new();
    }
    let m = DMatrix::from_fn(n, n, |i, j| {
        if i == 0 {
            -coeffs[j + 1] / coeffs[0]
        } else if i == j + 1 {
            1.0
        } else {
            0.0
        }
    });
    m.complex_eigenvalues().iter().copied().collect()
}

/// The characteristic polynomial of Eq. 20 (single mode, APF with the second-order filter):
/// (s² + 2ζ₁ω₁s + ω₁²)(s² + 2ζ_fω_f s + ω_f²) + K_a·Ψ·s², highest power first.
/// `omega1_rad_s` and the filter from `a_hz`, `b_hz` (Eqs. 13–14); `ka_psi` = K_a·Ψ.
pub fn apf_single_mode_polynomial(
    omega1_rad_s: f64,
    zeta1: f64,
    a_hz: f64,
    b_hz: f64,
    ka_psi: f64,
) -> [f64; 5] {
    let tau = 2.0 * std::f64::consts::PI;
    let (a, b) = (tau * a_hz, tau * b_hz);
    // (s² + p1 s + p0)(s² + q1 s + q0) with q1 = a + b = 2ζ_fω_f, q0 = ab = ω_f².
    let (p1, p0) = (2.0 * zeta1 * omega1_rad_s, omega1_rad_s * omega1_rad_s);
    let (q1, q0) = (a + b, a * b);
    [
        1.0,
        p1 + q1,
        p0 + q0 + p1 * q1 + ka_psi,
        p1 * q0 + p0 * q1,
        p0 * q0,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hurwitz_agrees_with_the_roots_on_known_polynomials() {
        // (s+1)(s+2)(s+3) stable; (s−1)(s+2) not; s² + 1 marginal → not strictly stable.
        assert!(hurwitz_stable(&[1.0, 6.0, 11.0, 6.0]));
        assert!(!hurwitz_stable(&[1.0, 1.0, -2.0]));
        assert!(!hurwitz_stable(&[1.0, 0.0, 1.0]));
        // s³ + s² + s + 2: all coefficients positive yet unstable (a1·a2 < a0·a3).
        assert!(!hurwitz_stable(&[1.0, 1.0, 1.0, 2.0]));
        let roots = polynomial_roots(&[1.0, 1.0, 1.0, 2.0]);
        assert!(roots.iter().any(|r| r.re > 0.0));
    }

    #[test]
    fn a_multi_input_loop_with_one_zero_column_is_the_single_input_loop() {
        // Plant x(k+1) = 0.5 x + u, outputs [x; 2x]; law u = −0.3·y1 + 0·y2 → pole 0.2, and
        // u = −0.1·y2 → pole 0.5 − 0.2 = 0.3.
        let plant = MultiPlant {
            a: DMatrix::from_element(1, 1, 0.5),
            b: DVector::from_element(1, 1.0),
            c: DMatrix::from_column_slice(2, 1, &[1.0, 2.0]),
        };
        let inputs = [Input::Accelerometer, Input::PztSensor];
        let mut k = LawModel::zero(&inputs);
        k.d = RowDVector::from_vec(vec![-0.3, 0.0]);
        assert!((close_loop_multi(&plant, &k).unwrap()[(0, 0)] - 0.2).abs() < 1e-15);
        k.d = RowDVector::from_vec(vec![0.0, -0.1]);
        assert!((close_loop_multi(&plant, &k).unwrap()[(0, 0)] - 0.3).abs() < 1e-15);
        let one = LawModel::zero(&inputs[..1]);
        assert!(
            close_loop_multi(&plant, &one).is_err(),
            "outputs and inputs must agree"
        );
    }

    #[test]
    fn series_of_gains_multiplies_and_feedback_of_a_pure_lag_is_its_pole() {
        let g = Siso::gain(2.0).then(&Siso::gain(3.0));
        assert_eq!(g.d, 6.0);
        // Plant x(k+1) = 0.5 x + u, y = x; u = −0.3 y → pole 0.2.
        let plant = Plant(Siso {
            a: DMatrix::from_element(1, 1, 0.5),
            b: DVector::from_element(1, 1.0),
            c: RowDVector::from_element(1, 1.0),
            d: 0.0,
        });
        let a = close_loop(&plant, &Siso::gain(-0.3)).unwrap();
        assert!((a[(0, 0)] - 0.2).abs() < 1e-15);
        assert!((spectral_radius(&a) - 0.2).abs() < 1e-12);
    }
}
