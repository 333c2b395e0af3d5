//! `simulate --live` end to end (#15): a Foxglove WebSocket client written without Foxglove's
//! code (`tests/python/live_client.py`, the `websockets` package) connects, gets the server
//! info and the channel advertisements (the log's topics and schema names), subscribes, and
//! decodes the samples of a 5 s run in order, and the 3D scene.

use std::io::{BufRead, BufReader};
use std::process::Stdio;

use anyhow::Result;
use beamtwin_tests::{beamtwin, beamtwin_command, stderr, tmp_dir};
use hw::log::Message;

#[test]
fn a_foxglove_client_receives_the_samples_of_a_live_run_in_order_and_the_scene() -> Result<()> {
    let d = tmp_dir("live");
    let log = d.join("live.mcap");
    let mut child = beamtwin_command(
        "simulate --controller apf --excite tap --duration 5 --live 127.0.0.1:0 --live-wait-s 60 -o",
        &[log.to_str().expect("UTF-8")],
    )?
    .stdout(Stdio::null())
    .stderr(Stdio::piped())
    .spawn()?;
    let mut err = BufReader::new(child.stderr.take().expect("stderr"));
    let mut line = String::new();
    err.read_line(&mut line)?;
    let port: u16 = line
        .split("ws://127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no live address in `{line}`"));
    let client = std::process::Command::new("python3")
        .args(["python/live_client.py", &port.to_string(), "60"])
        .output()?;
    let status = child.wait()?;
    assert!(status.success(), "simulate --live: {status}");
    assert!(
        client.status.success(),
        "client: {}",
        String::from_utf8_lossy(&client.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&client.stdout)?;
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
    // A bad address names the flag.
    let o = beamtwin(&[
        "simulate",
        "--duration",
        "1",
        "--live",
        "nonsense",
        "-o",
        d.join("x.mcap").to_str().expect("UTF-8"),
    ])?;
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--live"), "{}", stderr(&o));
    Ok(())
}
