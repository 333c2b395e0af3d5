//! `beamtwin serve` and `beamtwin run` over loopback: the same controller closes the loop on the
//! emulator as on the in-process twin; link faults are counted and survived; a dead emulator
//! ends the run clearly with a readable log; a dead controller trips the emulator's watchdog;
//! SIGTERM stops a run at 0 V with the log finalised.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Result;
use beamtwin_tests::{
    beamtwin, beamtwin_command, beamtwin_json, beamtwin_line, spawn_serve as serve, stderr,
    tmp_dir, TmpDir,
};
use serde_json::Value;

/// The rig tests measure real-time behaviour: run them one at a time so they do not starve
/// each other of the machine's cores.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// A rig test's setup: its turn ([`serial`]) and a fresh scratch directory named `name`.
fn rig_test(name: &str) -> (std::sync::MutexGuard<'static, ()>, TmpDir) {
    (serial(), tmp_dir(name))
}

/// `run` of the `vsc_saturated` law on a 4 s tap against a fresh one-session emulator (`serve
/// --sessions 1` with `extra` arguments), logging to `log`; the run must succeed and the
/// emulator then exit. Returns the run's JSON summary and the emulator's address.
fn run_vsc_tap_over_udp(extra: &[&str], log: &Path) -> Result<(Value, String)> {
    let (mut child, addr, _lines) = serve(&[&["--sessions", "1"][..], extra].concat());
    let backend = format!("udp://{addr}");
    let v = beamtwin_json(
        "run --controller vsc_saturated --excite tap --duration 4 --json",
        &["--backend", &backend, "-o", log.to_str().unwrap()],
    );
    child.wait()?;
    Ok((v, addr))
}

/// [`run_vsc_tap_over_udp`] until a run whose link shows no gap the machine made, at most three
/// runs (the last is returned either way, for the caller's assertions to judge). `held(link)`
/// says whether a run's link counters show ticks the emulator or the client did not get to in
/// time although nothing injected that — this VM's host at times holds the virtual CPU for
/// 2–18 ms (an empty loop paced at 2 ms misses ticks too: `bench --live-stall-s`), which breaks
/// any real-time link whatever the code does. The assertions stay strict on the run kept.
fn run_vsc_tap_over_udp_clean(
    extra: &[&str],
    log: &Path,
    held: impl Fn(&Value) -> bool,
) -> Result<(Value, String)> {
    let mut last = run_vsc_tap_over_udp(extra, log)?;
    for _ in 1..3 {
        if !held(&last.0["link"]) {
            break;
        }
        let _ = std::fs::remove_file(log);
        last = run_vsc_tap_over_udp(extra, log)?;
    }
    Ok(last)
}

/// `run` of the `apf` law on a 30 s tap on `backend`, logging to `log`, not yet started: the
/// caller adds arguments, sets its standard streams and spawns it.
fn apf_tap_run_30s(backend: &str, log: &Path) -> Command {
    beamtwin_command(
        "run --controller apf --excite tap --duration 30",
        &["--backend", backend, "-o", log.to_str().unwrap()],
    )
    .unwrap()
}

/// Until a run's log exists (its loop has begun; a loaded machine can take seconds to load the
/// rig and connect), at most two minutes.
fn wait_for_log(log: &Path) {
    beamtwin_tests::wait_for_file(log, Duration::from_secs(120), "no log appeared");
}

fn settling(v: &Value) -> f64 {
    v["summary"]["settling_time_s"].as_f64().unwrap()
}

#[test]
fn udp_loop_against_the_emulator_damps_a_tap_like_the_in_process_twin() -> Result<()> {
    let (_one, d) = rig_test("rig-udp");
    let log = d.join("rig.mcap");
    // Nothing is injected: a held sample is the machine's.
    let (rig, addr) =
        run_vsc_tap_over_udp_clean(&[], &log, |l| l["stale_holds"].as_u64() != Some(0))?;
    let sim_log = d.join("sim.mcap");
    let o = beamtwin_line(
        "simulate --controller vsc_saturated --excite tap --duration 4 --json -o",
        &[sim_log.to_str().unwrap()],
    )?;
    let sim: Value = serde_json::from_slice(&o.stdout)?;
    let (a, b) = (settling(&rig), sim["settling_time_s"].as_f64().unwrap());
    // Criterion: settling time within 10 % of the in-process twin's.
    assert!((a / b - 1.0).abs() <= 0.10, "udp {a} s vs in-process {b} s");
    assert_eq!(rig["ticks"], 2000);
    assert_eq!(rig["link"]["bad_tags"], 0);
    // The rig log has the twin's schema plus timing and backend metadata.
    let run = hw::log::read_log(&log)?;
    assert_eq!(run.samples.len(), 2000);
    assert_eq!(run.timing.len(), 2000);
    assert!(
        run.samples[100].tip_accel_mps2.is_some(),
        "the emulator's truth channels"
    );
    assert_eq!(run.meta.as_ref().unwrap().backend, format!("udp://{addr}"));
    assert!(run.metadata["beamtwin.backend"].contains_key("received"));
    Ok(())
}

#[test]
fn injected_loss_reordering_duplicates_and_corruption_are_counted_and_the_loop_keeps_its_tick(
) -> Result<()> {
    let (_one, d) = rig_test("rig-inject");
    let inject = "loss=0.02,reorder=0.01,duplicate=0.01,corrupt=0.01,garbage=0.01,seed=11";
    // Six samples in a row lost by a 2 % loss is a 1e-10 event: a zeroed input is the machine's.
    let (v, _) = run_vsc_tap_over_udp_clean(&["--inject", inject], &d.join("rig.mcap"), |l| {
        l["stale_zeros"].as_u64() != Some(0)
    })?;
    let l = &v["link"];
    for key in [
        "lost",
        "duplicates",
        "reordered",
        "bad_tags",
        "malformed",
        "stale_holds",
    ] {
        assert!(l[key].as_u64().unwrap() > 0, "{key} not counted: {l}");
    }
    // 2 % of 2000 samples lost (binomial: 40 ± 19 at 3σ) plus the reordered ones.
    let lost = l["lost"].as_u64().unwrap();
    assert!((20..=120).contains(&lost), "lost {lost}");
    assert_eq!(v["ticks"], 2000, "every tick ran");
    assert_eq!(l["stale_zeros"], 0, "no gap outlasted the hold");
    assert!(v["summary"]["stable"].as_bool().unwrap());
    Ok(())
}

#[test]
fn killing_the_emulator_ends_the_run_within_a_second_with_a_clear_error_and_a_readable_log(
) -> Result<()> {
    let (_one, d) = rig_test("rig-kill");
    let (mut child, addr, _lines) = serve(&["--sessions", "1"]);
    let log = d.join("rig.mcap");
    let run = apf_tap_run_30s(&format!("udp://{addr}"), &log)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map(beamtwin_tests::KillOnDrop::new)?;
    wait_for_log(&log);
    std::thread::sleep(Duration::from_secs(2));
    child.kill()?;
    let killed = Instant::now();
    let out = run.wait_with_output()?;
    let took = killed.elapsed();
    // Stated bound: 250 periods (0.50 s) of wall-clock silence, plus exit; at most 1.5 s.
    assert!(took < Duration::from_millis(1500), "took {took:?}");
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("silent") && e.contains("log"), "{e}");
    let r = hw::log::read_log(&log)?;
    assert!(r.samples.len() > 500, "{} samples", r.samples.len());
    assert!(r.metadata["beamtwin.backend"]["error"].contains("silent"));
    Ok(())
}

#[test]
fn a_controller_that_stops_answering_trips_the_emulators_watchdog() -> Result<()> {
    let (_one, d) = rig_test("rig-watchdog");
    let (mut child, addr, lines) = serve(&["--sessions", "1", "--watchdog-periods", "25"]);
    let log = d.join("rig.mcap");
    let mut run = apf_tap_run_30s(&format!("udp://{addr}"), &log)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map(beamtwin_tests::KillOnDrop::new)?;
    wait_for_log(&log);
    std::thread::sleep(Duration::from_secs(2));
    run.kill()?; // SIGKILL: no STOP frame, no goodbye
    run.wait()?;
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut saw = None;
    while Instant::now() < deadline {
        if let Ok(l) = lines.recv_timeout(Duration::from_millis(200)) {
            if l.contains("watchdog") {
                saw = Some(l);
                break;
            }
        }
    }
    let l = saw.expect("the emulator reports its watchdog");
    assert!(
        l.contains("actuator 0 V") && l.contains("25 periods"),
        "{l}"
    );
    child.kill().ok();
    child.wait()?;
    Ok(())
}

#[test]
fn sigterm_stops_a_real_time_run_at_0_v_with_the_log_finalised() -> Result<()> {
    let (_one, d) = rig_test("rig-sigterm");
    let log = d.join("rig.mcap");
    let run = apf_tap_run_30s("twin", &log)
        .arg("--json")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map(beamtwin_tests::KillOnDrop::new)?;
    // In the run's loop (#24 item 9: a signal before it ends the process at once): its log
    // exists once the run phase is open.
    wait_for_log(&log);
    std::thread::sleep(Duration::from_millis(1000));
    let pid = nix::unistd::Pid::from_raw(run.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM)?;
    let out = run.wait_with_output()?;
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout)?;
    assert_eq!(v["stopped_by_signal"], true);
    let ticks = v["ticks"].as_u64().unwrap();
    assert!(ticks > 300 && ticks < 15_000, "{ticks}");
    let r = hw::log::read_log(&log)?;
    assert_eq!(r.samples.len() as u64, ticks);
    assert!(r.commands.iter().all(|c| c.dac_v.abs() <= 5.0));
    Ok(())
}

#[test]
fn the_comedi_backend_without_its_feature_or_card_fails_with_a_message_saying_what_to_do(
) -> Result<()> {
    let d = tmp_dir("rig-comedi");
    let log = d.join("rig.mcap");
    let l = log.to_str().unwrap();
    let o = beamtwin_line("run --backend comedi:///dev/comedi0 --duration 1 -o", &[l])?;
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("comedi://") && e.contains("--features comedi"),
        "{e}"
    );
    let o = beamtwin_line("run --backend comedi:/dev/x -o", &[l])?;
    assert!(stderr(&o).contains("--backend"), "{}", stderr(&o));
    Ok(())
}

#[test]
fn a_nan_command_is_applied_as_zero_volts_and_the_emulator_keeps_running() -> Result<()> {
    // #16 item 1: after HELLO/CONFIG one COMMAND with dac_v = NaN (valid CRC) made `serve`
    // exit 1 ("beam state went non-finite"). A device treats it as 0 V, counts it, runs on.
    use hw::protocol::{Frame, Key};
    let _one = serial();
    let (mut child, addr, lines) = serve(&["--sessions", "1"]);
    let mut c = beamtwin_tests::RawClient::connect(&addr, &Key::NONE, "excite=tap:0.01")?;
    let mut samples = 0;
    while samples < 300 {
        if let Some(Frame::Sample { seq, values, .. }) = c.recv()? {
            assert!(
                values.iter().all(|v| v.is_finite()),
                "sample {seq}: {values:?}"
            );
            samples += 1;
            // Every third command is NaN or infinite; the rest are ordinary.
            let dac_v = match seq % 3 {
                0 => f32::NAN,
                1 => f32::INFINITY,
                _ => 0.5,
            };
            c.send(&Frame::Command { seq, dac_v })?;
        }
    }
    c.send(&Frame::Stop { reason: 0 })?;
    let status = child.wait()?;
    assert!(status.success(), "serve exited {status}");
    let said = beamtwin_tests::lines_after_exit(&lines);
    let end = said
        .iter()
        .find(|l| l.contains("session end"))
        .unwrap_or_else(|| panic!("no session end in {said:?}"));
    assert!(end.contains("non-finite applied as 0 V"), "{end}");
    assert!(
        !end.contains(" 0 non-finite"),
        "the NaN commands are counted: {end}"
    );
    Ok(())
}

#[test]
fn serve_refuses_a_watchdog_that_never_trips_and_a_meaningless_idle_timeout() -> Result<()> {
    // #16 item 8: `--watchdog-periods 0` kept the actuator at 0 V forever while `run` reported
    // success; NaN, negative and zero idle timeouts were accepted.
    for (flag, value) in [
        ("--watchdog-periods", "0"),
        ("--idle-timeout-s", "nan"),
        ("--idle-timeout-s", "-1"),
        ("--idle-timeout-s", "0"),
    ] {
        let out = beamtwin(&["serve", &format!("{flag}={value}")])?;
        assert_eq!(
            out.status.code(),
            Some(1),
            "serve {flag} {value}: a bad value"
        );
        assert!(stderr(&out).contains(flag), "{}", stderr(&out));
    }
    Ok(())
}

#[test]
fn a_run_that_never_started_does_not_claim_a_finalised_log() -> Result<()> {
    // #16 item 9: a dead port said "(log X finalised)" although no log was made.
    let e = beamtwin_tests::run_refused("udp://127.0.0.1:9", &[]);
    assert!(
        e.contains("no log written") && !e.contains("finalised"),
        "{e}"
    );
    // It said "no CONFIG reply within 2.0 s" after 0.3 s; now it says what it saw, and when.
    assert!(e.contains("nothing listens there"), "{e}");
    Ok(())
}
