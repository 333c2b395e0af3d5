//! `beamtwin import`: a twin run exported to CSV the way a DAQ logger writes it (ms time stamps
//! with jitter, the PZT channel as raw 12-bit codes) and imported back identifies the same.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::fmt::Write as _;

use anyhow::Result;
use beamtwin_tests::{
    assert_near, beamtwin, beamtwin_json, beamtwin_ok, simulate_log, stderr, tmp_dir,
};
use serde_json::Value;

#[test]
fn a_csv_export_of_a_twin_run_imports_and_identifies_like_the_original() -> Result<()> {
    let d = tmp_dir("import");
    let log = simulate_log(&d, "tap.mcap", "--excite tap:0.004 --duration 12");
    let run = hw::log::read_log(&log)?;
    let mut csv = String::from("# exported\nt_ms,ai0,ai1_counts,ao0\n");
    for (k, (s, c)) in run.samples.iter().zip(&run.commands).enumerate() {
        // ±0.05 ms of time-stamp jitter; PZT as 12-bit offset-binary codes over ±10 V.
        let t_ms = s.t_s * 1e3 + 0.05 * (((k * 7919) % 3) as f64 - 1.0);
        let counts = ((s.pzt_sensor_v + 10.0) / 20.0 * 4095.0).round();
        writeln!(csv, "{t_ms:.4},{:.6},{counts},{:.5}", s.accel_v, c.dac_v)?;
    }
    let csv_path = d.join("rig.csv");
    std::fs::write(&csv_path, csv)?;
    let imported = d.join("rig.mcap");
    let (csv_s, imported_s) = (csv_path.to_str().unwrap(), imported.to_str().unwrap());
    beamtwin_ok(
        "import --map time=t_ms,accel_v=ai0,pzt_v=ai1_counts,dac_v=ao0 --time-unit ms \
         --scale pzt_v=counts:12:10 --excitation tap:0.004",
        &[csv_s, "-o", imported_s],
    );
    let back = hw::log::read_log(&imported)?;
    assert!(back.metadata["beamtwin.import"]["source"].contains("rig.csv"));
    assert_near!(back.sample_period_s().unwrap(), 0.002, 1e-6);
    let id = |p: &std::path::Path| beamtwin_json("identify --json", &[p.to_str().unwrap()]);
    let (a, b) = (id(&log), id(&imported));
    let f = |v: &Value, k: &str| v["modes"][0][k].as_f64().unwrap();
    assert_near!(f(&a, "frequency_hz") / f(&b, "frequency_hz"), 1.0, 0.001);
    assert_near!(f(&a, "phase_lag_deg"), f(&b, "phase_lag_deg"), 1.0);
    // #17: an import that does not say its excitation is looked at. A decay is identified as
    // one and said to be; a random record without its drive is identified output-only, never
    // fitted as a free decay.
    let unlabelled = d.join("unlabelled.mcap");
    let unl_s = unlabelled.to_str().unwrap();
    let map = "time=t_ms,accel_v=ai0,pzt_v=ai1_counts";
    let scale = ["--time-unit", "ms", "--scale", "pzt_v=counts:12:10"];
    let args = [&[csv_s, "-o", unl_s, "--map", map][..], &scale[..]].concat();
    beamtwin_ok("import", &args);
    let v = beamtwin_json("identify --json", &[unl_s]);
    assert_eq!(v["excitation_detected"], "decay");
    assert_near!(f(&v, "frequency_hz") / f(&a, "frequency_hz"), 1.0, 0.001);
    let random = simulate_log(&d, "random.mcap", "--excite random --duration 30");
    let run = hw::log::read_log(&random)?;
    let mut csv = String::from("t_ms,ai0,ai1_counts\n");
    for s in &run.samples {
        let counts = ((s.pzt_sensor_v + 10.0) / 20.0 * 4095.0).round();
        writeln!(csv, "{:.4},{:.6},{counts}", s.t_s * 1e3, s.accel_v)?;
    }
    std::fs::write(&csv_path, csv)?;
    beamtwin_ok("import", &args);
    // Without its drive and its label, the random record is seen as broadband and identified
    // output-only (covariance SSI), never fitted as a free decay.
    let v = beamtwin_json("identify --json", &[unl_s]);
    assert_eq!(v["excitation_detected"], "broadband");
    assert_eq!(v["modes"][0]["source"], "ssi-cov");
    assert_near!(f(&v, "frequency_hz") / f(&a, "frequency_hz"), 1.0, 0.005);
    assert!(v["modes"][0]["damping_ratio_ci"][1].as_f64().unwrap() > 0.0);
    assert_eq!(v["stabilisation"][0]["method"], "SSI-cov");
    // --out writes the stabilisation diagram, the JSON and the summary.
    let out = d.join("ident");
    beamtwin_ok("identify --out", &[out.to_str().unwrap(), unl_s]);
    let png = std::fs::read(out.join("unlabelled_stabilisation.png"))?;
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let md = std::fs::read_to_string(out.join("summary.md"))?;
    assert!(
        md.contains("looks broadband") && md.contains("ssi-cov") && md.contains("jackknife"),
        "{md}"
    );
    let back: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("identification.json"))?)?;
    assert_eq!(back["modes"], v["modes"]);
    // Bad CSV: the error names the line.
    std::fs::write(&csv_path, "t_ms,ai0,ai1_counts,ao0\n0,1,2,3\n2,x,2,3\n")?;
    let map = "time=t_ms,accel_v=ai0,pzt_v=ai1_counts";
    let o = beamtwin(&["import", csv_s, "-o", imported_s, "--map", map])?;
    assert!(!o.status.success());
    assert!(stderr(&o).contains("line 3"), "{}", stderr(&o));
    Ok(())
}
