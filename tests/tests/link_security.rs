//! The authenticated network-DAQ link (protocol v2, `hw/PROTOCOL.md`), end to end: `keygen`,
//! `serve` and `run` with a rig key; a wrong or missing key refused with a reason; no keyless
//! link beyond loopback; a second sender and replayed or forged frames change nothing and are
//! counted; a version-1 peer is named as such.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::net::UdpSocket;
use std::time::Duration;

use anyhow::Result;
use beamtwin_tests::{
    assert_exit_1, beamtwin, beamtwin_json, beamtwin_line, run_refused, spawn_serve, stderr,
    tmp_dir, RawClient,
};
use hw::protocol::{ClientHandshake, Frame, Key};

fn keygen(dir: &std::path::Path, name: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    let o = beamtwin_line("keygen -o", &[p.to_str().unwrap()]).unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    p
}

/// The session-end line `serve` printed.
fn session_end(lines: &std::sync::mpsc::Receiver<String>) -> String {
    // The child has exited, but its last lines may still be on their way through the reader
    // thread: wait for them (the channel closes at the end of its stderr).
    let mut said = Vec::new();
    while let Ok(l) = lines.recv_timeout(Duration::from_secs(5)) {
        let end = l.contains("session end");
        said.push(l);
        if end {
            break;
        }
    }
    session_end_in(&said)
}

/// The session-end line among `said`.
fn session_end_in(said: &[String]) -> String {
    said.iter()
        .find(|l| l.contains("session end"))
        .cloned()
        .unwrap_or_else(|| panic!("no session end in {said:?}"))
}

/// The count before `what` in a session-end line ("… 3 replayed …" → 3).
fn count(line: &str, what: &str) -> u64 {
    let before = line.split(what).next().unwrap();
    before.split_whitespace().last().unwrap().parse().unwrap()
}

#[test]
fn with_a_key_the_loop_closes_and_a_wrong_or_missing_key_is_refused_with_its_reason() -> Result<()>
{
    let d = tmp_dir("link-keys");
    let a = keygen(&d, "a.key");
    let b = keygen(&d, "b.key");
    // Never over an existing key.
    let again = beamtwin_line("keygen -o", &[a.to_str().unwrap()])?;
    assert_exit_1(&again, "a.key");
    let (mut child, addr, lines) =
        spawn_serve(&["--sessions", "1", "--key-file", a.to_str().unwrap()]);
    let backend = format!("udp://{addr}");
    let log = d.join("run.mcap");
    let l = log.to_str().unwrap();
    for (extra, says) in [
        (
            &["--key-file", b.to_str().unwrap()][..],
            "is not this device's",
        ),
        (&[][..], "has no key and this device requires one"),
    ] {
        let e = run_refused(&backend, extra);
        assert!(e.contains(says), "{e}");
    }
    let v = beamtwin_json(
        "run --controller apf --excite tap --duration 1 --json",
        &[
            "--backend",
            &backend,
            "-o",
            l,
            "--key-file",
            a.to_str().unwrap(),
        ],
    );
    assert_eq!(v["ticks"], 500);
    assert_eq!(v["link"]["bad_tags"], 0);
    child.wait()?;
    let said = beamtwin_tests::lines_after_exit(&lines);
    assert_eq!(
        said.iter().filter(|l| l.contains("refused:")).count(),
        2,
        "the two bad sessions were refused: {said:?}"
    );
    Ok(())
}

#[test]
fn without_a_key_nothing_listens_or_connects_beyond_loopback_unless_insecure() -> Result<()> {
    let o = beamtwin(&["serve", "--listen", "0.0.0.0:0", "--sessions", "0"])?;
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("not a loopback address")
            && e.contains("--key-file")
            && e.contains("--insecure"),
        "{e}"
    );
    let o = beamtwin(&[
        "serve",
        "--listen",
        "0.0.0.0:0",
        "--sessions",
        "0",
        "--insecure",
    ])?;
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("listening on 0.0.0.0"),
        "{}",
        stderr(&o)
    );
    // 192.0.2.0/24 is TEST-NET-1: refused before a datagram is sent.
    let e = run_refused("udp://192.0.2.1:47800", &[]);
    assert!(e.contains("not a loopback address"), "{e}");
    Ok(())
}

#[test]
fn a_second_sender_and_replayed_or_forged_frames_change_nothing_and_are_counted() -> Result<()> {
    let d = tmp_dir("link-hostile");
    let kf = keygen(&d, "rig.key");
    let key = Key::load(&kf)?;
    let (mut child, addr, lines) =
        spawn_serve(&["--sessions", "1", "--key-file", kf.to_str().unwrap()]);
    let mut c = RawClient::connect(&addr, &key, "excite=tap:0.01")?;
    let attacker = UdpSocket::bind("127.0.0.1:0")?;
    attacker.connect(&addr)?;
    attacker.set_read_timeout(Some(Duration::from_secs(2)))?;
    let mut samples = 0u32;
    let mut max_amp_v = 0f32;
    let mut foreign_sent = 0;
    let mut busy = String::new();
    while samples < 400 {
        let Some(Frame::Sample { seq, values, .. }) = c.recv()? else {
            continue;
        };
        samples += 1;
        max_amp_v = max_amp_v.max(values[4].abs());
        c.send(&Frame::Command { seq, dac_v: 0.0 })?;
        match samples {
            50 => {
                // A second client with the right key asks for the device: refused, "busy".
                let (_, hello) = ClientHandshake::start(&key, 99, 0, "")?;
                attacker.send(&hello)?;
                let mut buf = [0u8; 2048];
                loop {
                    let n = attacker.recv(&mut buf)?;
                    if let Some(r) = ClientHandshake::refusal(&buf[..n]) {
                        busy = r;
                        break;
                    }
                }
                // The client's captured commands and a STOP of this session, from elsewhere.
                let captured = c.sent.last().unwrap().clone();
                attacker.send(&captured)?;
                let stop = hw::protocol::seal(
                    &Frame::Stop { reason: 0 },
                    c.link.session(),
                    1_000_000,
                    &Key::NONE,
                );
                attacker.send(&stop)?;
                attacker.send(b"garbage")?;
                foreign_sent += 3;
            }
            100 => {
                // Replays from the client's own address: old commands and an old HELLO-era frame.
                for back in [2, 5, 9] {
                    let old = c.sent[c.sent.len() - back].clone();
                    c.sock.send(&old)?;
                }
                // Forgeries: 5 V (260 V on the patches) and a STOP, with a bad tag.
                for f in [
                    Frame::Command { seq, dac_v: 5.0 },
                    Frame::Stop { reason: 0 },
                ] {
                    let mut b = c.link.clone().seal(&f);
                    let last = b.len() - 1;
                    b[last] ^= 1;
                    c.sock.send(&b)?;
                }
            }
            _ => {}
        }
    }
    c.send(&Frame::Stop { reason: 0 })?;
    assert!(child.wait()?.success());
    let end = session_end(&lines);
    assert!(busy.contains("busy"), "{busy}");
    assert_eq!(count(&end, "replayed"), 3, "{end}");
    assert_eq!(count(&end, "bad tags"), 2, "{end}");
    assert_eq!(count(&end, "foreign"), foreign_sent, "{end}");
    assert_eq!(count(&end, "HELLOs refused"), 1, "{end}");
    // The session outlived all of it (400 samples) and the patches never saw a volt.
    assert_eq!(max_amp_v, 0.0, "a forged or foreign command was applied");
    // Every genuine command was applied, or dropped as too old when the machine lagged.
    assert_eq!(
        count(&end, "commands") + count(&end, "too old"),
        400,
        "{end}"
    );
    Ok(())
}

#[test]
fn a_version_1_peer_is_named_on_both_sides() -> Result<()> {
    // A device that answers like version 1 (it echoes; our v1 probe comes back as a v1 frame).
    let echo = UdpSocket::bind("127.0.0.1:0")?;
    let addr = echo.local_addr()?;
    std::thread::spawn(move || {
        let mut buf = [0u8; 2048];
        while let Ok((n, from)) = echo.recv_from(&mut buf) {
            let _ = echo.send_to(&buf[..n], from);
        }
    });
    let e = run_refused(&format!("udp://{addr}"), &[]);
    assert!(e.contains("speaks protocol version 1 only"), "{e}");
    // A version-1 client at a version-2 device: the device says so (and answers a REFUSE).
    let (mut child, addr, lines) = spawn_serve(&["--sessions", "1"]);
    let s = UdpSocket::bind("127.0.0.1:0")?;
    s.connect(&addr)?;
    s.set_read_timeout(Some(Duration::from_secs(5)))?;
    s.send(&hw::protocol::frame::v1::hello(5))?;
    let mut buf = [0u8; 2048];
    let n = s.recv(&mut buf)?;
    assert!(ClientHandshake::refusal(&buf[..n]).is_some_and(|r| r.contains("version 1")));
    let said = (0..50)
        .find_map(|_| {
            lines
                .recv_timeout(Duration::from_millis(100))
                .ok()
                .filter(|l| l.contains("refused"))
        })
        .unwrap();
    assert!(said.contains("speaks protocol version 1"), "{said}");
    child.kill()?;
    child.wait()?;
    Ok(())
}

#[test]
fn an_authentic_but_old_command_is_dropped_and_does_not_keep_the_watchdog_armed() -> Result<()> {
    // Review finding: an on-path attacker holding back the client's commands and releasing them
    // late kept stale voltages applied and the watchdog re-armed.
    let (mut child, addr, lines) = spawn_serve(&["--sessions", "1"]);
    let mut c = RawClient::connect(&addr, &Key::NONE, "")?;
    let (mut samples, mut watchdogs, mut max_amp_v) = (0u32, 0, 0f32);
    while samples < 200 {
        match c.recv()? {
            Some(Frame::Sample { seq, values, .. }) => {
                samples += 1;
                if samples > 100 {
                    max_amp_v = max_amp_v.max(values[4].abs());
                }
                // First 100 answered in time at 0 V; then 1 V answers to samples 10 periods old.
                let (answer, dac_v) = if samples <= 100 {
                    (seq, 0.0)
                } else {
                    (seq - 10, 1.0)
                };
                c.send(&Frame::Command { seq: answer, dac_v })?;
            }
            Some(Frame::Watchdog { .. }) => watchdogs += 1,
            _ => {}
        }
    }
    c.send(&Frame::Stop { reason: 0 })?;
    assert!(child.wait()?.success());
    let end = session_end(&lines);
    assert!(count(&end, "too old") >= 95, "{end}");
    assert!(watchdogs >= 1, "the watchdog tripped: {end}");
    assert_eq!(max_amp_v, 0.0, "no stale command was applied");
    Ok(())
}

#[test]
fn a_lost_config_is_sent_again_and_a_pending_session_yields_to_a_new_hello() -> Result<()> {
    let (mut child, addr, lines) = spawn_serve(&["--sessions", "1"]);
    let recv_config = |s: &UdpSocket| -> Vec<u8> {
        let mut buf = [0u8; 2048];
        loop {
            let n = s.recv(&mut buf).unwrap();
            if buf[5] == hw::protocol::kind::CONFIG {
                return buf[..n].to_vec();
            }
        }
    };
    let a = UdpSocket::bind("127.0.0.1:0")?;
    a.connect(&addr)?;
    a.set_read_timeout(Some(Duration::from_secs(5)))?;
    let (hs_a, hello_a) = ClientHandshake::start(&Key::NONE, 1, 0, "")?;
    a.send(&hello_a)?;
    let first = recv_config(&a);
    // "Lost": the same HELLO again gets the same CONFIG again.
    a.send(&hello_a)?;
    assert_eq!(recv_config(&a), first);
    assert!(hs_a.finish(&first).is_ok());
    // Before A's first command, B says HELLO: B gets the device; A's session is gone.
    let mut b = RawClient::connect(&addr, &Key::NONE, "")?;
    let mut answered = 0;
    while answered < 50 {
        if let Some(Frame::Sample { seq, .. }) = b.recv()? {
            b.send(&Frame::Command { seq, dac_v: 0.0 })?;
            answered += 1;
        }
    }
    b.send(&Frame::Stop { reason: 0 })?;
    assert!(child.wait()?.success());
    let said = beamtwin_tests::lines_after_exit(&lines);
    assert!(
        said.iter()
            .any(|l| l.contains("replaced before its first command")),
        "{said:?}"
    );
    // Every answer is accounted for: applied, or dropped as too old when this
    // loaded machine delivered it after its tick (CI saw 45 + 5).
    let end = session_end_in(&said);
    assert!(count(&end, "commands") >= 1, "{said:?}");
    assert!(
        count(&end, "commands") + count(&end, "too old") >= 50,
        "{said:?}"
    );
    Ok(())
}

#[test]
fn a_short_soak_accounts_for_every_injected_fault_and_every_second_sender_datagram() -> Result<()> {
    // The 10-minute soak runs in CI (`.ci/run`); this is the same accounting over 10 s.
    let v = beamtwin_json("soak --duration-s 10 --json", &[]);
    assert_eq!(v["passed"], true, "{}", v["checks"]);
    assert_eq!(v["run"]["ticks"], 5000);
    for c in v["checks"].as_array().unwrap() {
        assert_eq!(c["device"], c["expected"], "{c}");
    }
    // Faults were injected in each category, and the second sender sent each kind.
    for k in ["lost", "corrupted", "reordered", "duplicated", "replayed"] {
        assert!(
            v["relay"][k].as_u64().unwrap() > 0,
            "relay {k}: {}",
            v["relay"]
        );
    }
    for k in ["garbage", "captured_replays", "forged_stops", "hellos"] {
        assert!(
            v["attacker"][k].as_u64().unwrap() > 0,
            "{k}: {}",
            v["attacker"]
        );
    }
    Ok(())
}

/// #24 item 2: a HELLO whose options the emulator cannot run (a chirp past the Nyquist
/// frequency, a sine at 300 Hz, text with control characters) is refused to that client with the
/// reason; the emulator goes on and serves the next client, and prints no client text raw.
#[test]
fn a_hello_with_bad_options_is_refused_to_that_client_and_the_emulator_goes_on() -> Result<()> {
    let (mut child, addr, lines) = spawn_serve(&["--sessions", "1"]);
    for options in [
        "excite=chirp:1:400",
        "excite=sine:300",
        "excite=\u{1b}[2Jtap:\u{7}",
    ] {
        let s = UdpSocket::bind("127.0.0.1:0")?;
        s.connect(&addr)?;
        s.set_read_timeout(Some(Duration::from_secs(5)))?;
        let (_, hello) = ClientHandshake::start(&Key::NONE, 7, 0, options)?;
        s.send(&hello)?;
        let mut buf = [0u8; 2048];
        let n = s.recv(&mut buf)?;
        let reason =
            ClientHandshake::refusal(&buf[..n]).unwrap_or_else(|| panic!("{options}: no REFUSE"));
        assert!(!reason.chars().any(char::is_control), "{reason:?}");
        assert!(!reason.is_empty());
    }
    let d = tmp_dir("serve-bad-options");
    let log = d.join("after.mcap");
    let o = beamtwin_line(
        &format!("run --backend udp://{addr} --excite tap --duration 1 -o"),
        &[log.to_str().unwrap()],
    )?;
    assert!(o.status.success(), "the emulator went on: {}", stderr(&o));
    assert!(child.wait()?.success());
    let said = beamtwin_tests::lines_after_exit(&lines);
    assert!(said.iter().any(|l| l.contains("refused")), "{said:?}");
    assert!(
        said.iter().all(|l| !l.chars().any(char::is_control)),
        "{said:?}"
    );
    Ok(())
}

/// #24 item 3: a device that answers the HELLO and then falls silent ends the run on wall-clock
/// silence (its first-sample allowance, 1 s), not after one second per tick (251 s), and the
/// silence it names is the real one.
#[test]
fn a_device_silent_after_config_ends_the_run_on_wall_clock_silence() -> Result<()> {
    let dev = UdpSocket::bind("127.0.0.1:0")?;
    let addr = dev.local_addr()?.to_string();
    let device = std::thread::spawn(move || -> Result<()> {
        let mut hs = hw::protocol::DeviceHandshake::new(Key::NONE);
        let mut buf = [0u8; 2048];
        let (n, peer) = dev.recv_from(&mut buf)?;
        let hello = hs
            .accept_hello(&buf[..n])
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let (_link, config) = hs.start_session(
            &hello,
            2_000_000,
            &["accel_v", "pzt_sensor_v"],
            "dead device",
        )?;
        dev.send_to(&config, peer)?;
        // Then nothing: keep the socket (no ECONNREFUSED) until the client gives up.
        dev.set_read_timeout(Some(Duration::from_secs(60)))?;
        while dev.recv_from(&mut buf).is_ok_and(|(n, _)| n > 0) {
            if buf[5] == hw::protocol::kind::STOP {
                break;
            }
        }
        Ok(())
    });
    let e = run_refused_long(&format!("udp://{addr}"));
    let silent_s: f64 = e
        .split("silent for ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no silence named: {e}"));
    assert!((0.9..5.0).contains(&silent_s), "{e}");
    assert!(e.contains("after sample none"), "{e}");
    let _ = device.join();
    Ok(())
}

/// `run --duration 30` on `backend`, which must end with exit status 1; its stderr.
fn run_refused_long(backend: &str) -> String {
    let d = tmp_dir("run-dead-device");
    let log = d.join("dead.mcap");
    let child = beamtwin_tests::spawn_guarded(
        beamtwin_tests::beamtwin_command(
            &format!("run --backend {backend} --duration 30 -o"),
            &[log.to_str().unwrap()],
        )
        .unwrap()
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped()),
    )
    .unwrap();
    let o = child.wait_with_output().unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    e
}
