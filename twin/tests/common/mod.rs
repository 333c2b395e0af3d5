//! What the integration tests of `twin` share: the tolerance assertion, the default rig
//! with its tuned joint parameters (tuned once per test binary), and a run of a shipped law.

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

/// The embedded Qiu et al. 2009 rig and its tuned joint parameters, tuned once per test binary.
#[allow(dead_code)] // not every test binary uses it
pub fn rig() -> &'static (twin::config::BeamConfig, twin::model::JointParams) {
    static RIG: std::sync::OnceLock<(twin::config::BeamConfig, twin::model::JointParams)> =
        std::sync::OnceLock::new();
    RIG.get_or_init(|| {
        let cfg = twin::config::BeamConfig::qiu2009();
        let p = twin::model::tuned_params(&cfg).expect("the default rig tunes");
        (cfg, p)
    })
}

/// `simulate` of a shipped law (`None`: open loop) on `model`, no log, no shapes.
#[allow(dead_code)] // not every test binary uses it
pub fn run_law(
    cfg: &twin::config::BeamConfig,
    params: &twin::model::JointParams,
    preset: Option<&str>,
    excitation: twin::model::Excitation,
    model: twin::model::TwinModel,
    duration_s: f64,
) -> twin::runs::simulate::RunResult {
    let controller = preset.map(|p| {
        let text = twin::config::preset(p).expect("a shipped preset");
        twin::config::ControllerSpec::from_toml(text).expect("a valid preset")
    });
    let spec = twin::runs::simulate::RunSpec {
        controller,
        excitation,
        duration_s,
        shape_rate_hz: 0.0,
        log_path: None,
        model,
    };
    twin::runs::simulate::simulate(cfg, params, &spec).expect("the run")
}
