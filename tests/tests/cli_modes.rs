//! `beamtwin modes`, `tune` and `bench` end to end.

use anyhow::Result;
use beamtwin_tests::{assert_near, beamtwin, beamtwin_json, beamtwin_ok, stderr, tmp_dir};
use serde_json::Value;

fn arr(v: &Value, path: &[&str], len: usize) -> Vec<f64> {
    let mut x = v;
    for p in path {
        x = &x[*p];
    }
    let a = x
        .as_array()
        .unwrap_or_else(|| panic!("{path:?} must be an array in {v}"));
    assert_eq!(a.len(), len, "{path:?}");
    a.iter().map(|e| e.as_f64().expect("number")).collect()
}

#[test]
fn modes_json_has_the_documented_shape_and_the_tuned_twin_hits_its_targets() -> Result<()> {
    let v = beamtwin_json("modes --json", &[]);
    assert_eq!(v["segments"].as_u64(), Some(20));
    assert!(v["substep_s"].as_f64().unwrap() > 0.0);
    let beta_tip = arr(&v, &["analytic", "beta_tip"], 3);
    arr(&v, &["analytic", "beta_no_tip"], 3);
    arr(&v, &["analytic", "hz_no_tip"], 3);
    let hz_tip = arr(&v, &["analytic", "hz_tip"], 3);
    let fe = arr(&v, &["fe", "hz"], 3);
    let untuned = arr(&v, &["twin_untuned", "hz"], 3);
    arr(&v, &["twin_untuned", "damping_ratio"], 3);
    let tuned = arr(&v, &["twin_tuned", "hz"], 3);
    let tuned_z = arr(&v, &["twin_tuned", "damping_ratio"], 3);
    let target = arr(&v, &["targets", "hz"], 2);
    let target_z = arr(&v, &["targets", "damping_ratio"], 2);
    assert_near!(beta_tip[0], 1.664, 1e-3);
    assert_near!(hz_tip[1], 17.11, 6e-3);
    for i in 0..2 {
        assert_near!(untuned[i] / fe[i], 1.0, 0.01);
        assert_near!(tuned[i] / target[i], 1.0, 0.002);
        assert_near!(tuned_z[i] / target_z[i], 1.0, 0.05);
    }
    Ok(())
}

#[test]
fn modes_json_lists_every_mode_below_nyquist_against_the_physical_model() -> Result<()> {
    let v = beamtwin_json("modes --json", &[]);
    let band = &v["band"];
    assert_eq!(band["nyquist_hz"].as_f64(), Some(250.0), "0.5 / 2 ms");
    let modes = band["modes"].as_array().expect("band.modes");
    // The paper beam has five FE modes below 250 Hz (the sixth is above).
    assert_eq!(modes.len(), 5, "{band}");
    let fe = arr(&v, &["fe", "hz"], 3);
    for (i, m) in modes.iter().enumerate() {
        assert_eq!(m["mode"].as_u64(), Some(i as u64 + 1));
        let f = |k: &str| {
            m[k].as_f64()
                .unwrap_or_else(|| panic!("band mode {}: {k}", i + 1))
        };
        assert!(f("model_hz") < 250.0 && f("twin_hz") > 0.0);
        assert!(f("twin_damping_ratio") > 0.0 && f("model_damping_ratio") > 0.0);
        if i < 3 {
            // The band's model is the same FE beam as the `fe` block.
            assert_near!(f("model_hz"), fe[i], 1e-9 * fe[i]);
        }
        if i < 4 {
            assert!(f("mac") >= 0.99, "mode {}: MAC {}", i + 1, f("mac"));
        }
    }
    let p = &v["model_params"];
    for key in [
        "length_m",
        "width_m",
        "thickness_m",
        "youngs_modulus_pa",
        "density_kg_m3",
        "tip_mass_kg",
        "tip_mass_position_m",
        "tip_rotary_inertia_kgm2",
    ] {
        assert!(p[key].as_f64().is_some(), "model_params.{key}");
    }
    assert!(
        p["clamp_rotational_stiffness_nm_per_rad"].is_null(),
        "rigid clamp"
    );
    Ok(())
}

#[test]
fn modes_table_names_every_row() -> Result<()> {
    let out = beamtwin_ok("modes --segments 10", &[]);
    let text = String::from_utf8(out.stdout)?;
    for row in [
        "paper: measured",
        "analytic EB, no tip mass",
        "analytic EB, tip mass at tip",
        "FE, accelerometer",
        "twin untuned",
        "twin tuned",
        "targets",
        "N = 10 segments",
    ] {
        assert!(text.contains(row), "missing `{row}` in\n{text}");
    }
    Ok(())
}

#[test]
fn a_bad_config_file_fails_with_the_key_named_and_a_nonzero_exit() -> Result<()> {
    let dir = tmp_dir("modes-bad-config");
    let path = dir.join("bad.toml");
    let text = twin::config::QIU2009_TOML.replace("position_m = 0.60", "position_m = 0.75");
    std::fs::write(&path, text)?;
    let out = beamtwin(&["modes", "--beam", path.to_str().unwrap()])?;
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("accelerometer.position_m"), "{err}");
    let out = beamtwin(&["modes", "--segments", "1"])?;
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("twin.segments"));
    let out = beamtwin(&[
        "modes",
        "--beam",
        dir.join("missing.toml").to_str().unwrap(),
    ])?;
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.toml"));
    Ok(())
}

#[test]
fn tune_writes_a_config_whose_stored_tuning_reproduces_the_targets() -> Result<()> {
    let dir = tmp_dir("tune");
    let path = dir.join("tuned.toml");
    beamtwin_ok("tune -o", &[path.to_str().unwrap()]);
    let cfg = twin::config::BeamConfig::from_file(&path)?;
    let t = cfg
        .twin
        .tuning
        .clone()
        .expect("tuned config has [twin.tuning]");
    let modes = twin::model::tuning::evaluate(&cfg, &t, 2)?;
    assert_near!(modes[0].frequency_hz / 2.50, 1.0, 0.002);
    let out = beamtwin(&["modes", "--json", "--beam", path.to_str().unwrap()])?;
    let v: Value = serde_json::from_slice(&out.stdout)?;
    assert_eq!(
        v["tuning"]["stiffness_scale"].as_f64(),
        Some(t.stiffness_scale)
    );
    Ok(())
}

#[test]
fn bench_json_reports_a_real_time_factor_per_segment_count() -> Result<()> {
    let v = beamtwin_json("bench --json --sim-s 0.2 --segments 10,20", &[]);
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 2);
    for (r, n) in runs.iter().zip([10, 20]) {
        assert_eq!(r["segments"].as_u64(), Some(n));
        assert!(r["substep_s"].as_f64().unwrap() > 0.0);
        assert!(r["real_time_factor"].as_f64().unwrap() > 0.0);
        // The whole closed loop (twin backend, APF, safety, through hw::run_loop) is timed too.
        assert!(r["loop_real_time_factor"].as_f64().unwrap() > 0.0);
    }
    // #16 (hostile input): 0 and 1 segments panicked in nalgebra; 1000 was accepted.
    for bad in ["0", "1", "1000", "20,1"] {
        let out = beamtwin(&["bench", "--segments", bad, "--render-frames", "0"])?;
        assert_eq!(out.status.code(), Some(1), "bench --segments {bad}");
        assert!(stderr(&out).contains("--segments"), "{}", stderr(&out));
    }
    let out = beamtwin(&["bench", "--sim-s=-1"])?;
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--sim-s"));
    Ok(())
}
