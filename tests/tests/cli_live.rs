//! `simulate --live` end to end (#15): a Foxglove WebSocket client written without Foxglove's
//! code (`tests/python/live_client.py`, the `websockets` package) connects, gets the server
//! info and the channel advertisements (the log's topics and schema names), subscribes, and
//! decodes the samples of a 5 s run in order, and the 3D scene.

use std::io::{BufRead, BufReader};
use std::process::Stdio;

use anyhow::Result;
use beamtwin_tests::{
    assert_exit_1, beamtwin_command, beamtwin_line, spawn_serve, tmp_dir, KillOnDrop,
};
use hw::log::Message;

/// Start `beamtwin LINE -o LOG` with a live view on a free port; the child and the port.
fn start_live(line: &str, log: &std::path::Path) -> Result<(KillOnDrop, u16)> {
    start_live_said(line, log, &[]).map(|(c, p, _)| (c, p))
}

/// [`start_live`] with `extra` arguments, also returning what it said before its address.
fn start_live_said(
    line: &str,
    log: &std::path::Path,
    extra: &[&str],
) -> Result<(KillOnDrop, u16, String)> {
    // The client's Python first (made on first use): the run waits for its viewer only so long.
    drop(beamtwin_tests::python3());
    let mut args = vec!["-o", log.to_str().expect("UTF-8")];
    args.extend(extra);
    let mut child = beamtwin_command(line, &args)?
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map(beamtwin_tests::KillOnDrop::new)?;
    let mut err = BufReader::new(child.stderr.take().expect("stderr"));
    let mut line = String::new();
    let mut said = String::new();
    while !line.contains("live: ws://") {
        line.clear();
        if err.read_line(&mut line)? == 0 {
            anyhow::bail!("no live address on stderr: {said}");
        }
        said += &line;
    }
    // Keep draining stderr so the child never blocks on it.
    std::thread::spawn(move || for _ in err.lines() {});
    let port = beamtwin_tests::live_port_of(&line)
        .unwrap_or_else(|| panic!("no live address in `{line}`"));
    Ok((child, port, said))
}

#[test]
fn a_foxglove_client_receives_the_samples_of_a_live_run_in_order_and_the_scene() -> Result<()> {
    let d = tmp_dir("live");
    let log = d.join("live.mcap");
    let (mut child, port) = start_live(
        "simulate --controller apf --excite tap --duration 5 --live 127.0.0.1:0 --live-wait-s 60",
        &log,
    )?;
    let v = beamtwin_tests::live_client(port, 60, &[]);
    // #26: no advertised schema holds a type union (older viewers reject the channel).
    assert_eq!(v["type_unions"], serde_json::json!([]), "{v}");
    let status = child.wait()?;
    assert!(status.success(), "simulate --live: {status}");
    assert_eq!(v["server_info"], "beamtwin");
    for (topic, schema) in [
        (hw::log::DaqSample::TOPIC, hw::log::DaqSample::SCHEMA),
        (hw::log::DaqCommand::TOPIC, hw::log::DaqCommand::SCHEMA),
        (
            hw::log::ControllerState::TOPIC,
            hw::log::ControllerState::SCHEMA,
        ),
        (hw::log::TwinShape::TOPIC, hw::log::TwinShape::SCHEMA),
    ] {
        let c = &v["channels"][topic];
        assert_eq!(c["schemaName"], schema, "{topic}: {v}");
        assert_eq!(c["encoding"], "json", "{topic}");
        assert_eq!(c["schemaEncoding"], "jsonschema", "{topic}");
    }
    assert_eq!(
        v["channels"]["/twin/scene"]["schemaName"],
        "foxglove.SceneUpdate"
    );
    // Metric: ≥ 95 % of the run's 2500 samples, in order, from the first.
    let n = v["sample_count"].as_u64().unwrap_or(0);
    assert!(n >= 2375, "{n} of 2500 samples: {v}");
    assert_eq!(v["in_order"], true);
    assert_eq!(v["first_t_s"].as_f64(), Some(0.0));
    // The scene at the shape rate (50 Hz), each update one box per segment and the
    // accelerometer (21 boxes, over 1 kB).
    assert!(v["scene"].as_u64().unwrap_or(0) >= 200, "{v}");
    assert!(v["scene_bytes"].as_u64().unwrap_or(0) > 1000, "{v}");
    // The log is written as without a viewer.
    let back = hw::log::read_log(&log)?;
    assert_eq!(back.samples.len(), 2500);
    // Paced, the loop's timing is on record tick by tick (/loop/timing), as on a rig run.
    assert_eq!(back.timing.len(), 2500);
    // --speed paces a watched run only, and only forward.
    for (flags, says) in [
        ("--speed 2", "--live or --console"),
        ("--speed 0 --live 127.0.0.1:0", "--speed"),
        ("--speed=-1 --live 127.0.0.1:0", "--speed"),
    ] {
        let o = beamtwin_line(
            &format!("simulate --duration 1 {flags} -o"),
            &[d.join("s.mcap").to_str().expect("UTF-8")],
        )?;
        assert_exit_1(&o, says);
    }
    // A bad address names the flag.
    let x = d.join("x.mcap");
    let o = beamtwin_line(
        "simulate --duration 1 --live nonsense -o",
        &[x.to_str().expect("UTF-8")],
    )?;
    assert_exit_1(&o, "--live");
    Ok(())
}

/// `run --backend udp://… --controller apf --excite tap FLAGS --live` against the emulator,
/// watched by the client (with its parameter `sets`) to the end; the client's summary and the
/// run's log (in a folder named after `tag`, kept until the test ends).
fn rig_run_watched(
    tag: &str,
    flags: &str,
    sets: &[&str],
) -> Result<(
    serde_json::Value,
    beamtwin_tests::TmpDir,
    std::path::PathBuf,
)> {
    let d = tmp_dir(tag);
    let (mut serve, addr, _lines) = spawn_serve(&[]);
    let log = d.join("rig.mcap");
    let (mut child, port) = start_live(
        &format!(
            "run --backend udp://{addr} --controller apf --excite tap {flags} --live 127.0.0.1:0 --live-wait-s 60"
        ),
        &log,
    )?;
    let v = beamtwin_tests::live_client(port, 60, sets);
    let status = child.wait()?;
    let _ = serve.kill();
    let _ = serve.wait();
    assert!(status.success(), "run --live: {status}");
    Ok((v, d, log))
}

#[test]
fn a_foxglove_client_watches_a_rig_run_against_the_emulator() -> Result<()> {
    // `run --backend udp://… --live`: the live view is fed from the log writer thread; the
    // client still gets ≥ 95 % of the samples in order.
    let (v, _dir, _log) = rig_run_watched("live-rig", "--duration 5", &[])?;
    let n = v["sample_count"].as_u64().unwrap_or(0);
    assert!(n >= 2375, "{n} of 2500 samples: {v}");
    assert_eq!(v["in_order"], true, "{v}");
    assert_eq!(
        v["channels"]["/daq/sample"]["schemaName"],
        "beamtwin.DaqSample"
    );
    // A network DAQ knows no shape (the beam's truth stays in the emulator): no scene, and
    // neither the shape nor the scene is advertised (#26: a server advertises what it sends).
    assert_eq!(v["scene"].as_u64(), Some(0), "{v}");
    for topic in [hw::log::TwinShape::TOPIC, "/twin/scene"] {
        assert!(v["channels"].get(topic).is_none(), "{topic}: {v}");
    }
    Ok(())
}

/// (t_s, dac_v) of every command of a log.
type Commands = Vec<(f64, f64)>;

/// The D/A commands and the operator actions of a log.
fn commands_and_actions(
    log: &std::path::Path,
) -> Result<(Commands, Vec<twin::train::OperatorAction>)> {
    let back = hw::log::read_log(log)?;
    let cmds = back.commands.iter().map(|c| (c.t_s, c.dac_v)).collect();
    Ok((cmds, back.messages::<twin::train::OperatorAction>()?))
}

#[test]
fn live_parameters_change_the_law_at_a_tick_boundary_only_with_live_control() -> Result<()> {
    // The same seeded run three times: without a viewer (the reference), with a viewer that
    // sets the APF gain to 12 at 2 s and then −1 at 2.5 s under --live-control, and with the
    // same viewer without it. Runs are deterministic, so the commands equal the reference's
    // exactly until a change is applied.
    let d = tmp_dir("live-control");
    let line = "simulate --controller apf --excite tap --duration 4 --seed 5";
    let reference = d.join("ref.mcap");
    beamtwin_tests::beamtwin_ok(line, &["-o", reference.to_str().expect("UTF-8")]);
    let (ref_cmds, _) = commands_and_actions(&reference)?;
    let sets = ["2.0:gain:12", "2.5:gain:-1"];
    for control in [true, false] {
        let log = d.join(format!("live-{control}.mcap"));
        let flags = if control { " --live-control" } else { "" };
        let (mut child, port) = start_live(
            &format!("{line} --live 127.0.0.1:0 --live-wait-s 60{flags}"),
            &log,
        )?;
        let v = beamtwin_tests::live_client(port, 60, &sets);
        assert!(child.wait()?.success());
        assert!(
            v["capabilities"]
                .as_array()
                .is_some_and(|c| c.iter().any(|x| x == "parameters")),
            "{v}"
        );
        let (cmds, actions) = commands_and_actions(&log)?;
        assert_eq!(cmds.len(), ref_cmds.len());
        assert_eq!(actions.len(), 2, "{actions:?}");
        assert!(actions.iter().all(|a| a.source == "live"), "{actions:?}");
        let first_diff = cmds.iter().zip(&ref_cmds).position(|(a, b)| a.1 != b.1);
        if control {
            // The gain change: accepted, and the commands follow the reference exactly up to
            // the tick it took effect, then differ.
            assert!(actions[0].accepted, "{:?}", actions[0]);
            assert_eq!(actions[0].action, "set gain 12");
            let k = first_diff.expect("the gain change shows in the commands");
            let (t_change, t_set) = (cmds[k].0, actions[0].t_s);
            assert!(
                t_change > t_set && t_change <= t_set + 0.0061,
                "applied at {t_change} s for a set at {t_set} s"
            );
            // −1 V/V is outside the law's range: refused with the reason, not applied.
            assert!(!actions[1].accepted, "{:?}", actions[1]);
            assert!(
                actions[1].detail.contains("gain_v_per_v"),
                "{:?}",
                actions[1]
            );
        } else {
            assert!(actions.iter().all(|a| !a.accepted), "{actions:?}");
            assert!(
                actions[0].detail.contains("--live-control"),
                "{:?}",
                actions[0]
            );
            assert_eq!(first_diff, None, "nothing applied without --live-control");
        }
    }
    Ok(())
}

#[test]
fn on_a_rig_run_a_live_e_stop_holds_0_v_from_the_next_tick_and_arming_is_refused_while_latched(
) -> Result<()> {
    // `run --backend udp://… --live --live-control` against the emulator: the APF law drives
    // the tapped beam; the viewer e-stops at 1 s and tries to arm at 1.5 s.
    let (v, _dir, log) = rig_run_watched(
        "live-estop",
        "--duration 3 --live-control",
        &["1.0:estop:true", "1.5:armed:true"],
    )?;
    let values = v["parameter_values"].to_string();
    assert!(values.contains("estop") && values.contains("armed"), "{v}");
    let (cmds, actions) = commands_and_actions(&log)?;
    assert_eq!(actions.len(), 2, "{actions:?}");
    assert!(actions[0].accepted, "{:?}", actions[0]);
    assert_eq!(actions[0].action, "set estop true");
    assert!(!actions[1].accepted, "{:?}", actions[1]);
    assert!(
        actions[1].detail.contains("e-stop latched"),
        "{:?}",
        actions[1]
    );
    // Before the e-stop the law drove the beam; from the tick that took it on, every command
    // is exactly 0 V. The set's time is the writer thread's latest tick, which trails the loop
    // by a tick or so (more on a loaded machine): allow 50 ms.
    let t_stop = actions[0].t_s;
    assert!(cmds.iter().any(|(t, v)| *t < t_stop && v.abs() > 1e-3));
    let last_driven = cmds.iter().rposition(|(_, v)| *v != 0.0).expect("driven");
    let t_off = cmds.get(last_driven + 1).expect("0 V after the e-stop").0;
    assert!(
        t_off >= t_stop && t_off <= t_stop + 0.05,
        "0 V from {t_off} s for an e-stop at {t_stop} s"
    );
    Ok(())
}

/// #24 item 1: the live port follows the UDP link's rule. Off loopback it listens only with
/// --live-remote, and steering from there needs a key; the cases that are refused, each with
/// the flag to give.
#[test]
fn the_live_port_off_loopback_needs_an_opt_in_and_control_there_needs_a_key() -> Result<()> {
    let d = tmp_dir("live-reach");
    let log = d.join("x.mcap");
    let log = log.to_str().expect("UTF-8");
    let sim = format!("simulate --controller apf --excite tap --duration 1 -o {log}");
    for (line, needle) in [
        (format!("{sim} --live 0.0.0.0:0"), "--live-remote"),
        (
            format!("{sim} --live 0.0.0.0:0 --live-control"),
            "--live-remote",
        ),
        (
            format!("{sim} --live 0.0.0.0:0 --live-remote --live-control"),
            "--live-key-file",
        ),
        (
            "serve --listen 127.0.0.1:0 --sessions 1 --live 0.0.0.0:0".into(),
            "--live-remote",
        ),
        (
            format!("{sim} --live-wait-s 1e300 --live 127.0.0.1:0"),
            "--live-wait-s",
        ),
        (format!("{sim} --speed 1e-22 --live 127.0.0.1:0"), "--speed"),
    ] {
        let o = beamtwin_line(&line, &[])?;
        assert!(
            !o.status.success() && !beamtwin_tests::stderr(&o).contains("panicked"),
            "{line}: {}",
            beamtwin_tests::stderr(&o)
        );
        assert!(
            beamtwin_tests::stderr(&o).contains(needle),
            "{line}: {}",
            beamtwin_tests::stderr(&o)
        );
    }
    Ok(())
}

/// #24 item 1: a viewer off loopback steers only after it presents the key's live token; what it
/// tried before is refused and on record, a wrong token is refused, the token itself is never
/// logged, and the terminal says the port is reachable from the network.
#[test]
fn off_loopback_only_a_viewer_with_the_live_token_steers() -> Result<()> {
    let d = tmp_dir("live-token");
    let key = d.join("rig.key");
    beamtwin_tests::beamtwin_ok("keygen -o", &[key.to_str().expect("UTF-8")]);
    let token = String::from_utf8(
        beamtwin_tests::beamtwin_ok("keygen --live-token", &[key.to_str().expect("UTF-8")]).stdout,
    )?
    .trim()
    .to_string();
    assert_eq!(token.len(), 32, "{token}");
    let log = d.join("remote.mcap");
    let (mut child, port, said) = start_live_said(
        "simulate --controller apf --excite tap --duration 4 --seed 5 --live 0.0.0.0:0 --live-remote --live-control --live-wait-s 60",
        &log,
        &["--live-key-file", key.to_str().expect("UTF-8")],
    )?;
    assert!(said.contains("reachable from the network"), "{said}");
    let wrong = format!("1.2:token:s={}", "0".repeat(32));
    // The right token under a mistyped name: refused, and never on record.
    let typo = format!("1.3:Token:s={token}");
    let right = format!("1.4:token:s={token}");
    let sets = [
        "1.0:gain:12",
        "1.1:estop:true",
        wrong.as_str(),
        typo.as_str(),
        right.as_str(),
        "2.0:gain:9",
    ];
    let v = beamtwin_tests::live_client(port, 60, &sets);
    assert!(child.wait()?.success(), "{v}");
    let (_, actions) = commands_and_actions(&log)?;
    let shown: Vec<(String, bool)> = actions
        .iter()
        .map(|a| (a.action.clone(), a.accepted))
        .collect();
    assert_eq!(
        shown,
        [
            ("set gain".to_string(), false),
            ("set estop".to_string(), false),
            ("present token".to_string(), false),
            ("present token".to_string(), false),
            ("present token".to_string(), true),
            ("set gain 9".to_string(), true),
        ],
        "{actions:?}"
    );
    assert!(actions[0].detail.contains("live token"), "{:?}", actions[0]);
    let text = std::fs::read(&log)?;
    assert!(
        !text.windows(token.len()).any(|w| w == token.as_bytes()),
        "the token is in the log"
    );
    Ok(())
}

/// #24 item 1: a viewer flooding refused sets with 30 kB names full of control characters does
/// not grow the log with them: at most ten refusals a second go on record, the rest as one
/// count, each bounded and with its control characters escaped.
#[test]
fn a_flood_of_refused_sets_is_bounded_on_record() -> Result<()> {
    let d = tmp_dir("live-flood");
    let log = d.join("flood.mcap");
    let (mut child, port) = start_live(
        "simulate --controller apf --excite tap --duration 3 --live 127.0.0.1:0 --live-control --live-wait-s 60",
        &log,
    )?;
    let v = beamtwin_tests::live_client(port, 60, &["1.0:FLOOD:300"]);
    assert!(child.wait()?.success(), "{v}");
    let (_, actions) = commands_and_actions(&log)?;
    assert!(!actions.is_empty());
    assert!(actions.len() <= 12, "{} actions on record", actions.len());
    for a in &actions {
        assert!(!a.accepted);
        assert!(a.action.chars().count() <= 300, "{}", a.action.len());
        assert!(a.detail.chars().count() <= 300, "{}", a.detail.len());
        assert!(!a.action.chars().any(char::is_control), "{:?}", a.action);
    }
    let counted: u64 = actions
        .iter()
        .filter_map(|a| a.detail.split(" more changes").next()?.parse::<u64>().ok())
        .sum();
    let one_by_one = actions
        .iter()
        .filter(|a| a.action.starts_with("set "))
        .count() as u64;
    assert_eq!(one_by_one + counted, 300, "{actions:?}");
    assert!(std::fs::metadata(&log)?.len() < 4_000_000);
    Ok(())
}

/// #26: parameters stay in step — a viewer subscribed to `gain` hears the change another viewer
/// makes, pushed (not only in the answer to the one who set it), and getParameters of one name
/// returns that one.
#[test]
fn a_change_by_one_viewer_is_pushed_to_another_and_get_returns_what_was_asked() -> Result<()> {
    let d = tmp_dir("live-push");
    let log = d.join("push.mcap");
    let (mut child, port) = start_live(
        "simulate --controller apf --excite tap --duration 3 --live 127.0.0.1:0 --live-control --live-wait-s 60",
        &log,
    )?;
    let watcher = std::thread::spawn(move || {
        beamtwin_tests::live_client(port, 60, &["0:SUBSCRIBE:s=gain,estop", "0.5:GET:s=gain"])
    });
    let setter = beamtwin_tests::live_client(port, 60, &["1.5:gain:9"]);
    let watcher = watcher.join().expect("the watcher");
    assert!(child.wait()?.success(), "{setter}");
    let asked = &watcher["parameter_values"];
    assert_eq!(asked.as_array().map(Vec::len), Some(1), "{watcher}");
    let got: Vec<&str> = asked[0]
        .as_array()
        .expect("parameters")
        .iter()
        .filter_map(|p| p["name"].as_str())
        .collect();
    assert_eq!(got, ["gain"], "{watcher}");
    let pushed = watcher["pushed"].to_string();
    let (_, actions) = commands_and_actions(&log)?;
    assert!(
        pushed.contains("\"gain\"") && pushed.contains("9"),
        "pushed {pushed}; actions {actions:?}; the setter's answers {}",
        setter["parameter_values"]
    );
    assert!(
        !pushed.contains("\"q\""),
        "only what it subscribed to: {pushed}"
    );
    Ok(())
}
