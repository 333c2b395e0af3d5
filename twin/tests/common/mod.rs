//! What the integration tests of `twin` share: the tolerance assertion, the default rig
//! with its tuned joint parameters (tuned once per test binary), a run of a shipped law, a
//! logged open-loop run, a training session and a DAQ logger's import spec. The tests of the
//! command line (`twin/cli/tests`) include it too.

// `assert_near!`: the same macro as the end-to-end tests' (`beamtwin_tests::assert_near`).
#[macro_use]
#[path = "../../../tests/src/assert_near.rs"]
mod assert_near;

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

/// An open-loop run of `excitation` for `duration_s` on `cfg`, logged to MCAP (a temporary
/// file named after `name`, removed once read) and read back.
#[allow(dead_code)] // not every test binary uses it
pub fn open_loop_log(
    cfg: &twin::config::BeamConfig,
    params: &twin::model::JointParams,
    excitation: twin::model::Excitation,
    duration_s: f64,
    name: &str,
) -> hw::log::RunLog {
    let path = std::env::temp_dir().join(format!("beamtwin-{name}-{}.mcap", std::process::id()));
    let spec = twin::runs::simulate::RunSpec {
        controller: None,
        excitation,
        duration_s,
        shape_rate_hz: 0.0,
        log_path: Some(path.clone()),
        model: Default::default(),
    };
    twin::runs::simulate::simulate(cfg, params, &spec).expect("the run");
    let log = hw::log::read_log(&path).expect("the run's log reads back");
    std::fs::remove_file(&path).ok();
    log
}

/// A training session of `scenario` on the paper rig ([`rig`]) with the default twin model
/// and no script, logging to `log` when given.
#[allow(dead_code)] // not every test binary uses it
pub fn training_session(
    scenario: twin::train::Scenario,
    log: Option<&std::path::Path>,
) -> twin::train::Session {
    let (cfg, params) = rig();
    let script = twin::train::Script::default();
    twin::train::Session::new(cfg, params, Default::default(), scenario, script, log)
        .expect("the session starts")
}

/// How `import` reads a DAQ logger's CSV of the rig: the columns `map` names, time stamps in
/// ms, the accelerometer in volts, the PZT sensor as 12-bit codes over ±10 V and the D/A
/// output times `dac_scale`; the run was excited by `excitation`.
#[allow(dead_code)] // not every test binary uses it
pub fn daq_import_spec(map: &str, dac_scale: f64, excitation: &str) -> twin::import::ImportSpec {
    use twin::import::Scale;
    twin::import::ImportSpec {
        map: twin::import::ColumnMap::parse(map).expect("a valid column map"),
        time_unit_s: 1e-3,
        scales: [
            Scale::Factor(1.0),
            Scale::parse("pzt_v", "counts:12:10").expect("a valid scale"),
            Scale::Factor(dac_scale),
        ],
        excitation: excitation.into(),
    }
}
