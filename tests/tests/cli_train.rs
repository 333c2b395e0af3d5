//! `beamtwin train` from the command line: headless runs with a script, bad scenario files, and
//! the live console end to end in a real terminal (tmux): it draws, takes keys, quits, restores
//! the terminal and leaves a finalised session log.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::time::{Duration, Instant};

use anyhow::Result;
use beamtwin_tests::{
    assert_contains_all, assert_exit_1, beamtwin, beamtwin_json, beamtwin_ok, beamtwin_path,
    tmp_dir, write_file, Tmux,
};
use twin::train::{OperatorAction, ScenarioEvent};

#[test]
fn a_headless_session_with_a_script_is_scored_debriefed_and_logged() -> Result<()> {
    let d = tmp_dir("train-headless");
    let script = d.join("late.txt");
    std::fs::write(&script, "# the delay found late\n8.0 set dt_ms 28.8\n")?;
    let log = d.join("s.mcap");
    let j = beamtwin_json(
        "train --scenario stabilise_mode2 --headless --json --script",
        &[script.to_str().unwrap(), "-o", log.to_str().unwrap()],
    );
    let card = &j["score_card"];
    assert_eq!(card["objective_met"], true);
    let late = card["time_to_objective_s"].as_f64().unwrap();
    let reference = j["debrief"]["reference"]["time_to_objective_s"]
        .as_f64()
        .unwrap();
    assert!(
        late > reference,
        "acting at 8 s is slower than the reference's 3 s"
    );
    assert_eq!(j["debrief"]["key_action"], "set dt_ms");
    assert_eq!(j["debrief"]["session_action_s"].as_f64(), Some(8.0));
    assert!(card["score"].as_f64().unwrap() < j["debrief"]["reference"]["score"].as_f64().unwrap());
    let back = hw::log::read_log(&log)?;
    let actions = back.messages::<OperatorAction>()?;
    assert_eq!(actions.len(), 1);
    assert_eq!(actions[0].source, "script");
    let events = back.messages::<ScenarioEvent>()?;
    assert!(events.iter().any(|e| e.kind == "end"));
    // The session log is a twin run like any other: the law's state every tick and the beam's
    // shape at 50 Hz, so `render` draws it.
    assert_eq!(back.controller.len(), back.samples.len());
    assert!(
        back.controller.iter().all(|c| c.law == "apf"),
        "{:?}",
        back.controller.first()
    );
    let n_shapes = back.shapes.len();
    assert!(
        n_shapes * 10 >= back.samples.len(),
        "{n_shapes} shapes for {} samples",
        back.samples.len()
    );
    let png = d.join("frame.png");
    // A render of the session log.
    beamtwin_ok(
        "render --still 5.0 --quiet",
        &[log.to_str().unwrap(), "-o", png.to_str().unwrap()],
    );
    assert!(std::fs::metadata(&png)?.len() > 1000);

    // The same session on the linear twin (#14): the same verdict, and its time to the
    // objective within one 0.4 s window of the rapier twin's.
    let lin = beamtwin_json(
        "train --scenario stabilise_mode2 --headless --json --model linear --script",
        &[
            script.to_str().unwrap(),
            "-o",
            d.join("lin.mcap").to_str().unwrap(),
        ],
    );
    assert_eq!(lin["score_card"]["objective_met"], true);
    let t_lin = lin["score_card"]["time_to_objective_s"].as_f64().unwrap();
    assert!(
        (t_lin - late).abs() <= 0.4,
        "linear {t_lin} s vs rapier {late} s"
    );
    let o = beamtwin(&["train", "--headless", "--model", "linear:0"])?;
    assert_exit_1(&o, "--model");

    let o = beamtwin(&["train", "--list"])?;
    let text = String::from_utf8_lossy(&o.stdout);
    assert_contains_all(
        &text,
        &[
            "identify_mode1",
            "tune_apf",
            "stabilise_mode2",
            "cure_chattering",
            "sensor_fault",
            "shadow_alarm",
        ],
    );
    let bad = write_file(
        &d,
        "bad.toml",
        twin::train::preset_scenario("tune_apf")
            .unwrap()
            .replace("by_s = 10.0", "by_s = -1.0"),
    );
    let o = beamtwin(&["train", "--scenario", bad.to_str().unwrap(), "--headless"])?;
    assert_exit_1(&o, "objective.by_s");
    // Without a terminal the console refuses, saying what to do instead.
    let o = beamtwin(&["train", "-o", d.join("x.mcap").to_str().unwrap()])?;
    assert_exit_1(&o, "--headless");
    Ok(())
}

/// A tmux server running `beamtwin train --scenario tune_apf` logging to `log`, followed by
/// `then` in its shell; with the screen once the opening help shows.
fn train_console(tag: &str, log: &std::path::Path, then: &str) -> Result<(Tmux, String)> {
    let shell = format!(
        "{} train --scenario tune_apf --no-debrief -o {}{then}",
        beamtwin_path()?.display(),
        log.display()
    );
    let tmux = Tmux::start(tag, &shell);
    let help = tmux.wait_for("Help (h to close)", Duration::from_secs(30));
    Ok((tmux, help))
}

#[test]
fn the_console_runs_in_a_real_terminal_takes_keys_and_restores_it() -> Result<()> {
    let d = tmp_dir("train-tmux");
    let log = d.join("session.mcap");
    let (tmux, help) = train_console("test", &log, "; echo BEAMTWIN-EXIT=$?; sleep 60")?;
    assert!(
        help.contains("Tune APF") && help.contains("Briefing"),
        "{help}"
    );
    tmux.cmd(&["send-keys", "-t", "bt", "x"]); // closes the opening help; the clock starts
    let s = tmux.wait_for("law: apf", Duration::from_secs(10));
    assert!(
        s.contains("Tip acceleration (V)") && s.contains("ARMED"),
        "{s}"
    );
    assert!(s.contains("gain   1.000 V/V"), "{s}");
    tmux.cmd(&["send-keys", "-t", "bt", "+"]);
    let s = tmux.wait_for("gain   1.250 V/V", Duration::from_secs(10));
    assert!(s.contains("gain   1.250 V/V"), "{s}");
    // A resize redraws at the new size.
    tmux.cmd(&["resize-window", "-t", "bt", "-x", "100", "-y", "34"]);
    std::thread::sleep(Duration::from_millis(600));
    assert!(tmux.screen().contains("Tune APF"));
    tmux.cmd(&["send-keys", "-t", "bt", "q"]);
    let s = tmux.wait_for("BEAMTWIN-EXIT=", Duration::from_secs(20));
    // Back on the normal screen: the score card is there, the console is gone.
    assert!(s.contains("BEAMTWIN-EXIT=0"), "{s}");
    assert!(s.contains("score:") && s.contains("session log:"), "{s}");
    // The pacing is reported: ticks that fell more than a frame behind the wall clock.
    assert!(s.contains("pacing:") && s.contains("late ticks of"), "{s}");
    assert!(
        !s.contains("Tip acceleration (V)"),
        "alternate screen left behind:\n{s}"
    );
    let back = hw::log::read_log(&log)?;
    let actions = back.messages::<OperatorAction>()?;
    let a = actions
        .iter()
        .find(|a| a.action.starts_with("set gain"))
        .unwrap();
    assert_eq!(a.source, "operator");
    assert!(a.accepted);
    assert!(back.samples.len() > 100);
    drop(tmux);
    Ok(())
}

#[test]
fn a_lost_terminal_ends_the_session_like_q_with_the_log_finalised() -> Result<()> {
    // #16 item 3: when the terminal went away (ssh drop, killed pane) `train` ran on at 70 % CPU,
    // ignored SIGTERM, and left an unreadable log. Killing the tmux server hangs up the pane.
    let d = tmp_dir("train-hangup");
    let log = d.join("session.mcap");
    let (tmux, _) = train_console("hup", &log, "")?;
    tmux.cmd(&["send-keys", "-t", "bt", "x"]);
    let s = tmux.wait_for("law: apf", Duration::from_secs(10));
    assert!(s.contains("ARMED"), "{s}");
    std::thread::sleep(Duration::from_millis(1500));
    tmux.cmd(&["kill-server"]);
    // The session ends at once: the log is finalised and readable within seconds.
    let t0 = Instant::now();
    let back = loop {
        match hw::log::read_log(&log) {
            Ok(r) => break r,
            Err(e) if t0.elapsed() > Duration::from_secs(15) => {
                panic!("the log was not finalised after the hang-up: {e}")
            }
            Err(_) => std::thread::sleep(Duration::from_millis(200)),
        }
    };
    assert!(back.samples.len() > 100, "{} samples", back.samples.len());
    // It ended as a session ends (the `end` event, the score), not by being killed.
    let events = back.messages::<ScenarioEvent>()?;
    assert!(events.iter().any(|e| e.kind == "end"), "{events:?}");
    drop(tmux);
    Ok(())
}
