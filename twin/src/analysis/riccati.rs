//! The discrete algebraic Riccati equation, X = AᵀXA − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q, by the
//! structured doubling algorithm (Chu, Fan, Lin & Wang 2004, "Structure-preserving algorithms
//! for periodic discrete-time algebraic Riccati equations"; Lin & Xu 2006): quadratically
//! convergent, no inverse of A (the plant's delay states make it singular), only inverses of
//! I + G·H with G, H ⪰ 0. No well-kept Rust crate solves it (the ones on crates.io iterate the
//! Riccati difference equation, which on a lightly damped beam needs 10⁵ steps), so it is
//! written here on nalgebra and tested against SciPy's `solve_discrete_are` (tests/tests/
//! cli_plant.rs).

use nalgebra::DMatrix;

use crate::error::TwinError;

fn numerical(message: impl Into<String>) -> TwinError {
    TwinError::Numerical {
        what: "Riccati equation",
        message: message.into(),
    }
}

/// The symmetric part (the iteration keeps its matrices symmetric only up to rounding).
fn sym(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

/// The stabilising solution X of the DARE for (A, B, Q, R); Q ⪰ 0 symmetric, R ≻ 0
/// symmetric, (A, B) stabilisable and (A, Q) detectable.
pub fn solve_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, TwinError> {
    let n = a.nrows();
    let m = b.ncols();
    if a.ncols() != n || b.nrows() != n || q.shape() != (n, n) || r.shape() != (m, m) {
        return Err(numerical(format!(
            "shapes: A {:?}, B {:?}, Q {:?}, R {:?}",
            a.shape(),
            b.shape(),
            q.shape(),
            r.shape()
        )));
    }
    if [a, b, q, r]
        .iter()
        .any(|x| x.iter().any(|v| !v.is_finite()))
    {
        return Err(numerical("non-finite entries"));
    }
    let r_inv = r
        .clone()
        .cholesky()
        .ok_or_else(|| numerical("R is not positive definite"))?
        .inverse();
    let id = DMatrix::<f64>::identity(n, n);
    let mut ak = a.clone();
    let mut gk = sym(&(b * &r_inv * b.transpose()));
    let mut hk = sym(q);
    for _ in 0..200 {
        let w = &id + &gk * &hk;
        let lu = w.lu();
        // W⁻¹A and W⁻¹G.
        let wa = lu
            .solve(&ak)
            .ok_or_else(|| numerical("I + G·H is singular"))?;
        let wg = lu
            .solve(&gk)
            .ok_or_else(|| numerical("I + G·H is singular"))?;
        let a_next = &ak * &wa;
        let g_next = sym(&(&gk + &ak * &wg * ak.transpose()));
        let h_next = sym(&(&hk + ak.transpose() * &hk * &wa));
        let change = (&h_next - &hk).norm();
        let scale = h_next.norm().max(f64::MIN_POSITIVE);
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if !change.is_finite() {
            return Err(numerical("the doubling iteration diverged"));
        }
        if change <= 1e-15 * scale {
            return Ok(hk);
        }
    }
    Err(numerical(
        "the doubling iteration did not converge in 200 steps (is (A, B) stabilisable and \
         (A, Q) detectable?)",
    ))
}

/// The LQR gain K = (R + BᵀXB)⁻¹BᵀXA for u = −K·x, and X.
pub fn dlqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), TwinError> {
    let x = solve_dare(a, b, q, r)?;
    let s = r + b.transpose() * &x * b;
    let k = s
        .lu()
        .solve(&(b.transpose() * &x * a))
        .ok_or_else(|| numerical("R + BᵀXB is singular"))?;
    Ok((k, x))
}

/// The steady-state Kalman filter of x[k+1] = A x + G w, y = C x + v (cov w = W, cov v = V):
/// the a-priori error covariance P (of x̂[k|k−1]) and the measurement-update gain
/// M = P Cᵀ (C P Cᵀ + V)⁻¹ (x̂[k|k] = x̂[k|k−1] + M (y − C x̂[k|k−1])).
pub fn dlqe(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    c: &DMatrix<f64>,
    w: &DMatrix<f64>,
    v: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), TwinError> {
    let qn = sym(&(g * w * g.transpose()));
    let p = solve_dare(&a.transpose(), &c.transpose(), &qn, v)?;
    let s = c * &p * c.transpose() + v;
    // M = P Cᵀ S⁻¹ = (S⁻¹ C P)ᵀ (S, P symmetric).
    let m = s
        .lu()
        .solve(&(c * &p))
        .ok_or_else(|| numerical("C P Cᵀ + V is singular"))?
        .transpose();
    Ok((m, p))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// MATLAB's `dare` documentation example: A = [-0.9 -0.3; 0.7 0.1], B = [1; 1],
    /// Q = diag(1, 3), R = 0.1 gives X = [4.7687 0.9438; 0.9438 3.2369],
    /// G = [-0.2216 -0.1297].
    #[test]
    fn matches_the_matlab_documentation_example() {
        let a = DMatrix::from_row_slice(2, 2, &[-0.9, -0.3, 0.7, 0.1]);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
        let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 3.0]);
        let r = DMatrix::from_element(1, 1, 0.1);
        let (k, x) = dlqr(&a, &b, &q, &r).expect("solves");
        let want = [4.7687, 0.9438, 0.9438, 3.2369];
        for (i, w) in want.iter().enumerate() {
            assert!((x[(i / 2, i % 2)] - w).abs() < 1e-4, "X = {x}");
        }
        assert!((k[(0, 0)] + 0.2216).abs() < 1e-4 && (k[(0, 1)] + 0.1297).abs() < 1e-4);
        // The residual of the equation itself.
        let s = &r + b.transpose() * &x * &b;
        let res = a.transpose() * &x * &a
            - &x
            - a.transpose()
                * &x
                * &b
                * s.try_inverse().expect("invertible")
                * b.transpose()
                * &x
                * &a
            + &q;
        assert!(res.norm() < 1e-12 * x.norm(), "residual {res}");
    }

    /// The scalar DARE with a = b = q = r = 1 reads x = x − x²/(1 + x) + 1, i.e.
    /// x² − x − 1 = 0: x = (1 + √5)/2.
    #[test]
    fn scalar_case_is_the_golden_ratio() {
        let one = DMatrix::from_element(1, 1, 1.0);
        let x = solve_dare(&one, &one, &one, &one).expect("solves");
        assert!((x[(0, 0)] - (1.0 + 5f64.sqrt()) / 2.0).abs() < 1e-14);
    }

    #[test]
    fn a_singular_a_is_fine_and_bad_r_is_refused() {
        // A pure delay (nilpotent A): the doubling never inverts A.
        let a = DMatrix::from_row_slice(3, 3, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let b = DMatrix::from_row_slice(3, 1, &[1.0, 0.0, 0.0]);
        let q = DMatrix::identity(3, 3);
        let x = solve_dare(&a, &b, &q, &DMatrix::from_element(1, 1, 1.0)).expect("solves");
        // x = Q + AᵀXA − … is finite and ⪰ Q.
        assert!(x[(0, 0)] >= 1.0 && x.iter().all(|v| v.is_finite()));
        assert!(solve_dare(&a, &b, &q, &DMatrix::from_element(1, 1, -1.0)).is_err());
    }
}
