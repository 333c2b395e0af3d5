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
    arr(&v, &["fe", "hz"], 3);
    arr(&v, &["twin_untuned", "hz"], 3);
    let untuned_z = arr(&v, &["twin_untuned", "damping_ratio"], 3);
    let tuned = arr(&v, &["twin_tuned", "hz"], 3);
    let tuned_z = arr(&v, &["twin_tuned", "damping_ratio"], 3);
    let target = arr(&v, &["targets", "hz"], 2);
    let target_z = arr(&v, &["targets", "damping_ratio"], 2);
    assert_near!(beta_tip[0], 1.664, 1e-3);
    assert_near!(hz_tip[1], 17.11, 6e-3);
    for i in 0..2 {
        assert_near!(tuned[i] / target[i], 1.0, 0.002);
        assert_near!(tuned_z[i] / target_z[i], 1.0, 0.05);
    }
    // The bare chain's mode 3 carries the integrator's damping (ζ ≈ 0.16 at h = 1 ms); the
    // twin's is the physical model's.
    assert!(untuned_z[2] > 0.1, "bare chain ζ3 {}", untuned_z[2]);
    assert_near!(tuned_z[2], 0.0051, 0.0005);
    Ok(())
}

#[test]
fn modes_json_lists_every_mode_below_nyquist_against_the_physical_model() -> Result<()> {
    let v = beamtwin_json("modes --json", &[]);
    let band = &v["band"];
    assert_eq!(band["nyquist_hz"].as_f64(), Some(250.0), "0.5 / 2 ms");
    let modes = band["modes"].as_array().expect("band.modes");
    // The calibrated paper beam has six model modes below 250 Hz (the sixth at ~226 Hz).
    assert_eq!(modes.len(), 6, "{band}");
    for (i, m) in modes.iter().enumerate() {
        assert_eq!(m["mode"].as_u64(), Some(i as u64 + 1));
        let f = |k: &str| {
            m[k].as_f64()
                .unwrap_or_else(|| panic!("band mode {}: {k}", i + 1))
        };
        assert!(f("model_hz") < 250.0);
        // #13's acceptance: 0.3 % in frequency, 10 % in damping, MAC ≥ 0.99 for modes 1–4.
        assert_near!(f("twin_hz") / f("model_hz"), 1.0, 0.003, "mode {}", i + 1);
        assert_near!(
            f("twin_damping_ratio") / f("model_damping_ratio"),
            1.0,
            0.1,
            "mode {}",
            i + 1
        );
        if i < 4 {
            assert!(f("mac") >= 0.99, "mode {}: MAC {}", i + 1, f("mac"));
        }
    }
    // The calibrated model hits the measured f1, f2 (0.2 %) and takes ζ1, ζ2 as measured (5 %).
    let (hz, z) = ([2.50, 16.41], [0.0052, 0.0050]);
    for i in 0..2 {
        let m = &modes[i];
        assert_near!(m["model_hz"].as_f64().unwrap() / hz[i], 1.0, 0.002);
        assert_near!(m["model_damping_ratio"].as_f64().unwrap() / z[i], 1.0, 0.05);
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
        "patch_stiffness_factor",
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
        "bare chain",
        "twin (placed on the model)",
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
fn tune_writes_the_calibrated_config_and_loading_it_calibrates_in_no_step() -> Result<()> {
    let dir = tmp_dir("tune");
    let path = dir.join("tuned.toml");
    beamtwin_ok("tune -o", &[path.to_str().unwrap()]);
    let base = beamtwin_json("modes --json", &[]);
    let v = beamtwin_json("modes --json --beam", &[path.to_str().unwrap()]);
    let e = |v: &Value| v["model_params"]["youngs_modulus_pa"].as_f64().unwrap();
    // The written file holds the fitted E (well below the nominal 34.64 GPa: the bonded patches
    // stiffen the root) and loading it refits nothing.
    assert_near!(e(&v) / e(&base), 1.0, 1e-6);
    assert!(e(&v) < 30e9, "E {}", e(&v));
    let cal = &v["tuning"]["calibration"];
    assert_eq!(cal["iterations"].as_u64(), Some(0), "{cal}");
    Ok(())
}

#[test]
fn bench_json_reports_a_real_time_factor_per_segment_count() -> Result<()> {
    let v = beamtwin_json(
        "bench --json --sim-s 0.2 --segments 10,20 --sweep-runs 40 --live-stall-s 1",
        &[],
    );
    // The live run with a stalled viewer, beside the same run without one: 3 s paced (the
    // stall and 2 s), both timed; the viewer subscribed to every channel, and the server
    // published to it what the run made (4 channels a tick and the shape with its scene at
    // 50 Hz); the viewer got no more than that. (How the timings compare is the benchmark's
    // report, not a test.)
    let live = &v["live"];
    for run in ["without_viewer", "with_stalled_viewer"] {
        assert_eq!(live[run]["ticks"].as_u64(), Some(1500), "{live}");
        assert!(live[run]["jitter"]["p99_us"].as_f64().is_some(), "{live}");
        assert!(live[run]["missed_ticks"].as_u64().is_some(), "{live}");
    }
    let viewer = &live["stalled_viewer"];
    assert_eq!(
        viewer["published"].as_u64(),
        Some(1500 * 4 + 150 * 2),
        "{live}"
    );
    assert!(
        viewer["received"].as_u64() <= viewer["published"].as_u64(),
        "{live}"
    );
    // The sweep, side by side on 1 and 2 threads: the same rows.
    assert_eq!(v["sweep"]["runs"].as_u64(), Some(40));
    assert_eq!(v["sweep"]["same_rows"].as_bool(), Some(true));
    assert!(v["sweep"]["speedup"].as_f64().unwrap() > 0.0);
    let runs = v["runs"].as_array().expect("runs");
    // Per N, the rapier chain on stock rapier and on the rig's engine (side by side, each
    // against the stock row), and the linear twin.
    assert_eq!(runs.len(), 6);
    for (r, (n, model, engine)) in runs.iter().zip([
        (10, "rapier", Some("stock")),
        (10, "rapier", Some("reuse")),
        (10, "linear", None),
        (20, "rapier", Some("stock")),
        (20, "rapier", Some("reuse")),
        (20, "linear", None),
    ]) {
        assert_eq!(r["segments"].as_u64(), Some(n));
        assert_eq!(r["model"].as_str(), Some(model));
        assert_eq!(r["engine"].as_str(), engine, "{r}");
        assert!(r["substep_s"].as_f64().unwrap() > 0.0);
        assert!(r["substep_us"].as_f64().unwrap() > 0.0);
        assert!(r["real_time_factor"].as_f64().unwrap() > 0.0);
        // The whole closed loop (twin backend, APF, safety, through hw::run_loop) is timed too.
        assert!(r["loop_real_time_factor"].as_f64().unwrap() > 0.0);
        // A rapier row's speed-ups over the stock row of its N (stock's own is 1).
        let ratio = r["step_speedup_vs_stock"].as_f64();
        assert_eq!(ratio.is_some(), engine.is_some(), "{r}");
        if engine == Some("stock") {
            assert_eq!(ratio, Some(1.0), "{r}");
            assert_eq!(r["loop_speedup_vs_stock"].as_f64(), Some(1.0), "{r}");
        }
    }
    // An unknown engine is refused, naming the flag and the engines there are.
    let out = beamtwin(&["bench", "--engines", "stock,turbo", "--render-frames", "0"])?;
    assert_eq!(out.status.code(), Some(1), "bench --engines stock,turbo");
    assert!(stderr(&out).contains("--engines"), "{}", stderr(&out));
    assert!(stderr(&out).contains("explicit"), "{}", stderr(&out));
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
