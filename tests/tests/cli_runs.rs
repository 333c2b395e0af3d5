//! `beamtwin simulate`, `identify`, `analyse` and `demo` end to end, and their errors.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use anyhow::Result;
use beamtwin_tests::{
    assert_contains_all, assert_exit_1, assert_failed, assert_near, beamtwin, beamtwin_json,
    beamtwin_ok, simulate_log, stderr, tmp_dir, write_file,
};
use serde_json::Value;

#[test]
fn simulate_writes_a_self_describing_log_that_reads_back_sample_for_sample() -> Result<()> {
    let d = beamtwin_tests::tmp_dir("cli-sim");
    let log = d.join("run.mcap");
    let summary = beamtwin_json(
        "simulate --controller vsc_saturated --excite tap --duration 3 --json -o",
        &[log.to_str().unwrap()],
    );
    assert_eq!(summary["law"], "vsc-saturated");
    assert!(summary["peak_amp_v"].as_f64().unwrap() <= 260.0);
    assert!(summary["peak_amp_v"].as_f64().unwrap() > 50.0);
    let run = hw::log::read_log(&log)?;
    assert_eq!(run.samples.len(), 1500);
    assert_eq!(run.commands.len(), 1500);
    assert_eq!(run.controller.len(), 1500);
    // 3 s at 50 Hz of shapes, 20 segments each.
    assert_eq!(run.shapes.len(), 150);
    assert_eq!(run.shapes[0].poses.len(), 20);
    let meta = run.meta.as_ref().unwrap();
    assert_eq!(meta.law, "vsc-saturated");
    assert_eq!(meta.backend, "twin");
    // The log holds the full configs: the rig parses back to the embedded rig.
    let rig = twin::config::BeamConfig::from_toml_str(&meta.rig_toml)?;
    assert_eq!(
        rig.signal_chain,
        twin::config::BeamConfig::qiu2009().signal_chain
    );
    assert!(meta.controller_toml.contains("vsc_saturated"));
    assert_eq!(run.metadata["beamtwin"]["law"], "vsc-saturated");
    // Sliding variable is logged for the sliding-mode law.
    assert!(run
        .controller
        .iter()
        .any(|c| c.sliding_v.unwrap_or(0.0) != 0.0));
    // The actuator never exceeds the amplifier's limit.
    assert!(run.commands.iter().all(|c| c.amp_v.unwrap().abs() <= 260.0));
    Ok(())
}

#[test]
fn identify_reads_the_papers_lags_from_simulated_identification_runs() -> Result<()> {
    let d = beamtwin_tests::tmp_dir("cli-id");
    let tap = simulate_log(&d, "tap.mcap", "--excite tap:0.004 --duration 20");
    let sine = simulate_log(&d, "sine.mcap", "--excite sine:16.41 --duration 8");
    let logs = [tap.to_str().unwrap(), sine.to_str().unwrap()];
    let v = beamtwin_json("identify --json", &logs);
    let modes = v["modes"].as_array().unwrap();
    let phi = |i: usize| modes[i]["phase_lag_deg"].as_f64().unwrap();
    assert_near!(phi(0), -53.28, 1.0);
    assert_near!(phi(1), -170.2, 1.0);
    assert_near!(v["compensation_ms"].as_f64().unwrap(), 28.8, 0.3);
    // #16 item 5: a truncated log (a killed run, a full disk) is identified on its readable
    // prefix, with a warning saying so; the prefix of a 20 s tap holds modes 1 and 2.
    let bytes = std::fs::read(&tap)?;
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3])?;
    let o = beamtwin(&["identify", "--json", cut.to_str().unwrap()])?;
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("warning") && e.contains("truncated") && e.contains("readable prefix"),
        "{e}"
    );
    let cut_v: Value = serde_json::from_slice(&o.stdout)?;
    let f = |v: &Value, i: usize| v["modes"][i]["frequency_hz"].as_f64().unwrap();
    let whole = beamtwin_json("identify --json", &[logs[0]]);
    assert_near!(f(&cut_v, 0), f(&whole, 0), 0.01 * f(&whole, 0));
    // Too little left to read: still a clear error.
    std::fs::write(&cut, &bytes[..bytes.len() / 50])?;
    let o = beamtwin(&["identify", cut.to_str().unwrap()])?;
    assert_failed(&o, "truncated");
    Ok(())
}

#[test]
fn bad_input_is_a_clear_error_naming_the_offending_key_and_a_failing_exit() -> Result<()> {
    let d = beamtwin_tests::tmp_dir("cli-bad");
    let log = d.join("x.mcap");
    let l = log.to_str().unwrap();
    let o = beamtwin(&["simulate", "--excite", "wobble", "-o", l])?;
    assert_failed(&o, "--excite");
    // An unknown preset: the error lists the presets.
    let o = beamtwin(&["simulate", "--controller", "nosuch", "-o", l])?;
    assert_failed(&o, "vsc_saturated");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../assets/controllers/vsc_saturated.toml"
    ))?
    .replace("k_r = 16.0", "k_r = -16.0");
    let bad = write_file(&d, "bad.toml", text);
    let o = beamtwin(&["simulate", "--controller", bad.to_str().unwrap(), "-o", l])?;
    assert_failed(&o, "vsc.k_r");
    let o = beamtwin(&["simulate", "--duration=0", "-o", l])?;
    assert_failed(&o, "--duration");
    // #16 item 9: a missing file's cause was said twice ("…(os error 2): …(os error 2)").
    for args in [
        &[
            "import",
            "/nonexistent/rig.csv",
            "-o",
            l,
            "--map",
            "time=t,accel_v=a,pzt_v=p",
        ][..],
        &["train", "--headless", "--scenario", "/nonexistent/s.toml"][..],
    ] {
        let o = beamtwin(args)?;
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        let e = stderr(&o);
        assert_eq!(e.matches("os error 2").count(), 1, "{args:?}: {e}");
    }
    Ok(())
}

#[test]
fn analyse_reports_the_stable_apf_gain_range_and_flags_the_no_delay_loop() -> Result<()> {
    let v = beamtwin_json("analyse --controller apf --json", &[]);
    assert_eq!(v["stable"], true);
    let kmax = v["apf_gain_sweep"]["max_stable_gain_v_per_v"]
        .as_f64()
        .unwrap();
    // The shipped 6 V/V inside the range; mode 3 goes unstable above it (apf_high_gain).
    assert!(kmax > 6.0 && kmax < 13.0, "{kmax}");
    assert!(v["hurwitz_eq20"]["hurwitz_stable"]
        .as_array()
        .unwrap()
        .iter()
        .all(|b| b == true));
    let o = beamtwin(&["analyse", "--controller", "apf_no_delay", "--json"])?;
    let v: Value = serde_json::from_slice(&o.stdout)?;
    assert_eq!(v["stable"], false);
    assert!(v["modes"][1]["closed_damping_ratio"].as_f64().unwrap() < 0.0);
    Ok(())
}

#[test]
fn demo_writes_logs_plots_and_a_table_for_the_papers_experiment_set() -> Result<()> {
    let d = beamtwin_tests::tmp_dir("cli-demo");
    let o = beamtwin_ok("demo --no-video --out", &[d.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_contains_all(
        &stdout,
        &[
            "settle_5%_s",
            "vsc_saturated",
            "apf_no_delay",
            "Eq. 51",
            "NO",
        ],
    );
    assert!(stderr(&o).contains("[9/9]"), "progress is shown");
    let summary: Value = serde_json::from_slice(&std::fs::read(d.join("summary.json"))?)?;
    assert_eq!(summary["runs"].as_array().unwrap().len(), 7);
    for f in [
        "runs/open_loop.mcap",
        "runs/apf.mcap",
        "runs/vsc_switching.mcap",
        "runs/vsc_saturated.mcap",
        "runs/apf_no_delay.mcap",
        "runs/id_tap.mcap",
        "runs/id_sine_f2.mcap",
    ] {
        let run = hw::log::read_log(&d.join(f))?;
        assert!(!run.samples.is_empty(), "{f}");
    }
    for f in [
        "plots/apf.png",
        "plots/id_tap_spectrum.png",
        "plots/id_sine_f2_lissajous.png",
    ] {
        let b = std::fs::read(d.join(f))?;
        assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{f} is a PNG");
        assert!(b.len() > 10_000, "{f} has content");
    }
    Ok(())
}

#[test]
fn a_log_that_cannot_be_written_is_a_clear_error_not_a_panic() -> Result<()> {
    // #16 item 4: `simulate -o /dev/full` (also run, import, train) panicked with
    // "unreachable: self.writer should never be None", exit 101.
    // #24 item 14: the full disk is named (ENOSPC), with the file. A script is a regular file
    // (#24 item 9: devices are refused as inputs), so the empty script is an empty file.
    let d = tmp_dir("log-dev-full");
    let empty = write_file(&d, "empty.txt", "");
    let train = format!(
        "train --scenario tune_apf --headless --no-debrief --script {} -o /dev/full",
        empty.display()
    );
    for line in [
        "simulate --duration 1 -o /dev/full",
        "run --backend twin --controller apf --duration 0.2 -o /dev/full",
        train.as_str(),
    ] {
        let o = beamtwin(&line.split_whitespace().collect::<Vec<_>>())?;
        assert_eq!(o.status.code(), Some(1), "{line}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("log /dev/full") && stderr(&o).contains("disk is full"),
            "{line}: {}",
            stderr(&o)
        );
        assert!(!stderr(&o).contains("panicked"), "{line}: {}", stderr(&o));
    }
    Ok(())
}

#[test]
fn excitations_outside_one_set_of_physical_bounds_are_refused() -> Result<()> {
    // #16 item 8: tap:-5, tap:1e9 (tip acceleration 3.8e188), release:10, random:-1 and a sine
    // above Nyquist were accepted.
    let d = tmp_dir("excite-bounds");
    let log = d.join("e.mcap");
    for bad in [
        "tap:-5",
        "tap:1e9",
        "release:10",
        "random:-1",
        "sine:300",
        "sine:16:50",
        "chirp:1:400",
    ] {
        let o = beamtwin(&[
            "simulate",
            "--excite",
            bad,
            "--duration",
            "0.1",
            "-o",
            log.to_str().unwrap(),
        ])?;
        assert_eq!(o.status.code(), Some(1), "{bad}: {}", stderr(&o));
        assert!(stderr(&o).contains("--excite"), "{bad}: {}", stderr(&o));
    }
    // The bounds leave the paper's experiments and a large release alone.
    for good in [
        "tap",
        "tap:-0.01",
        "release:0.2",
        "sine:16.41",
        "chirp:1:30",
        "random",
    ] {
        let o = beamtwin(&[
            "simulate",
            "--excite",
            good,
            "--duration",
            "0.1",
            "-o",
            log.to_str().unwrap(),
        ])?;
        assert!(o.status.success(), "{good}: {}", stderr(&o));
    }
    Ok(())
}

#[test]
fn a_command_refuses_to_write_its_log_or_config_over_its_own_input() -> Result<()> {
    // #16 item 6: `import -o` onto its CSV and `simulate --beam X -o X` destroyed their input.
    let d = beamtwin_tests::tmp_dir("cli-overwrite");
    let rig = write_file(&d, "rig.toml", twin::config::QIU2009_TOML);
    let r = rig.to_str().unwrap();
    for args in [
        vec!["simulate", "--beam", r, "-o", r],
        vec!["run", "--backend", "twin", "--beam", r, "-o", r],
        vec!["tune", "--beam", r, "-o", r],
    ] {
        let o = beamtwin(&args)?;
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert!(
            stderr(&o).contains("refusing to overwrite"),
            "{}",
            stderr(&o)
        );
    }
    assert_eq!(std::fs::read_to_string(&rig)?, twin::config::QIU2009_TOML);
    let csv = write_file(&d, "rig.csv", "t_s,accel_v\n0,0\n0.002,0.1\n");
    let c = csv.to_str().unwrap();
    let o = beamtwin(&["import", c, "--map", "t=t_s,accel=accel_v", "-o", c])?;
    assert_exit_1(&o, "refusing to overwrite");
    assert!(std::fs::read_to_string(&csv)?.starts_with("t_s,accel_v"));
    Ok(())
}

/// Wait until `ready()` (at most two minutes; then the test fails).
fn wait_until(ready: impl Fn() -> bool) {
    let t0 = std::time::Instant::now();
    while !ready() {
        assert!(t0.elapsed().as_secs() < 120, "it never got there");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

#[test]
fn an_interrupted_simulate_finalises_its_log() -> Result<()> {
    // #16 item 5: SIGINT/SIGTERM during a long simulate left an unfinalised MCAP that no reader
    // took. Now the loop ends at the next tick and the log is finalised.
    let d = beamtwin_tests::tmp_dir("cli-sim-sigint");
    for signal in [
        nix::sys::signal::Signal::SIGINT,
        nix::sys::signal::Signal::SIGTERM,
    ] {
        let log = d.join(format!("{signal}.mcap"));
        let child = beamtwin_tests::beamtwin_command(
            "simulate --controller apf --excite tap --duration 3000 -o",
            &[log.to_str().unwrap()],
        )?
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .map(beamtwin_tests::KillOnDrop::new)?;
        // In the run's loop (#24 item 9: a signal before it ends the process at once): the
        // log exists once the run phase is open.
        wait_until(|| log.exists());
        std::thread::sleep(std::time::Duration::from_millis(1000));
        nix::sys::signal::kill(nix::unistd::Pid::from_raw(child.id() as i32), signal)?;
        let out = child.wait_with_output()?;
        assert!(out.status.success(), "{signal}: {}", stderr(&out));
        assert!(stderr(&out).contains("finalised"), "{}", stderr(&out));
        let run = hw::log::read_log(&log)?;
        assert!(
            run.samples.len() > 10,
            "{signal}: {} samples",
            run.samples.len()
        );
        assert!(run.samples.len() < 1_500_000, "it stopped early");
    }
    Ok(())
}

#[test]
fn an_interrupted_demo_stops_with_its_logs_finalised_and_says_so() -> Result<()> {
    // #16: a signal during `demo` killed it with the log in progress unfinalised.
    let d = beamtwin_tests::tmp_dir("cli-demo-sigterm");
    let out_dir = d.join("demo");
    let child =
        beamtwin_tests::beamtwin_command("demo --no-video --out", &[out_dir.to_str().unwrap()])?
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .map(beamtwin_tests::KillOnDrop::new)?;
    // Past the modes table, into the first identification run (its log begun).
    let runs = out_dir.join("runs");
    wait_until(|| std::fs::read_dir(&runs).is_ok_and(|mut r| r.next().is_some()));
    std::thread::sleep(std::time::Duration::from_millis(500));
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )?;
    let out = child.wait_with_output()?;
    assert_exit_1(&out, "stopped by a signal");
    assert!(!out_dir.join("summary.json").exists());
    // Every log it began reads back whole (finalised, not a truncated prefix).
    let logs: Vec<_> = std::fs::read_dir(out_dir.join("runs"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    assert!(!logs.is_empty());
    for l in &logs {
        hw::log::read_log(l).map_err(|e| anyhow::anyhow!("{}: {e}", l.display()))?;
    }
    Ok(())
}

#[test]
fn calibrate_refuses_a_directory_as_its_output_before_any_work() -> Result<()> {
    // #16 item 6: `calibrate -o DIR` failed only after 29 s of work.
    let d = beamtwin_tests::tmp_dir("cli-cal-dir");
    // The output is checked first: the error names the folder, not the missing input.
    let o = beamtwin(&["calibrate", "missing.mcap", "-o", d.to_str().unwrap()])?;
    assert_exit_1(&o, "is a directory");
    assert!(
        !String::from_utf8_lossy(&o.stderr).contains("missing.mcap"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    Ok(())
}

#[test]
fn a_controller_limit_beyond_the_d_a_is_clamped_to_the_d_a_as_on_the_rig() -> Result<()> {
    // #16 item 9: `simulate` logged dac_v = ±1000 when a controller's dac_limit_v exceeded the
    // D/A range, while `run` clamped to ±5 V. One rule for both: the D/A's range.
    let d = tmp_dir("cli-daclimit");
    let wide = "law = \"apf\"\ndac_limit_v = 1000.0\n[apf]\ngain_v_per_v = 60.0\ndelay_s = 0.0288\ncorner_a_hz = 35.0\ncorner_b_hz = 20.0\n";
    let law = write_file(&d, "wide.toml", wide);
    let log = d.join("wide.mcap");
    let v = beamtwin_json(
        "simulate --excite release --duration 1 --json",
        &[
            "--controller",
            law.to_str().unwrap(),
            "-o",
            log.to_str().unwrap(),
        ],
    );
    assert_eq!(v["peak_dac_v"].as_f64().unwrap(), 5.0, "{v}");
    let run = hw::log::read_log(&log)?;
    assert!(run.commands.iter().all(|c| c.dac_v.abs() <= 5.0));
    Ok(())
}
