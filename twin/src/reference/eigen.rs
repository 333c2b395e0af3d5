//! The generalized symmetric eigenproblem K x = λ M x (Cholesky reduction), shared by the FE
//! reference and the twin's linear chain model.

use nalgebra::{DMatrix, DVector};

use crate::error::TwinError;

/// Solve K φ = λ M φ for symmetric K and SPD M: eigenvalues ascending, M-normalised vectors.
pub fn generalized_symmetric_eigen(
    k: &DMatrix<f64>,
    m: &DMatrix<f64>,
) -> Result<(Vec<f64>, DMatrix<f64>), TwinError> {
    let chol = m.clone().cholesky().ok_or(TwinError::Numerical {
        what: "generalized eigenproblem",
        message: "mass matrix is not positive definite".into(),
    })?;
    let l = chol.l();
    let linv = l.clone().try_inverse().ok_or(TwinError::Numerical {
        what: "generalized eigenproblem",
        message: "singular Cholesky factor".into(),
    })?;
    let c = &linv * k * linv.transpose();
    let c = 0.5 * (&c + c.transpose());
    let eig = c.symmetric_eigen();
    let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
    order.sort_by(|a, b| eig.eigenvalues[*a].total_cmp(&eig.eigenvalues[*b]));
    let n = order.len();
    let mut vecs = DMatrix::<f64>::zeros(n, n);
    let mut vals = Vec::with_capacity(n);
    let lt = linv.transpose();
    for (col, &i) in order.iter().enumerate() {
        vals.push(eig.eigenvalues[i]);
        let y: DVector<f64> = eig.eigenvectors.column(i).into_owned();
        let phi = &lt * y;
        vecs.set_column(col, &phi);
    }
    Ok((vals, vecs))
}
