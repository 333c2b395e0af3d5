//! What the integration tests of `twin` share: the tolerance assertion.

/// Assert that `got` is within `tol` of `want` (|got − want| < tol); the failure names the
/// expression, both values and the tolerance, then any extra format arguments.
macro_rules! assert_near {
    ($got:expr, $want:expr, $tol:expr $(,)?) => {
        assert_near!($got, $want, $tol, "")
    };
    ($got:expr, $want:expr, $tol:expr, $($fmt:tt)+) => {{
        let (got, want, tol): (f64, f64, f64) = ($got, $want, $tol);
        assert!(
            (got - want).abs() < tol,
            "{} = {got}, want {want} ± {tol} {}",
            stringify!($got),
            format_args!($($fmt)+)
        );
    }};
}
