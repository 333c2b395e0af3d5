//! `run --backend udp://… --console --live --live-control` in a real terminal (tmux) against
//! the emulator (#15): the run console draws, shows a viewer's gain change and `+` goes on from
//! it (one control for both), `e` e-stops — the emulator, watched through its own live view
//! (`serve --live`, the truth the client cannot see), confirms 0 V at the actuator — and `q`
//! ends the run with a readable log and the terminal given back. And
//! `train --live`: an instructor's Foxglove client watches the trainee's session.

use std::time::Duration;

use anyhow::Result;
use beamtwin_tests::{in_tmux, live_port_in, spawn_serve_live, tmp_dir};

#[test]
fn run_console_on_the_emulator_takes_keys_e_stops_to_0_v_and_ends_with_a_readable_log() -> Result<()>
{
    let d = tmp_dir("run-console");
    let log = d.join("rig.mcap");
    let (mut serve, addr, live_port, _lines) =
        spawn_serve_live(&["--sessions", "1", "--live", "127.0.0.1:0"]);
    let live_port = live_port.expect("serve --live prints its address");
    // The emulator's truth, read by a Foxglove client (no Foxglove code) until serve exits.
    let viewer = std::thread::spawn(move || beamtwin_tests::live_client(live_port, 120, &[]));
    // The run has its own live view beside the console, with live control: a viewer sets the
    // gain to 9 at 0.5 s; the console shows it, and its `+` goes on from there.
    let err = d.join("run-stderr.txt");
    let tmux = in_tmux(
        "run-console",
        &format!("run --backend udp://{addr} --controller apf --excite tap --duration 60 --console --live 127.0.0.1:0 --live-control --live-wait-s 60"),
        &log,
        &err,
    )?;
    let run_port = live_port_in(&err);
    let tuner =
        std::thread::spawn(move || beamtwin_tests::live_client(run_port, 120, &["0.5:gain:9"]));
    let s = tmux.wait_for("live > set gain 9", Duration::from_secs(30));
    for want in [
        "run on udp://",
        "ARMED",
        "Tip acceleration (V)",
        "gain   9.0000",
        "live view: ws://127.0.0.1:",
    ] {
        assert!(s.contains(want), "missing `{want}`:\n{s}");
    }
    // A network DAQ sends no shape: the console says so instead of drawing a beam.
    assert!(s.contains("no beam shape from this backend"), "{s}");
    tmux.keys("+");
    let s = tmux.wait_for("console > set gain 11.25", Duration::from_secs(10));
    assert!(s.contains("gain   11.2500"), "{s}");
    tmux.keys("e");
    let s = tmux.wait_for("console > set estop true", Duration::from_secs(10));
    assert!(s.contains("E-STOP") && s.contains("estop  true"), "{s}");
    std::thread::sleep(Duration::from_millis(1500));
    tmux.keys("q");
    let s = tmux.wait_for("BEAMTWIN-EXIT=", Duration::from_secs(20));
    assert!(s.contains("BEAMTWIN-EXIT=0"), "{s}");
    assert!(s.contains("log finalised") && s.contains("log:"), "{s}");
    assert!(
        !s.contains("Tip acceleration (V)"),
        "alternate screen left behind:\n{s}"
    );
    drop(tmux);
    assert!(serve.wait()?.success());
    // The log: both changes, from the console, accepted; 0 V commands from the e-stop on.
    let back = hw::log::read_log(&log)?;
    let actions = back.messages::<twin::train::OperatorAction>()?;
    let said: Vec<(&str, &str, bool)> = actions
        .iter()
        .map(|a| (a.action.as_str(), a.source.as_str(), a.accepted))
        .collect();
    assert_eq!(
        said,
        [
            ("set gain 9", "live", true),
            ("set gain 11.25", "console", true),
            ("set estop true", "console", true)
        ]
    );
    // The viewer that tuned the gain watched the run to its end.
    let tuned = tuner.join().expect("the tuner");
    assert!(tuned["sample_count"].as_u64().unwrap_or(0) > 500, "{tuned}");
    let t_stop = actions[2].t_s;
    let cmds: Vec<(f64, f64)> = back.commands.iter().map(|c| (c.t_s, c.dac_v)).collect();
    assert!(cmds.iter().any(|(t, v)| *t < t_stop && v.abs() > 1e-3));
    let last_driven = cmds.iter().rposition(|(_, v)| *v != 0.0).expect("driven");
    assert!(
        cmds[last_driven].0 <= t_stop + 0.05,
        "driven at {} s after an e-stop at {t_stop} s",
        cmds[last_driven].0
    );
    // The emulator confirms: its actuator voltage is exactly 0 from the e-stop to the end (the
    // second and more between `e` and `q`), and was not before.
    let v = viewer.join().expect("the viewer");
    let amp: Vec<(f64, f64)> = v["commands"]
        .as_array()
        .expect("commands")
        .iter()
        .map(|c| {
            (
                c[0].as_f64().unwrap_or(-1.0),
                c[1].as_f64().unwrap_or(f64::NAN),
            )
        })
        .collect();
    assert!(amp.iter().any(|(t, a)| *t < t_stop && a.abs() > 0.1), "{v}");
    let held: Vec<f64> = amp
        .iter()
        .filter(|(t, _)| *t > t_stop + 0.1)
        .map(|x| x.1)
        .collect();
    assert!(
        held.len() >= 500,
        "{} emulator ticks after the e-stop",
        held.len()
    );
    assert!(held.iter().all(|a| *a == 0.0), "{held:?}");
    Ok(())
}

#[test]
fn a_training_session_streams_live_to_an_instructor_while_the_trainee_uses_the_console(
) -> Result<()> {
    let d = tmp_dir("train-live");
    let (log, err) = (d.join("session.mcap"), d.join("stderr.txt"));
    let tmux = in_tmux(
        "train-live",
        "train --scenario tune_apf --no-debrief --live 127.0.0.1:0",
        &log,
        &err,
    )?;
    let help = tmux.wait_for("Help (h to close)", Duration::from_secs(30));
    assert!(help.contains("Tune APF"), "{help}");
    let port = live_port_in(&err);
    let viewer = std::thread::spawn(move || beamtwin_tests::live_client(port, 120, &[]));
    tmux.keys("x"); // closes the opening help; the clock starts
    let s = tmux.wait_for("law: apf", Duration::from_secs(10));
    assert!(s.contains("ARMED"), "{s}");
    std::thread::sleep(Duration::from_secs(3));
    tmux.keys("q");
    let s = tmux.wait_for("BEAMTWIN-EXIT=", Duration::from_secs(20));
    assert!(s.contains("BEAMTWIN-EXIT=0"), "{s}");
    let v = viewer.join().expect("the viewer");
    // The session's samples, in order, as the log has them; the beam as a scene.
    let back = hw::log::read_log(&log)?;
    let n = v["sample_count"].as_u64().unwrap_or(0);
    assert!(n >= 1000, "{n} samples streamed: {v}");
    assert!(
        n <= back.samples.len() as u64 && v["in_order"] == true,
        "{v}"
    );
    assert!(v["scene"].as_u64().unwrap_or(0) >= 100, "{v}");
    Ok(())
}
