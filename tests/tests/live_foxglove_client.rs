//! The live view checked with Foxglove's own client library (#26): `@foxglove/ws-protocol`'s
//! `FoxgloveClient` offering `foxglove.sdk.v1` (`tests/node/live_client.cjs`, no code from this
//! repository; its packages pinned in `tests/node/package-lock.json`, installed by `tests/run`).
//! It subscribes to every advertised channel and checks every message against its channel's
//! advertised schema; these tests compare what it received with the run's own log.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use anyhow::Result;
use beamtwin_tests::{beamtwin_command, in_tmux, live_port_in, node_client, tmp_dir, KillOnDrop};
use hw::log::Message;
use serde_json::{json, Value};

/// Start `beamtwin LINE -o LOG` (stderr drained); the child and its live port. The client's
/// packages are installed first: the run waits for its viewer only so long.
fn start_live(line: &str, log: &Path) -> Result<(KillOnDrop, u16)> {
    beamtwin_tests::node_modules();
    let mut child = beamtwin_command(line, &["-o", log.to_str().expect("UTF-8")])?
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map(KillOnDrop::new)?;
    let mut err = BufReader::new(child.stderr.take().expect("stderr"));
    let mut said = String::new();
    let port = loop {
        let mut l = String::new();
        if err.read_line(&mut l)? == 0 {
            anyhow::bail!("no live address on stderr: {said}");
        }
        said += &l;
        if let Some(p) = beamtwin_tests::live_port_of(&l) {
            break p;
        }
    };
    std::thread::spawn(move || for _ in err.lines() {});
    Ok((child, port))
}

/// The `t_s` of every message the client received on `topic`.
fn times(v: &Value, topic: &str) -> Vec<f64> {
    v["topics"][topic]["t_s"]
        .as_array()
        .unwrap_or_else(|| panic!("nothing on {topic}: {}", short(v)))
        .iter()
        .map(|t| t.as_f64().expect("a number"))
        .collect()
}

/// `got` and `want` the same times (to the nanosecond: a log keeps its times in ns); the
/// failure names the first that differs.
#[track_caller]
fn same_times(got: &[f64], want: &[f64], what: &str) {
    let first_diff = got.iter().zip(want).position(|(a, b)| (a - b).abs() > 1e-9);
    let ends = |t: &[f64]| format!("{:?} to {:?}", t.first(), t.last());
    assert!(
        got.len() == want.len() && first_diff.is_none(),
        "{what}: {} messages ({}), the log {} ({}); first differing: {first_diff:?}",
        got.len(),
        ends(got),
        want.len(),
        ends(want)
    );
}

/// The summary without its long lists, for messages.
fn short(v: &Value) -> String {
    let mut v = v.clone();
    if let Some(t) = v["topics"].as_object_mut() {
        for s in t.values_mut() {
            s["t_s"] = json!("…");
        }
    }
    v["kept"] = json!("…");
    v.to_string()
}

/// What every summary must say: the subprotocol it offered was taken, no error, every message
/// on every channel valid against its advertised schema, every advertised channel but `except`
/// streamed, in order, and the server closed with a close frame.
#[track_caller]
fn clean(v: &Value, except: &[&str]) {
    let s = short(v);
    assert_eq!(v["protocol"], "foxglove.sdk.v1", "{s}");
    assert_eq!(v["errors"], json!([]), "{s}");
    assert_eq!(v["close"]["was_clean"], true, "no close frame: {s}");
    let channels = v["channels"].as_object().expect("channels");
    assert!(channels.len() >= 5, "{s}");
    for topic in channels.keys() {
        if except.contains(&topic.as_str()) {
            continue;
        }
        let t = &v["topics"][topic];
        assert!(
            t["count"].as_u64().unwrap_or(0) > 0,
            "{topic} advertised, never sent: {s}"
        );
        assert_eq!(t["invalid"], 0, "{topic}: {}", t["first_error"]);
        assert_eq!(t["in_order"], true, "{topic}: {s}");
    }
}

#[test]
fn the_official_client_receives_a_5_s_run_whole_every_message_valid_against_its_schema(
) -> Result<()> {
    let d = tmp_dir("fox-whole");
    let log = d.join("live.mcap");
    let (mut child, port) = start_live(
        "simulate --controller apf --excite tap --duration 5 --live 127.0.0.1:0 --live-wait-s 60",
        &log,
    )?;
    // The library's own default subprotocol (`foxglove.websocket.v1`) is refused by the SDK's
    // server (HTTP 400): a viewer must offer `foxglove.sdk.v1`.
    let refused = node_client(&json!({"port": port, "subprotocol": "default", "timeout_s": 20}));
    assert_eq!(refused["protocol"], Value::Null, "{refused}");
    assert!(refused["errors"].to_string().contains("400"), "{refused}");
    let v = node_client(&json!({"port": port, "timeout_s": 60, "keep": ["/daq/sample"]}));
    assert!(child.wait()?.success());
    // No operator acted: /operator/action is advertised (for one) and quiet.
    clean(&v, &[twin::train::OperatorAction::TOPIC]);
    assert_eq!(v["server_info"]["name"], "beamtwin");
    // Every message of the log, on every channel, as the log has it: 2500 samples, commands,
    // law states and timings, 250 shapes, and as many scenes (21 boxes each: 20 segments and
    // the accelerometer; every field one of Foxglove's own foxglove.SceneUpdate schema).
    let back = hw::log::read_log(&log)?;
    assert_eq!(back.samples.len(), 2500);
    for (topic, want) in [
        (
            hw::log::DaqSample::TOPIC,
            back.samples.iter().map(|m| m.t_s).collect::<Vec<f64>>(),
        ),
        (
            hw::log::DaqCommand::TOPIC,
            back.commands.iter().map(|m| m.t_s).collect(),
        ),
        (
            hw::log::ControllerState::TOPIC,
            back.controller.iter().map(|m| m.t_s).collect(),
        ),
        (
            hw::log::LoopTiming::TOPIC,
            back.timing.iter().map(|m| m.t_s).collect(),
        ),
        (
            hw::log::TwinShape::TOPIC,
            back.shapes.iter().map(|m| m.t_s).collect(),
        ),
    ] {
        same_times(&times(&v, topic), &want, topic);
    }
    assert_eq!(back.shapes.len(), 250);
    let shapes: Vec<f64> = back.shapes.iter().map(|m| m.t_s).collect();
    same_times(&times(&v, "/twin/scene"), &shapes, "/twin/scene");
    assert_eq!(
        v["channels"]["/twin/scene"]["schemaName"],
        "foxglove.SceneUpdate"
    );
    assert_eq!(v["scene"]["cubes_min"], 21, "{}", v["scene"]);
    assert_eq!(v["scene"]["cubes_max"], 21, "{}", v["scene"]);
    assert_eq!(v["scene"]["fields_not_in_foxglove_schema"], json!([]));
    // The samples' values too, to the last bit or two (serde_json's default float parser, which
    // reads the log and this summary, may round the last bit either way).
    let streamed: Vec<hw::log::DaqSample> =
        serde_json::from_value(v["kept"][hw::log::DaqSample::TOPIC].clone())?;
    let values = |m: &hw::log::DaqSample| {
        [
            m.accel_v,
            m.pzt_sensor_v,
            m.tip_accel_mps2.unwrap_or(f64::NAN),
            m.tip_deflection_m.unwrap_or(f64::NAN),
        ]
    };
    let near = |a: f64, b: f64| (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs());
    for (i, (a, b)) in streamed.iter().zip(&back.samples).enumerate() {
        let (a, b) = (values(a), values(b));
        assert!(
            a.iter().zip(&b).all(|(x, y)| near(*x, *y)),
            "sample {i}: streamed {a:?}, logged {b:?}"
        );
    }
    Ok(())
}

#[test]
fn live_wait_s_starts_the_run_once_the_viewers_subscriptions_settle() -> Result<()> {
    // A viewer that subscribes to /daq/sample first and to its other channels 300 ms later
    // (as panels load) gets every channel from the run's first tick.
    let d = tmp_dir("fox-settle");
    let log = d.join("settle.mcap");
    let (mut child, port) = start_live(
        "simulate --controller apf --excite tap --duration 2 --live 127.0.0.1:0 --live-wait-s 60",
        &log,
    )?;
    let v = node_client(&json!({"port": port, "timeout_s": 60, "stagger_ms": 300}));
    assert!(child.wait()?.success());
    clean(&v, &[twin::train::OperatorAction::TOPIC]);
    for topic in [
        hw::log::DaqSample::TOPIC,
        hw::log::DaqCommand::TOPIC,
        hw::log::ControllerState::TOPIC,
        hw::log::LoopTiming::TOPIC,
        hw::log::TwinShape::TOPIC,
        "/twin/scene",
    ] {
        assert_eq!(
            v["topics"][topic]["first_t_s"],
            0.0,
            "{topic}: {}",
            short(&v)
        );
    }
    assert_eq!(times(&v, hw::log::ControllerState::TOPIC).len(), 1000);
    // --help says which rule it waits by.
    let help = beamtwin_tests::beamtwin_ok("simulate --help", &[]);
    let help = String::from_utf8_lossy(&help.stdout)
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    assert!(
        help.contains("subscriptions settle") && help.contains("0.5 s without a new one"),
        "{help}"
    );
    Ok(())
}

/// The values a summary holds for parameter `name`, pushed (no request id) or answered.
fn values_of(list: &Value, name: &str) -> Vec<f64> {
    list.as_array()
        .expect("a list")
        .iter()
        .flat_map(|m| m["parameters"].as_array().cloned().unwrap_or_default())
        .filter(|p| p["name"] == name)
        .filter_map(|p| p["value"].as_f64())
        .collect()
}

#[test]
fn two_official_clients_and_the_console_see_each_others_gain_changes_pushed() -> Result<()> {
    // `simulate --console --live --live-control` in a real terminal: viewer A sets the gain to 9
    // at 1 s, viewer B to 7 at 2 s, then the console's `+` makes it 8.75; both viewers
    // subscribed to `gain` and hear all three pushed, the console shows the viewers' changes,
    // and getParameters of one name answers that one.
    let d = tmp_dir("fox-params");
    let (log, err) = (d.join("params.mcap"), d.join("stderr.txt"));
    beamtwin_tests::node_modules();
    let tmux = in_tmux(
        "fox-params",
        "simulate --controller apf --excite tap --duration 8 --console --live 127.0.0.1:0 --live-control --live-wait-s 60",
        &log,
        &err,
    )?;
    let port = live_port_in(&err);
    let viewer = |ops: Value| {
        std::thread::spawn(move || node_client(&json!({"port": port, "timeout_s": 90, "ops": ops})))
    };
    let a = viewer(json!([
        {"at_s": 0.0, "op": "subscribe_params", "names": ["gain"]},
        {"at_s": 0.2, "op": "get", "names": ["gain"]},
        {"at_s": 1.0, "op": "set", "name": "gain", "value": 9.0}
    ]));
    let b = viewer(json!([
        {"at_s": 0.0, "op": "subscribe_params", "names": ["gain"]},
        {"at_s": 2.0, "op": "set", "name": "gain", "value": 7.0}
    ]));
    let s = tmux.wait_for("live > set gain 9", Duration::from_secs(40));
    assert!(s.contains("live > set gain 9"), "{s}");
    let s = tmux.wait_for("live > set gain 7", Duration::from_secs(20));
    assert!(s.contains("live > set gain 7"), "{s}");
    tmux.keys("+");
    let s = tmux.wait_for("console > set gain 8.75", Duration::from_secs(10));
    assert!(s.contains("console > set gain 8.75"), "{s}");
    let s = tmux.wait_for("BEAMTWIN-EXIT=", Duration::from_secs(30));
    assert!(s.contains("BEAMTWIN-EXIT=0"), "{s}");
    let (a, b) = (a.join().expect("viewer A"), b.join().expect("viewer B"));
    for v in [&a, &b] {
        clean(v, &[]);
        assert_eq!(
            values_of(&v["pushed"], "gain"),
            [9.0, 7.0, 8.75],
            "{}",
            short(v)
        );
        // Only what it subscribed to is pushed.
        for m in v["pushed"].as_array().expect("pushed") {
            let names: Vec<&str> = m["parameters"]
                .as_array()
                .expect("parameters")
                .iter()
                .filter_map(|p| p["name"].as_str())
                .collect();
            assert_eq!(names, ["gain"], "{}", short(v));
        }
    }
    // A's getParameters of `gain`: one answer, one parameter, the law's starting gain.
    let got = a["parameter_values"]
        .as_array()
        .expect("answers")
        .iter()
        .find(|m| m["id"] == "get")
        .expect("the answer to getParameters");
    assert_eq!(got["parameters"].as_array().map(Vec::len), Some(1), "{got}");
    assert_eq!(got["parameters"][0]["name"], "gain", "{got}");
    // On record in that order, from both sources.
    let actions = hw::log::read_log(&log)?.messages::<twin::train::OperatorAction>()?;
    let said: Vec<(&str, &str)> = actions
        .iter()
        .map(|a| (a.action.as_str(), a.source.as_str()))
        .collect();
    assert_eq!(
        said,
        [
            ("set gain 9", "live"),
            ("set gain 7", "live"),
            ("set gain 8.75", "console")
        ]
    );
    Ok(())
}

#[test]
fn train_live_streams_the_trainees_actions_the_events_and_the_score_as_logged() -> Result<()> {
    let d = tmp_dir("fox-train");
    let (log, err, ready) = (
        d.join("session.mcap"),
        d.join("stderr.txt"),
        d.join("ready"),
    );
    beamtwin_tests::node_modules();
    let tmux = in_tmux(
        "fox-train",
        "train --scenario tune_apf --no-debrief --live 127.0.0.1:0",
        &log,
        &err,
    )?;
    let help = tmux.wait_for("Help (h to close)", Duration::from_secs(30));
    assert!(help.contains("Tune APF"), "{help}");
    let port = live_port_in(&err);
    let keep = [
        twin::train::OperatorAction::TOPIC,
        twin::train::ScenarioEvent::TOPIC,
        twin::train::ScoreState::TOPIC,
    ];
    let ready_file = ready.to_str().expect("UTF-8").to_string();
    let viewer = std::thread::spawn(move || {
        node_client(&json!({"port": port, "timeout_s": 90, "keep": keep, "ready_file": ready_file}))
    });
    // The clock starts once the instructor's viewer has subscribed to every channel.
    beamtwin_tests::wait_for_file(
        &ready,
        Duration::from_secs(30),
        "the viewer never subscribed",
    );
    tmux.keys("x");
    let s = tmux.wait_for("law: apf", Duration::from_secs(10));
    assert!(s.contains("ARMED"), "{s}");
    std::thread::sleep(Duration::from_millis(800));
    tmux.keys("+"); // the trainee raises the gain
    std::thread::sleep(Duration::from_millis(400));
    tmux.keys("t"); // and taps the beam
    std::thread::sleep(Duration::from_millis(1200));
    tmux.keys("q");
    let s = tmux.wait_for("BEAMTWIN-EXIT=", Duration::from_secs(20));
    assert!(s.contains("BEAMTWIN-EXIT=0"), "{s}");
    let v = viewer.join().expect("the viewer");
    clean(&v, &[]);
    // What the instructor saw is what the log holds: every action, event and score, in order.
    let back = hw::log::read_log(&log)?;
    let actions = back.messages::<twin::train::OperatorAction>()?;
    let events = back.messages::<twin::train::ScenarioEvent>()?;
    let scores = back.messages::<twin::train::ScoreState>()?;
    let streamed = |topic: &str| v["kept"][topic].clone();
    assert_eq!(
        serde_json::from_value::<Vec<twin::train::OperatorAction>>(streamed(keep[0]))?,
        actions
    );
    assert_eq!(
        serde_json::from_value::<Vec<twin::train::ScenarioEvent>>(streamed(keep[1]))?,
        events
    );
    assert_eq!(
        serde_json::from_value::<Vec<twin::train::ScoreState>>(streamed(keep[2]))?,
        scores
    );
    assert!(actions.len() >= 2, "{actions:?}");
    assert!(
        actions.iter().any(|a| a.action.starts_with("set gain"))
            && actions.iter().any(|a| a.action.starts_with("tap")),
        "{actions:?}"
    );
    let kinds: Vec<&str> = events.iter().map(|e| e.kind.as_str()).collect();
    assert_eq!(kinds.first(), Some(&"start"), "{kinds:?}");
    assert_eq!(kinds.last(), Some(&"end"), "{kinds:?}");
    assert!(scores.len() >= 15, "{} scores", scores.len());
    // And the session's ticks whole.
    assert_eq!(
        times(&v, hw::log::DaqSample::TOPIC).len(),
        back.samples.len()
    );
    Ok(())
}

#[test]
fn serve_live_sends_what_it_advertises_from_sample_0_and_closes_with_a_close_frame() -> Result<()> {
    let d = tmp_dir("fox-serve");
    let (log, ready) = (d.join("rig.mcap"), d.join("ready"));
    beamtwin_tests::node_modules();
    let (mut serve, addr, live_port, _lines) =
        beamtwin_tests::spawn_serve_live(&["--sessions", "1", "--live", "127.0.0.1:0"]);
    let port = live_port.expect("serve --live prints its address");
    let ready_file = ready.to_str().expect("UTF-8").to_string();
    let viewer = std::thread::spawn(move || {
        node_client(
            &json!({"port": port, "timeout_s": 60, "keep": ["/loop/timing"], "ready_file": ready_file}),
        )
    });
    beamtwin_tests::wait_for_file(
        &ready,
        Duration::from_secs(30),
        "the viewer never subscribed",
    );
    beamtwin_tests::beamtwin_ok(
        &format!("run --backend udp://{addr} --controller apf --excite tap --duration 2"),
        &["-o", log.to_str().expect("UTF-8")],
    );
    assert!(serve.wait()?.success());
    let v = viewer.join().expect("the viewer");
    // Every channel it advertises carries data (no /operator/action: nobody steers the
    // emulator), valid; the close frame came.
    clean(&v, &[]);
    assert!(
        v["channels"]
            .get(twin::train::OperatorAction::TOPIC)
            .is_none(),
        "{}",
        short(&v)
    );
    // Every sample the emulator sent its client and the client took, from sample 0 to the
    // last, one a tick: as many as the client's link counted received (on a loaded machine
    // the client may run a tick on a held sample, when one comes late; its log counts that
    // tick, the link and the emulator do not).
    let back = hw::log::read_log(&log)?;
    let link = &back.metadata["beamtwin.backend"];
    let count = |k: &str| -> usize { link[k].parse().unwrap_or_else(|_| panic!("{k}: {link:?}")) };
    let received = count("received");
    assert_eq!(count("lost"), 0, "{link:?}");
    assert_eq!(back.samples.len(), 1000);
    assert_eq!(
        received + count("stale_holds") + count("stale_zeros"),
        1000,
        "{link:?}"
    );
    let want: Vec<f64> = (0..received).map(|k| k as f64 * 0.002).collect();
    for topic in [
        hw::log::DaqSample::TOPIC,
        hw::log::DaqCommand::TOPIC,
        hw::log::ControllerState::TOPIC,
        hw::log::LoopTiming::TOPIC,
    ] {
        same_times(&times(&v, topic), &want, topic);
    }
    // The emulator's own timing: each sample answered (sample out → command in), in
    // microseconds. How fast is the benchmark's business (`beamtwin bench`), not a test's: a
    // loaded CI machine answered 88 % within the period. The median well under a second only
    // catches a unit slip (nanoseconds or seconds written as microseconds).
    let timing: Vec<hw::log::LoopTiming> =
        serde_json::from_value(v["kept"][hw::log::LoopTiming::TOPIC].clone())?;
    assert!(!timing.is_empty());
    assert!(timing
        .iter()
        .all(|t| t.latency_us > 0.0 && t.latency_us.is_finite() && t.jitter_us >= 0.0));
    let mut latency: Vec<f64> = timing.iter().map(|t| t.latency_us).collect();
    latency.sort_by(f64::total_cmp);
    let median_us = latency[latency.len() / 2];
    assert!(
        (1.0..1.0e6).contains(&median_us),
        "median latency {median_us} us"
    );
    Ok(())
}
