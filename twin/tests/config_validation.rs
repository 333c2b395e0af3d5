//! Every validation rule rejects bad input with an error that names the offending key.

use twin::config::BeamConfig;
use twin::error::TwinError;

fn key_of(err: TwinError) -> String {
    match err {
        TwinError::Config { key, .. } | TwinError::Parse { key, .. } => key,
        other => panic!("expected a config error, got {other}"),
    }
}

fn rejects(mutate: impl FnOnce(&mut BeamConfig), key: &str) {
    let mut cfg = BeamConfig::qiu2009();
    mutate(&mut cfg);
    let err = cfg
        .validate()
        .expect_err(&format!("a bad {key} must be rejected"));
    let msg = err.to_string();
    assert!(msg.contains(key), "message `{msg}` must name `{key}`");
    assert_eq!(key_of(err), key);
}

#[test]
fn the_embedded_rig_is_valid_and_carries_the_papers_numbers() {
    let cfg = BeamConfig::qiu2009();
    assert_eq!(cfg.beam.length_m, 0.62);
    assert_eq!(cfg.beam.width_m, 0.16);
    assert_eq!(cfg.beam.thickness_m, 1.78e-3);
    assert_eq!(cfg.beam.youngs_modulus_pa, 34.64e9);
    assert_eq!(cfg.beam.density_kg_m3, 1865.0);
    assert_eq!(cfg.accelerometer.mass_kg, 0.050);
    assert_eq!(cfg.accelerometer.position_m, 0.60);
    assert_eq!((cfg.actuator.x1_m, cfg.actuator.x2_m), (0.02, 0.07));
    assert_eq!((cfg.sensor.x3_m, cfg.sensor.x4_m), (0.05, 0.10));
    assert_eq!(cfg.actuator.d31_m_per_v, -166e-12);
    let t = cfg
        .targets
        .as_ref()
        .expect("the paper rig has measured targets");
    assert_eq!(t.frequencies_hz, [2.50, 16.41]);
    assert_eq!(t.damping_ratios[0], 0.0052);
}

/// `rejects!(section.field = bad, …)`: each bad value, set alone on the paper rig, is rejected
/// with an error naming the key `section.field`.
macro_rules! rejects {
    ($section:ident . $field:ident = $($bad:expr),+ $(,)?) => {
        $(rejects(
            |c| c.$section.$field = $bad,
            concat!(stringify!($section), ".", stringify!($field)),
        );)+
    };
}

#[test]
fn beam_rules_name_their_keys() {
    rejects!(beam.length_m = 0.0, f64::NAN);
    rejects!(beam.width_m = -0.1);
    rejects!(beam.thickness_m = f64::INFINITY, 0.2);
    rejects!(beam.youngs_modulus_pa = 0.0);
    rejects!(beam.poisson_ratio = 0.7);
    rejects!(beam.density_kg_m3 = -1.0);
}

#[test]
fn accelerometer_rules_name_their_keys() {
    rejects!(accelerometer.mass_kg = -0.01, f64::NAN);
    rejects!(accelerometer.position_m = 0.0, 0.7);
}

#[test]
fn actuator_rules_name_their_keys() {
    rejects!(actuator.x1_m = -0.01, f64::NAN);
    rejects!(actuator.x2_m = 0.01, 0.0, 0.9);
    rejects!(actuator.patch_width_m = 0.0, 0.1);
    rejects!(actuator.thickness_m = 0.0);
    rejects!(actuator.patches_per_side = 0);
    rejects!(actuator.youngs_modulus_pa = -1.0);
    rejects!(actuator.poisson_ratio = -2.0);
    rejects!(actuator.density_kg_m3 = 0.0);
    rejects!(actuator.d31_m_per_v = 0.0, f64::NAN);
    rejects!(actuator.moment_scale = f64::INFINITY);
}

#[test]
fn sensor_rules_name_their_keys() {
    rejects!(sensor.x3_m = -1.0, f64::NAN);
    rejects!(sensor.x4_m = 0.04, 0.0, 1.0);
    rejects!(sensor.width_m = 0.0, 0.2);
    rejects!(sensor.thickness_m = -1e-3);
    rejects!(sensor.youngs_modulus_pa = 0.0);
    rejects!(sensor.density_kg_m3 = 0.0);
    rejects!(sensor.d31_m_per_v = 0.0, f64::INFINITY);
}

#[test]
fn target_rules_name_their_keys() {
    rejects(
        |c| c.targets.as_mut().unwrap().frequencies_hz[0] = 0.0,
        "targets.frequencies_hz[0]",
    );
    rejects(
        |c| c.targets.as_mut().unwrap().frequencies_hz[1] = f64::NAN,
        "targets.frequencies_hz[1]",
    );
    rejects(
        |c| c.targets.as_mut().unwrap().frequencies_hz[1] = 1.0,
        "targets.frequencies_hz[1]",
    );
    rejects(
        |c| c.targets.as_mut().unwrap().damping_ratios[0] = 0.0,
        "targets.damping_ratios[0]",
    );
    rejects(
        |c| c.targets.as_mut().unwrap().damping_ratios[1] = 0.5,
        "targets.damping_ratios[1]",
    );
}

#[test]
fn twin_rules_name_their_keys() {
    rejects!(twin.segments = 1, 10_000);
    // #16 item 8: a nanosecond tick made a 0.01 s run take ten million ticks. At 0.05 s the
    // Nyquist frequency (10 Hz) is below f2.
    rejects!(twin.tick_s = 0.0, 0.5, 1e-9, 0.05);
    rejects!(twin.substeps = 0);
    rejects(
        |c| c.twin.gravity_mps2[2] = f64::NAN,
        "twin.gravity_mps2[2]",
    );
}

#[test]
fn model_rules_name_their_keys() {
    rejects!(beam.clamp_rotational_stiffness_nm_per_rad = Some(0.0));
    rejects!(accelerometer.rotary_inertia_kgm2 = -1e-6);
    rejects!(model.patch_stiffness_factor = 1.5);
    rejects!(model.damping_ratio = Some(0.0));
    rejects!(model.fe_elements = 2);
    rejects(
        |c| {
            c.targets = None;
            c.model.damping_law = twin::config::DampingLaw::Rayleigh;
        },
        "model.damping_law",
    );
}

fn parse_with(find: &str, replace: &str) -> TwinError {
    let text = twin::config::QIU2009_TOML.replacen(find, replace, 1);
    assert_ne!(text, twin::config::QIU2009_TOML, "edit `{find}` must apply");
    BeamConfig::from_toml_str(&text).expect_err("edited config must be rejected")
}

#[test]
fn toml_errors_name_the_key() {
    let e = parse_with("length_m = 0.62", "length_m = \"long\"");
    assert_eq!(key_of(e), "beam.length_m");
    let e = parse_with("mass_kg = 0.050", "mass_kg = 0.050\nmass_g = 50");
    let msg = e.to_string();
    assert!(msg.contains("mass_g"), "{msg}");
    let e = parse_with("segments = 20", "segments = -3");
    assert_eq!(key_of(e), "twin.segments");
    let e = parse_with("position_m = 0.60 ", "");
    let msg = e.to_string();
    assert!(msg.contains("position_m"), "{msg}");
}

#[test]
fn validation_is_also_applied_on_parse() {
    let e = parse_with("x2_m = 0.07", "x2_m = 0.01");
    assert_eq!(key_of(e), "actuator.x2_m");
}

#[test]
fn a_parse_error_names_the_line_and_the_key_never_a_comment() {
    // #16 item 9: an unknown top-level key was reported "near key `# SI units…`".
    let text = "# SI units = everywhere\nname = \"x\"\nbogus = 1\n";
    let err = BeamConfig::from_toml_str(text).expect_err("an unknown key");
    let msg = err.to_string();
    assert!(msg.contains("line 3") && !msg.contains('#'), "{msg}");
    assert_eq!(key_of(err), "bogus");
    let err = BeamConfig::from_toml_str("[beam]\nlength_m = 0.62 # m\nbogus = 1\n").unwrap_err();
    assert_eq!(key_of(err), "beam.bogus");
    let err = BeamConfig::from_toml_str("[beam]\nlength_m = \"long\"\n").unwrap_err();
    assert!(err.to_string().contains("line 2"), "{err}");
    assert_eq!(key_of(err), "beam.length_m");
    // A missing field names its table, not the key before the table.
    let text: String = twin::config::QIU2009_TOML
        .lines()
        .filter(|l| !l.starts_with("length_m"))
        .map(|l| format!("{l}\n"))
        .collect();
    let err = BeamConfig::from_toml_str(&text).unwrap_err();
    assert!(err.to_string().contains("length_m"), "{err}");
    assert_eq!(key_of(err), "beam");
}
