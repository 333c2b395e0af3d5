//! `beamtwin linearize` and `beamtwin design lqg` end to end: the exported plant stepped in
//! NumPy equals `simulate --model linear` to 1e-9 and the rapier twin within 1 % NRMSE on a
//! chirp through the band; an LQG designed in python-control on it runs on the twin as
//! python-control predicts (1e-9); the LQG's Riccati gains equal SciPy's and python-control's to 1e-8;
//! bad flags are refused naming the flag.

use std::path::Path;

use anyhow::Result;
use beamtwin_tests::{
    assert_exit_1, beamtwin_json, beamtwin_line, beamtwin_ok, tmp_dir, write_file,
};

fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// The paper's rig without sensor noise and with a 24-bit A/D (its quantisation, applied in
/// NumPy as the twin does, then changes a code only where the plant differs by more than about
/// 1e-7 V).
fn quiet_rig(dir: &Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string("../assets/beams/qiu2009.toml").expect("the paper's rig");
    let text = text
        .replace("noise_rms_v = 0.005", "noise_rms_v = 0.0")
        .replace("noise_rms_v = 0.002", "noise_rms_v = 0.0")
        .replace(
            "[signal_chain.adc]\nbits = 12",
            "[signal_chain.adc]\nbits = 24",
        );
    assert!(text.contains("bits = 24") && !text.contains("noise_rms_v = 0.005"));
    write_file(dir, "quiet.toml", text)
}

fn python_json(script: &str, args: &[&str]) -> serde_json::Value {
    let o = beamtwin_tests::python3()
        .arg(script)
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        o.status.success(),
        "{script} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "{script} printed no JSON ({e}): {}",
            String::from_utf8_lossy(&o.stdout)
        )
    })
}

#[test]
fn the_exported_plant_equals_the_linear_twin_and_follows_the_rapier_twin() -> Result<()> {
    let d = tmp_dir("plant-roundtrip");
    let rig = quiet_rig(&d);
    let outs = "--outputs accel_v,pzt_sensor_v,tip_deflection_m,tip_accel_mps2";
    for f in ["plant.npz", "plant.json"] {
        beamtwin_ok(
            &format!("linearize --beam {} --modes all {outs}", s(&rig)),
            &["-o", s(&d.join(f))],
        );
    }
    let v = beamtwin_json(
        &format!(
            "linearize --beam {} --modes band --inputs dac_v --json",
            s(&rig)
        ),
        &["-o", s(&d.join("band.npz"))],
    );
    // The band: the modes below the 250 Hz Nyquist frequency, f1 and f2 the paper's.
    let modes = v["modes"].as_array().expect("modes");
    assert!(modes.len() >= 4, "{v}");
    assert!((modes[0]["frequency_hz"].as_f64().unwrap_or(0.0) - 2.50).abs() < 0.02);
    assert!((modes[1]["frequency_hz"].as_f64().unwrap_or(0.0) - 16.41).abs() < 0.1);
    let chirp = "--controller none --excite chirp:1:40:0.2 --duration 10 --shape-rate-hz 0";
    for model in ["linear", "rapier"] {
        beamtwin_ok(
            &format!("simulate --beam {} --model {model} {chirp}", s(&rig)),
            &["-o", s(&d.join(format!("{model}.mcap")))],
        );
    }
    let r = python_json(
        "python/plant_roundtrip.py",
        &[
            s(&d.join("plant.npz")),
            s(&d.join("plant.json")),
            s(&d.join("linear.mcap")),
            s(&d.join("rapier.mcap")),
            s(&d.join("band.npz")),
        ],
    );
    for name in [
        "accel_v",
        "pzt_sensor_v",
        "tip_deflection_m",
        "tip_accel_mps2",
    ] {
        let e = r["linear_rel"][name].as_f64().expect("difference");
        assert!(e <= 1e-9, "{name}: plant vs --model linear {e:e} ({r})");
    }
    for key in ["all:accel_v", "all:pzt_sensor_v"] {
        let e = r["rapier_nrmse"][key].as_f64().expect("nrmse");
        assert!(e <= 0.01, "{key}: plant vs rapier NRMSE {e} ({r})");
    }
    // The band modes alone miss the other modes' quasi-static share (measured 1.8 % and 4.2 %).
    for key in ["band:accel_v", "band:pzt_sensor_v"] {
        let e = r["rapier_nrmse"][key].as_f64().expect("nrmse");
        assert!(e <= 0.06, "{key}: band plant vs rapier NRMSE {e} ({r})");
    }
    Ok(())
}

#[test]
fn lqg_riccati_gains_equal_scipy_and_python_control() -> Result<()> {
    let d = tmp_dir("plant-riccati");
    for sensors in ["accel_v", "accel_v,pzt_sensor_v"] {
        let out = d.join("lqg.toml");
        let o = beamtwin_ok(
            &format!("design lqg --sensors {sensors} --json"),
            &["-o", s(&out)],
        );
        let json = write_file(&d, "design.json", &o.stdout);
        let r = python_json("python/riccati_check.py", &[s(&json)]);
        for key in ["k_vs_scipy", "m_vs_scipy", "k_vs_control"] {
            let e = r[key].as_f64().expect("difference");
            assert!(e <= 1e-8, "{sensors}: {key} {e:e} ({r})");
        }
        let toml = std::fs::read_to_string(&out)?;
        assert!(toml.contains("law = \"state_space\"") && toml.contains("# Weights: q = ["));
    }
    Ok(())
}

#[test]
fn bad_flags_are_refused_naming_the_flag() -> Result<()> {
    let d = tmp_dir("plant-bad");
    let out = d.join("p.npz");
    for (line, needle) in [
        ("linearize --modes 0", "--modes"),
        ("linearize --modes 500", "--modes"),
        ("linearize --inputs dac_v,volts", "--inputs"),
        ("linearize --outputs accel", "--outputs"),
        ("linearize --outputs accel_v,accel_v", "--outputs"),
        ("design lqg --q 1,-2", "--q"),
        ("design lqg --q 1,x", "--q"),
        ("design lqg --q 1,1,1,1,1,1,1", "--q"),
        ("design lqg --sensors tip_deflection_m", "--sensors"),
        ("design lqg --estimator kalman", "--estimator"),
        ("design lqg --modes 0", "--modes"),
        ("design lqg --r 0", "--r"),
        ("design lqg --noise nan", "--noise"),
    ] {
        let target = if line.starts_with("design") {
            d.join("lqg.toml")
        } else {
            out.clone()
        };
        let o = beamtwin_line(line, &["-o", s(&target)])?;
        assert_exit_1(&o, needle);
        assert!(!target.exists(), "{line} wrote {}", target.display());
    }
    let o = beamtwin_line("linearize", &["-o", s(&d.join("p.mat"))])?;
    assert_exit_1(&o, "--output");
    let o = beamtwin_line("design lqg", &["-o", s(&d.join("lqg.json"))])?;
    assert_exit_1(&o, "--output");
    // The rig file is never written over.
    let rig = quiet_rig(&d);
    let before = std::fs::read(&rig)?;
    let o = beamtwin_line(&format!("linearize --beam {}", s(&rig)), &["-o", s(&rig)])?;
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(std::fs::read(&rig)?, before);
    Ok(())
}

/// The acceptance round trip with a design tool nobody here wrote: the plant out as `.npz`, an
/// LQG designed on it in python-control (dlqr + dlqe), saved with np.savez, run by
/// `simulate --model linear:2` as a `state_space` law reading the file; the logged commands
/// equal python-control's forced_response of the same closed loop to 1e-9 relative (driven by
/// what the linear plant leaves out, read from the log: the generator, the converters'
/// quantisation).
#[test]
fn a_python_control_lqg_runs_on_the_twin_as_python_control_predicts() -> Result<()> {
    let d = tmp_dir("plant-python-control");
    let rig = quiet_rig(&d);
    let plant = d.join("plant.npz");
    beamtwin_ok(
        &format!(
            "linearize --beam {} --modes 2 --inputs dac_v,tip_force_n --outputs accel_v",
            s(&rig)
        ),
        &["-o", s(&plant)],
    );
    let law = d.join("law.npz");
    let script = "python/lqg_python_control.py";
    let o = beamtwin_tests::python3()
        .args([script, "design", s(&plant), s(&law)])
        .output()?;
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ctl = write_file(
        &d,
        "pc_lqg.toml",
        "law = \"state_space\"\ndac_limit_v = 5.0\n[state_space]\ninputs = [\"accel_v\"]\n\
         gain = 1.0\nts_s = 0.002\nmatrices = \"law.npz\"\n",
    );
    let run = d.join("run.mcap");
    beamtwin_ok(
        &format!(
            "simulate --beam {} --model linear:2 --controller {} --excite chirp:1:40:0.2 \
             --duration 6 --shape-rate-hz 0",
            s(&rig),
            s(&ctl)
        ),
        &["-o", s(&run)],
    );
    let r = python_json(script, &["check", s(&plant), s(&law), s(&run)]);
    let rel = r["rel"].as_f64().expect("rel");
    let peak = r["peak_v"].as_f64().expect("peak");
    // A law that did something (and stayed inside the D/A's ±5 V, so no clamp acted).
    assert!(peak > 0.05 && peak < 5.0, "{r}");
    assert!(
        rel <= 1e-9,
        "commands vs python-control forced_response: {rel:e} ({r})"
    );
    Ok(())
}
