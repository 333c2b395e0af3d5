//! The tolerance assertion, shared by this crate's tests and by the integration tests of `twin`
//! (`twin/tests/common/mod.rs` and `twin/cli/tests` include this file by path; keep it free of
//! anything but the macro).

/// Assert that `got` is within `tol` of `want` (|got − want| < tol); the failure names the
/// expression, both values and the tolerance, then any extra format arguments.
#[macro_export]
macro_rules! assert_near {
    ($got:expr, $want:expr, $tol:expr $(,)?) => {
        $crate::assert_near!($got, $want, $tol, "")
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
