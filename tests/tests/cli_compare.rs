//! `beamtwin compare` and `beamtwin calibrate` from the command line: reports, thresholds and
//! exit codes, clear errors on damaged logs, and a calibration of the twin against its own logs
//! that changes (almost) nothing.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use anyhow::Result;
use beamtwin_tests::{assert_exit_1, stderr, tmp_dir};
use beamtwin_tests::{
    assert_near, beamtwin, beamtwin_json, beamtwin_line, beamtwin_ok, simulate_log,
};
use serde_json::Value;

#[test]
fn compare_writes_a_self_contained_report_and_exits_3_when_a_threshold_is_exceeded() -> Result<()> {
    let d = tmp_dir("compare");
    let common = "--excite tap:0.004 --duration 6";
    let a = simulate_log(&d, "a.mcap", &format!("{common} --controller none"));
    let b = simulate_log(
        &d,
        "b.mcap",
        &format!("{common} --controller none --seed 9"),
    );
    let c = simulate_log(&d, "c.mcap", &format!("{common} --controller apf"));
    let [a_s, b_s, c_s] = [&a, &b, &c].map(|p| p.to_str().unwrap());
    let out = d.join("report");
    let o = beamtwin_ok(
        "compare --fail-above accel_nrmse=0.2 --fail-above f1_diff_pct=0.1",
        &[a_s, b_s, "--out", out.to_str().unwrap()],
    );
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("PASSED"), "{text}");
    // Self-contained HTML: every picture inlined, none linked.
    let html = std::fs::read_to_string(out.join("report.html"))?;
    assert!(html.matches("src=\"data:image/png;base64,").count() >= 4);
    assert!(!html.contains("src=\"time.png\""));
    // Markdown: tables and links to pictures that exist.
    let md = std::fs::read_to_string(out.join("report.md"))?;
    assert!(md.contains("| accel |"), "{md}");
    for pic in ["time.png", "spectra.png", "lissajous.png", "error.png"] {
        assert!(md.contains(&format!("]({pic})")), "{pic} not linked");
        assert!(out.join(pic).metadata()?.len() > 10_000, "{pic}");
    }
    let j: Value = serde_json::from_str(&std::fs::read_to_string(out.join("comparison.json"))?)?;
    assert!(j["metrics"]["accel_nrmse"].as_f64().unwrap() < 0.2);
    // Same run, other noise: aligned to well below one sample.
    assert!(j["alignment"]["offset_s"].as_f64().unwrap().abs() < 1e-4);
    assert_eq!(j["passed"], true);

    // Open loop against APF: far apart; the threshold fails with exit status 3 and is named.
    let o = beamtwin_line("compare --json --fail-above accel_nrmse=0.2", &[a_s, c_s])?;
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("accel_nrmse"), "{}", stderr(&o));
    let j: Value = serde_json::from_slice(&o.stdout)?;
    assert!(j["metrics"]["accel_nrmse"].as_f64().unwrap() > 0.2);
    assert_eq!(j["thresholds"][0]["exceeded"], true);

    // A metric that does not exist is a usage error naming it.
    let o = beamtwin(&["compare", a_s, b_s, "--fail-above", "bogus=1"])?;
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("unknown metric `bogus`"),
        "{}",
        stderr(&o)
    );

    // A truncated log is compared on its readable prefix, with a warning (#16 item 5).
    let bytes = std::fs::read(&b)?;
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3])?;
    let o = beamtwin(&["compare", "--json", a_s, cut.to_str().unwrap()])?;
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert!(
        e.contains("cut.mcap") && e.contains("readable prefix"),
        "{e}"
    );
    assert!(!e.contains("panicked"), "{e}");
    // Nothing readable: a clear error.
    std::fs::write(&cut, &bytes[..100])?;
    let o = beamtwin(&["compare", a_s, cut.to_str().unwrap()])?;
    assert_exit_1(&o, "cut.mcap");
    Ok(())
}

#[test]
fn calibrating_the_twin_against_its_own_logs_leaves_it_as_it_was() -> Result<()> {
    let d = tmp_dir("calibrate");
    let tap = simulate_log(&d, "tap.mcap", "--excite tap:0.004 --duration 12 --seed 4");
    let chirp = simulate_log(&d, "chirp.mcap", "--excite chirp:1:40:1 --duration 12");
    let (tap_s, chirp_s) = (tap.to_str().unwrap(), chirp.to_str().unwrap());
    let out = d.join("my-rig.toml");
    let r = beamtwin_json(
        "calibrate --json",
        &[tap_s, chirp_s, "-o", out.to_str().unwrap()],
    );
    assert!(r["gain_bins"].as_u64().unwrap() > 20);
    let cfg = twin::config::BeamConfig::from_file(&out)?;
    let base = twin::config::BeamConfig::qiu2009();
    for i in 0..2 {
        let ef = cfg.targets.as_ref().unwrap().frequencies_hz[i]
            / base.targets.as_ref().unwrap().frequencies_hz[i]
            - 1.0;
        let ez = cfg.targets.as_ref().unwrap().damping_ratios[i]
            / base.targets.as_ref().unwrap().damping_ratios[i]
            - 1.0;
        assert!(ef.abs() < 1e-3, "f{}: {ef}", i + 1);
        assert!(ez.abs() < 0.05, "zeta{}: {ez}", i + 1);
    }
    assert_near!(cfg.actuator.moment_scale, 1.0, 0.02);
    assert_near!(
        cfg.signal_chain.accelerometer.lag_s,
        base.signal_chain.accelerometer.lag_s,
        5e-4
    );

    // Without a free decay there is no damping to fit: the error says what to give.
    let o = beamtwin(&[
        "calibrate",
        chirp_s,
        "-o",
        d.join("x.toml").to_str().unwrap(),
    ])?;
    assert_exit_1(&o, "tap or release log");
    Ok(())
}

/// #24 item 8: no number a user can type reaches a conversion that panics — a skip past any
/// overlap (1e300 s wrapped an index), and the other huge or tiny values a flag takes.
#[test]
fn huge_and_tiny_numbers_are_refused_naming_the_flag_never_a_panic() -> Result<()> {
    let d = tmp_dir("cli-huge-numbers");
    let a = simulate_log(&d, "a.mcap", "--excite tap --duration 1 --controller none");
    let a = a.to_str().expect("UTF-8");
    for (line, needle) in [
        (format!("compare {a} {a} --skip-s 1e300"), "skip"),
        (format!("compare {a} {a} --skip-s 1e18"), "skip"),
        ("bench --live-stall-s 1e300".to_string(), "--live-stall-s"),
        ("train --headless --speed 1e-22".to_string(), "--speed"),
    ] {
        let o = beamtwin_line(&line, &[])?;
        let e = stderr(&o);
        assert!(!o.status.success(), "{line}: {e}");
        assert!(!e.contains("panicked"), "{line}: {e}");
        assert!(e.contains(needle), "{line}: {e}");
    }
    Ok(())
}
