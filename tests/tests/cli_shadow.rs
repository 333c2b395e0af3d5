//! Shadow mode (#27) end to end on `simulate --model linear` (the twin's own truth beside the
//! estimate; fast): a clean run raises no alarm, its NIS is what the χ² thresholds assume and
//! the virtual tip deflection follows the truth; each fault the twin plays is named within its
//! delay; the channels are in the log; bad flags are refused naming the flag.

use std::path::Path;

use beamtwin_tests::{assert_exit_1, beamtwin_json, tmp_dir, write_file};
use serde_json::Value;

fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// A 20 s APF run with the rig's random drive (0.5 V rms at the generator), the shadow on, and
/// `extra` flags; its JSON report.
fn shadow_run(dir: &Path, name: &str, extra: &str) -> Value {
    let out = dir.join(format!("{name}.mcap"));
    beamtwin_json(
        &format!(
            "simulate --model linear --controller apf --excite random --duration 20 --shadow \
             --json -o {} {extra}",
            s(&out)
        ),
        &[],
    )
}

fn alarms(v: &Value) -> Vec<(f64, String, String)> {
    v["shadow"]["alarms"]
        .as_array()
        .expect("alarms")
        .iter()
        .map(|a| {
            (
                a["t_s"].as_f64().expect("t_s"),
                a["kind"].as_str().expect("kind").to_string(),
                a["channel"].as_str().unwrap_or("").to_string(),
            )
        })
        .collect()
}

#[test]
fn a_clean_run_raises_no_alarm_its_nis_is_chi_square_and_the_virtual_tip_follows() {
    let d = tmp_dir("shadow-clean");
    // The paper's rig: 12-bit A/D, sensor noise on.
    let v = shadow_run(&d, "clean", "");
    let sh = &v["shadow"];
    assert!(alarms(&v).is_empty(), "{sh}");
    assert_eq!(sh["ticks"], 10_000, "{sh}");
    // 80 windows of χ²(250)/125: their mean is 2 ± 0.01 (1σ) when the model holds.
    let nis = sh["mean_nis"].as_f64().expect("mean_nis");
    assert!((nis - 2.0).abs() < 0.1, "mean NIS {nis}");
    let nrmse = sh["tip_deflection_nrmse"].as_f64().expect("nrmse");
    assert!(nrmse <= 0.10, "12-bit and noise: NRMSE {nrmse}");
    // The stated rate: one false alarm per 10 h at 0.25 s windows.
    let alpha = sh["alpha"].as_f64().expect("alpha");
    assert!((alpha - 0.25 / 36_000.0).abs() < 1e-12, "{alpha}");
    // Without noise and with a 24-bit A/D the estimate is closer.
    let text = std::fs::read_to_string("../assets/beams/qiu2009.toml").expect("the paper's rig");
    let quiet = text
        .replace("noise_rms_v = 0.005", "noise_rms_v = 0.0")
        .replace("noise_rms_v = 0.002", "noise_rms_v = 0.0")
        .replace(
            "[signal_chain.adc]\nbits = 12",
            "[signal_chain.adc]\nbits = 24",
        );
    assert!(quiet.contains("bits = 24") && !quiet.contains("noise_rms_v = 0.005"));
    let rig = write_file(&d, "quiet.toml", quiet);
    let v = shadow_run(&d, "quiet", &format!("--beam {}", s(&rig)));
    let nrmse = v["shadow"]["tip_deflection_nrmse"].as_f64().expect("nrmse");
    assert!(nrmse <= 0.05, "quiet rig: NRMSE {nrmse}");
    assert!(alarms(&v).is_empty(), "{}", v["shadow"]);
}

#[test]
fn each_fault_is_named_within_its_delay() {
    let d = tmp_dir("shadow-faults");
    // (fault, kind, channel, delay bound s)
    for (fault, kind, channel, within_s) in [
        ("sensor_gain=accel:0.8@10s", "sensor_fault", "accel_v", 2.0),
        ("stuck=pzt@10s", "sensor_fault", "pzt_sensor_v", 1.0),
        ("amp_gain=0.5@10s", "actuator_fault", "", 2.0),
        ("stiffness=-2%@10s", "model_mismatch", "", 10.0),
    ] {
        let v = shadow_run(&d, "fault", &format!("--fault {fault}"));
        let a = alarms(&v);
        let first = a.first().unwrap_or_else(|| panic!("{fault}: no alarm"));
        assert_eq!(
            (first.1.as_str(), first.2.as_str()),
            (kind, channel),
            "{fault}: {a:?}"
        );
        assert!(
            first.0 > 10.0 && first.0 <= 10.0 + within_s,
            "{fault}: {a:?}"
        );
        if kind == "sensor_fault" {
            assert!(
                a.iter().all(|x| x.1 != "model_mismatch"),
                "{fault}: a sensor fault raised a mismatch too: {a:?}"
            );
            // The estimate goes on from the filter without the faulty sensor.
            let n = v["shadow"]["tip_deflection_nrmse"].as_f64().expect("nrmse");
            assert!(n <= 0.10, "{fault}: NRMSE {n}");
        }
        if kind == "actuator_fault" {
            let g = v["shadow"]["alarms"][0]["gain_ratio"]
                .as_f64()
                .expect("gain");
            assert!((g - 0.5).abs() < 0.1, "{fault}: gain ratio {g}");
        }
        std::fs::remove_file(d.join("fault.mcap")).ok();
    }
    // A tip mass knocked on: an alarm within 10 s (what it is called: see the notes).
    let v = shadow_run(&d, "mass", "--fault tip_mass=+10%@10s");
    let a = alarms(&v);
    assert!(
        a.first().is_some_and(|x| x.0 > 10.0 && x.0 <= 20.0),
        "{a:?}"
    );
}

#[test]
fn bad_shadow_and_fault_flags_are_refused_naming_them() {
    let d = tmp_dir("shadow-bad");
    let out = d.join("x.mcap");
    for (flags, needle) in [
        ("--fault stuck=tip@1s", "--fault"),
        ("--fault stiffness=-2%@1s --model rapier", "--model linear"),
        ("--shadow --shadow-modes 0", "--shadow-modes"),
        ("--shadow --shadow-window-s 100", "window"),
        ("--shadow --shadow-track-s 30", "tracker's window"),
    ] {
        let o = beamtwin_tests::beamtwin_line(
            &format!("simulate --duration 1 -o {} {flags}", s(&out)),
            &[],
        )
        .expect("runs");
        assert_exit_1(&o, needle);
        assert!(!out.exists(), "{flags}: a refused run wrote a log");
    }
}

/// `bench --shadow-s`: the two paced runs side by side and the shadow's cost, in its JSON
/// shape (speeds are not asserted: the VM is noisy).
#[test]
fn bench_reports_the_paced_runs_with_and_without_the_shadow_side_by_side() {
    let v = beamtwin_json(
        "bench --json --sim-s 0.05 --segments 10 --engines stock --render-frames 0 \
         --compare-hours 0 --sweep-runs 0 --shadow-s 1",
        &[],
    );
    let b = &v["shadow"];
    assert_eq!(b["duration_s"], 1.0, "{b}");
    for run in ["idle_loop", "without_shadow", "with_shadow"] {
        assert_eq!(b[run]["ticks"], 500, "{run}: {b}");
        for p in ["p50_us", "p99_us", "max_us"] {
            assert!(b[run]["jitter"][p].as_f64().is_some(), "{run}.{p}: {b}");
        }
        assert!(b[run]["missed_ticks"].as_u64().is_some(), "{run}: {b}");
    }
    let ratio = b["p99_jitter_ratio"].as_f64().expect("ratio");
    let (with, without) = (
        b["with_shadow"]["jitter"]["p99_us"].as_f64().expect("p99"),
        b["without_shadow"]["jitter"]["p99_us"]
            .as_f64()
            .expect("p99"),
    );
    assert!(
        (ratio - with / without.max(1e-9)).abs() <= 1e-9 * ratio.abs().max(1.0),
        "{b}"
    );
    let added = b["missed_ticks_added"].as_i64().expect("added");
    assert_eq!(
        added,
        b["with_shadow"]["missed_ticks"].as_i64().unwrap()
            - b["without_shadow"]["missed_ticks"].as_i64().unwrap()
    );
    assert_eq!(b["shadow_states"], 78, "{b}");
    assert!(b["filter_us_per_tick"].as_f64().expect("cost") > 0.0, "{b}");
    assert!(b["tracker_us_per_tick"].as_f64().is_some(), "{b}");
    // 1 s is shorter than the tracker's shortest window: no estimate, and no cost per one.
    assert_eq!(b["tracker_estimates"], 0, "{b}");
    assert!(b["tracker_ms_per_estimate"].is_null(), "{b}");
    assert!(b["alarms"].as_u64().is_some(), "{b}");
}

/// The modal tracker (#27's acceptance): stiffness −2 % at 30 s (every mode's frequency
/// × √0.98); 60 s later the tracker's window holds only the new beam.
#[test]
fn the_modal_tracker_follows_a_stiffness_drop_and_raises_a_model_mismatch() {
    let d = tmp_dir("shadow-tracker");
    let out = d.join("stiff.mcap");
    let v = beamtwin_json(
        &format!(
            "simulate --model linear --controller apf --excite random --duration 90 --shadow \
             --fault stiffness=-2%@30s --json -o {}",
            s(&out)
        ),
        &[],
    );
    let sh = &v["shadow"];
    let model: Vec<f64> = sh["model_frequencies_hz"]
        .as_array()
        .expect("model f")
        .iter()
        .map(|f| f.as_f64().expect("f"))
        .collect();
    // APF's closed loop: f1 near 2.5 Hz, f2 moved down from 16.4 Hz.
    assert!(
        (model[0] - 2.5).abs() < 0.05 && (model[1] - 15.7).abs() < 0.2,
        "{model:?}"
    );
    let last = &sh["last_modes"];
    assert!(
        (last["t_s"].as_f64().expect("t") - 90.0).abs() < 0.01,
        "{last}"
    );
    let modes = last["modes"].as_array().expect("modes");
    assert_eq!(modes.len(), 2, "{last}");
    let expect = 0.98f64.sqrt();
    for m in modes {
        let (f, lo, hi, f0) = (
            m["frequency_hz"].as_f64().unwrap(),
            m["frequency_hz_low"].as_f64().unwrap(),
            m["frequency_hz_high"].as_f64().unwrap(),
            m["model_frequency_hz"].as_f64().unwrap(),
        );
        let new = f0 * expect;
        assert!(lo <= new && new <= hi, "interval covers the new f: {m}");
        // The acceptance: within 0.3 % (this seeded run: about 0.27 % on each; the
        // interval is ±1.1 % on f1 at a 60 s window, so this is one run's luck as much as the
        // tracker's resolution).
        assert!((f / new - 1.0).abs() < 0.003, "{m}");
    }
    // f2's move (−1 %) is outside its interval: a model mismatch from the tracker, naming it.
    let tracked: Vec<&Value> = sh["alarms"]
        .as_array()
        .expect("alarms")
        .iter()
        .filter(|a| a["mode"].is_u64())
        .collect();
    assert!(!tracked.is_empty(), "{sh}");
    for a in &tracked {
        assert_eq!(a["kind"], "model_mismatch", "{a}");
        let t = a["t_s"].as_f64().unwrap();
        assert!(t > 30.0, "{a}");
        let shift = a["frequency_shift"].as_f64().unwrap();
        assert!((shift - (expect - 1.0)).abs() < 0.008, "{a}");
    }
}

/// A +10 % tip mass at 30 s: the window test calls it a sensor fault on the accelerometer at
/// once (its one-sensor filters cannot tell); the tracker sees f1 move and calls it a model
/// mismatch, saying the sensor alarm is more likely this. A clean run: no tracker alarm.
#[test]
fn the_modal_tracker_calls_a_heavier_tip_a_model_mismatch_and_a_clean_run_nothing() {
    let d = tmp_dir("shadow-tipmass");
    let run = |name: &str, extra: &str, duration: u32| {
        beamtwin_json(
            &format!(
                "simulate --model linear --controller apf --excite random --duration {duration} \
                 --shadow --json -o {} {extra}",
                s(&d.join(format!("{name}.mcap")))
            ),
            &[],
        )
    };
    let v = run("tip", "--fault tip_mass=+10%@30s", 90);
    let sh = &v["shadow"];
    let alarms = sh["alarms"].as_array().expect("alarms");
    let moved = alarms
        .iter()
        .find(|a| a["mode"] == 1)
        .unwrap_or_else(|| panic!("no tracker alarm on f1: {sh}"));
    assert_eq!(moved["kind"], "model_mismatch", "{moved}");
    let shift = moved["frequency_shift"].as_f64().expect("shift");
    assert!(shift < -0.01 && shift > -0.05, "{moved}");
    let t = moved["t_s"].as_f64().expect("t");
    assert!(t > 30.0 && t <= 90.0, "{moved}");
    if alarms.iter().any(|a| a["kind"] == "sensor_fault") {
        let detail = moved["detail"].as_str().expect("detail");
        assert!(detail.contains("more likely this moved mode"), "{detail}");
    }
    let v = run("clean", "", 200);
    let sh = &v["shadow"];
    assert!(sh["alarms"].as_array().expect("alarms").is_empty(), "{sh}");
    assert!(
        sh["tracker_estimates"].as_u64().expect("estimates") >= 20,
        "{sh}"
    );
    for m in sh["last_modes"]["modes"].as_array().expect("modes") {
        assert_eq!(m["covers_model"], true, "{m}");
    }
}

/// `serve` (the linear twin, `inject`) and a 15 s `run --shadow` of APF under the random drive
/// against it: the run's JSON report and the emulator's session line.
fn emulator_shadow_run(dir: &Path, inject: &str) -> (Value, String) {
    let (mut serve, addr, lines) =
        beamtwin_tests::spawn_serve(&["--sessions", "1", "--model", "linear", "--inject", inject]);
    let log = dir.join("rig.mcap");
    let v = beamtwin_json(
        &format!(
            "run --backend udp://{addr} --controller apf --excite random --duration 15 --shadow \
             --json -o {}",
            s(&log)
        ),
        &[],
    );
    assert!(serve.wait().expect("serve ends").success());
    let session = lines
        .try_iter()
        .find(|l| l.contains(" samples, ") && l.contains(" late"))
        .unwrap_or_else(|| panic!("no session line from serve"));
    std::fs::remove_file(&log).ok();
    (v, session)
}

#[test]
fn on_the_emulator_late_commands_raise_no_alarm_and_each_fault_is_named_within_its_delay() {
    // #27: on a loaded machine the emulator applied a command a tick late and the client's
    // shadow, which cannot see that, raised a false sensor alarm. The device now reads back
    // the D/A voltage it held (`dac_held_v`) and the filter corrects its prediction to it.
    // One command in ten held past its deadline, on purpose:
    let d = tmp_dir("shadow-emulator");
    let (v, session) = emulator_shadow_run(&d, "late=0.1,seed=5");
    let late: u64 = session
        .split(" commands (")
        .nth(1)
        .and_then(|r| r.split(" late").next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("late count in `{session}`"));
    // 10 % of 7 500 commands: 750 ± 78 at 3σ, and a loaded machine's own late ones.
    assert!((650..=2000).contains(&late), "{session}");
    assert!(alarms(&v).is_empty(), "{}", v["shadow"]);
    let nis = v["shadow"]["mean_nis"].as_f64().expect("mean_nis");
    assert!((nis - 2.0).abs() < 0.2, "mean NIS {nis}");
    // The virtual tip against the emulator's truth.
    let nrmse = v["shadow"]["tip_deflection_nrmse"].as_f64().expect("nrmse");
    assert!(nrmse <= 0.10, "NRMSE {nrmse}");
    // Each fault the emulator plays at 8 s, named within its delay (the bounds).
    for (fault, kind, channel, within_s) in [
        ("sensor_gain=accel:0.8@8s", "sensor_fault", "accel_v", 2.0),
        ("stuck=pzt@8s", "sensor_fault", "pzt_sensor_v", 1.0),
        ("amp_gain=0.5@8s", "actuator_fault", "", 2.0),
        ("stiffness=-2%@8s", "model_mismatch", "", 10.0),
    ] {
        let (v, _) = emulator_shadow_run(&d, fault);
        let a = alarms(&v);
        if kind != "sensor_fault" {
            // The bounds: a model mismatch within 10 s, the actuator within 2 s. On the
            // emulator the first window after a crack or an amplifier's loss may be called the
            // accelerometer's (it feels the drive first; a mismatch waits for a second window:
            // docs/shadow.md), so these need not be the first alarm. A sensor fault must be.
            assert!(
                a.iter()
                    .any(|x| x.1 == kind && x.0 > 8.0 && x.0 <= 8.0 + within_s),
                "{fault}: {a:?}"
            );
            continue;
        }
        let first = a
            .first()
            .unwrap_or_else(|| panic!("{fault}: no alarm: {}", v["shadow"]));
        assert_eq!(
            (first.1.as_str(), first.2.as_str()),
            (kind, channel),
            "{fault}: {a:?}"
        );
        assert!(first.0 > 8.0 && first.0 <= 8.0 + within_s, "{fault}: {a:?}");
        if kind == "sensor_fault" {
            assert!(a.iter().all(|x| x.1 != "model_mismatch"), "{fault}: {a:?}");
        }
    }
}

#[test]
fn identify_and_compare_read_the_shadow_channels_of_a_log() {
    let d = tmp_dir("shadow-read");
    // 30 s: SSI-cov's lags need 24 s of a broadband record.
    let faulty = d.join("faulty.mcap");
    let v = beamtwin_json(
        &format!(
            "simulate --model linear --controller apf --excite random --duration 30 --shadow \
             --json -o {} --fault sensor_gain=accel:0.8@10s",
            s(&faulty)
        ),
        &[],
    );
    let want = alarms(&v);
    assert!(!want.is_empty(), "{}", v["shadow"]);
    let id = beamtwin_json(&format!("identify {} --json", s(&faulty)), &[]);
    let sh = &id["shadow"][0];
    assert_eq!(sh["log"], s(&faulty), "{id}");
    assert_eq!(sh["ticks"], 15_000, "{sh}");
    // The alarms as the run reported them, read back from /shadow/alarm.
    assert_eq!(alarms(&json_obj(sh)), want, "{sh}");
    // The virtual tip's error against the twin's truth, as the run computed it.
    let (a, b) = (
        sh["tip_deflection_nrmse"].as_f64().expect("nrmse"),
        v["shadow"]["tip_deflection_nrmse"].as_f64().expect("nrmse"),
    );
    assert!((a - b).abs() <= 1e-9 * b, "{a} vs {b}");
    assert!(
        id["modes"].as_array().is_some_and(|m| !m.is_empty()),
        "{id}"
    );
    // `compare` shows the shadow channels of the log that has them, and only that one.
    let plain = d.join("plain.mcap");
    beamtwin_tests::beamtwin_ok(
        &format!(
            "simulate --model linear --controller apf --excite random --duration 30 -o {}",
            s(&plain)
        ),
        &[],
    );
    let o = beamtwin_tests::beamtwin(&["compare", s(&plain), s(&faulty), "--json"])
        .expect("compare runs");
    let c: Value = serde_json::from_slice(&o.stdout).expect("JSON");
    let shadows = c["shadow"].as_array().expect("shadow");
    assert_eq!(shadows.len(), 1, "{c}");
    assert_eq!(shadows[0]["log"], s(&faulty));
    assert_eq!(alarms(&json_obj(&shadows[0])), want);
}

/// `{"shadow": v}`, the shape [`alarms`] reads.
fn json_obj(v: &Value) -> Value {
    serde_json::json!({ "shadow": v })
}
