//! `beamtwin soak`: `serve` and `run` against each other in real time for a long time, through a
//! hostile network and beside a hostile second sender, with every effect accounted for. The
//! emulator injects loss, duplicates, reordering, corruption and garbage into the samples; a
//! relay between client and device (the "network") does the same to the commands and replays
//! captured ones from the client's own address; a second sender, at its own address, sends
//! garbage, the client's captured frames, forged STOPs and HELLOs. At the end each of the
//! device's drop counters must equal what was injected, and the commands it applied must be
//! exactly the client's genuine ones that arrived in order: the second sender changed nothing.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use hw::protocol::{kind, parse, ClientHandshake, Frame, Key};
use hw::realtime::RtStatus;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::excitation::Excitation;
use crate::model::params::JointParams;
use crate::runs::rig::{run_rig, BackendUrl, RigRunReport, RigRunSpec};
use crate::runs::serve::{bind, serve_on, Inject, ServeOptions, SessionReport};

/// What the soak does.
#[derive(Debug, Clone)]
pub struct SoakOptions {
    /// Length of the run (s).
    pub duration_s: f64,
    /// Faults the emulator injects into the samples.
    pub sample_faults: Inject,
    /// Probability per command datagram that the relay drops, corrupts, holds back (reorders),
    /// duplicates it, or replays an old one after it.
    pub command_faults: RelayFaults,
    /// Datagrams per second from the second sender.
    pub attacker_rate_hz: f64,
    /// The rig key both sides use.
    pub key: Key,
    /// The run's log.
    pub log_path: std::path::PathBuf,
}

/// Fault probabilities on the command stream.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RelayFaults {
    /// Drop.
    pub loss: f64,
    /// Flip a byte (the tag fails).
    pub corrupt: f64,
    /// Hold back and send after the next command.
    pub reorder: f64,
    /// Send twice.
    pub duplicate: f64,
    /// Send a command captured at least 50 datagrams ago as well.
    pub replay: f64,
    /// Seed.
    pub seed: u64,
}

impl RelayFaults {
    /// Parse `loss=P,corrupt=P,reorder=P,duplicate=P,replay=P,seed=N`.
    pub fn parse(spec: &str) -> Result<Self, TwinError> {
        let keys = ["loss", "corrupt", "reorder", "duplicate", "replay"];
        crate::runs::serve::fault_spec(spec, "command-faults", &keys)
    }
}

/// What the relay did to the commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct RelayCounts {
    /// Client datagrams seen.
    pub seen: u64,
    /// Commands forwarded intact (once, in order or held back).
    pub forwarded: u64,
    /// Dropped.
    pub lost: u64,
    /// Corrupted.
    pub corrupted: u64,
    /// Held back and sent after a newer one.
    pub reordered: u64,
    /// Sent twice.
    pub duplicated: u64,
    /// Old captures sent again.
    pub replayed: u64,
}

/// What the second sender sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct AttackerCounts {
    /// Not frames.
    pub garbage: u64,
    /// The client's captured datagrams, sent from the attacker's address.
    pub captured_replays: u64,
    /// STOPs for the session, tagged with guessed keys.
    pub forged_stops: u64,
    /// HELLOs (with the right key: a second client wanting the device).
    pub hellos: u64,
    /// REFUSE ("busy") answers it got.
    pub busy_answers: u64,
    /// From its first HELLO to its last (ms): the window the device's REFUSE rate limit acts
    /// over.
    pub hello_window_ms: u64,
}

/// The device's REFUSE rate limit (answers per second, and as many in a burst): the token bucket
/// of `runs::serve` (its `Refusals::PER_S`), which the accounting must expect (#24 item 14:
/// `--attacker-rate-hz 1000` failed against it).
pub const DEVICE_REFUSE_PER_S: f64 = super::serve::REFUSE_PER_S;

/// The soak's account.
#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    /// The client's run report (ticks, missed ticks, jitter, latency, link counters).
    pub run: RigRunReport,
    /// The device's session report.
    pub device: SessionReport,
    /// The relay's faults on the commands.
    pub relay: RelayCounts,
    /// The second sender's datagrams.
    pub attacker: AttackerCounts,
    /// Each check: what the device counted against what was injected.
    pub checks: Vec<SoakCheck>,
    /// Every check held.
    pub passed: bool,
}

/// One accounting identity.
#[derive(Debug, Clone, Serialize)]
pub struct SoakCheck {
    /// What is compared.
    pub what: String,
    /// The device's count.
    pub device: u64,
    /// What the injection implies.
    pub expected: u64,
    /// Equal (or, for a count the device rate-limits, within what the limit allows).
    pub ok: bool,
}

fn io_err(what: &str, e: std::io::Error) -> TwinError {
    TwinError::Io {
        path: what.to_string(),
        source: e,
    }
}

/// Run the soak.
pub fn soak(
    cfg: &BeamConfig,
    params: &JointParams,
    opts: &SoakOptions,
    stop: Arc<AtomicBool>,
    rt: RtStatus,
    mut say: impl FnMut(&str) + Send,
) -> Result<SoakReport, TwinError> {
    let done = Arc::new(AtomicBool::new(false));
    let serve_opts = ServeOptions {
        listen: "127.0.0.1:0".into(),
        watchdog_periods: 25,
        idle_timeout_s: 2.0,
        sessions: Some(1),
        inject: opts.sample_faults,
        faults: Vec::new(),
        model: crate::model::TwinModel::Rapier,
        key: opts.key.clone(),
        insecure: false,
        truth: None,
    };
    let ticks = (opts.duration_s / cfg.twin.tick_s).round() as u64;
    let device_sock = bind(&serve_opts)?;
    let device_addr = device_sock
        .local_addr()
        .map_err(|e| io_err("the emulator's socket", e))?;
    std::thread::scope(|scope| {
        let device = scope.spawn(|| serve_on(device_sock, cfg, params, &serve_opts, |_: &str| {}));
        say(&format!("device on {device_addr}"));
        // The relay: client ⇄ relay_in … relay_out ⇄ device.
        let relay_in = UdpSocket::bind("127.0.0.1:0").map_err(|e| io_err("relay", e))?;
        let relay_out = UdpSocket::bind("127.0.0.1:0").map_err(|e| io_err("relay", e))?;
        relay_out
            .connect(device_addr)
            .map_err(|e| io_err("relay", e))?;
        let relay_addr = relay_in.local_addr().map_err(|e| io_err("relay", e))?;
        let client: Arc<Mutex<Option<SocketAddr>>> = Arc::default();
        let commands_seen = Arc::new(AtomicU64::new(0));
        let (capture_tx, capture_rx) = mpsc::channel::<Vec<u8>>();
        let clone = |s: &UdpSocket| s.try_clone().map_err(|e| io_err("relay", e));
        let (in2, out2) = (clone(&relay_in)?, clone(&relay_out)?);
        let relay = scope.spawn({
            let (client, done) = (client.clone(), done.clone());
            let faults = opts.command_faults;
            let seen = commands_seen.clone();
            move || {
                relay_commands(
                    &relay_in, &relay_out, &client, &done, faults, capture_tx, &seen,
                )
            }
        });
        let back = scope.spawn({
            let (client, done) = (client.clone(), done.clone());
            move || relay_samples(&in2, &out2, &client, &done)
        });
        let attacker = scope.spawn({
            let done = done.clone();
            let key = opts.key.clone();
            let rate = opts.attacker_rate_hz;
            // It stops 1000 commands (2 s) before the run's last, so that all it sent lands in
            // the session however the run's clock and the device's drift apart.
            let stop_at = ticks.saturating_sub(1000.min(ticks / 5));
            let seen = commands_seen.clone();
            move || attack(device_addr, &key, rate, (&seen, stop_at), &done, capture_rx)
        });
        let spec = RigRunSpec {
            backend: BackendUrl::Udp(relay_addr.to_string()),
            backend_url: format!("udp://{relay_addr}"),
            controller: crate::config::resolve("apf")?,
            excitation: Excitation::parse("random", &cfg.excitation)?,
            duration_s: opts.duration_s,
            log_path: opts.log_path.clone(),
            slew_v_per_s: f64::INFINITY,
            udp: hw::udp::UdpOptions {
                key: opts.key.clone(),
                ..Default::default()
            },
        };
        say(&format!(
            "run for {} s through the relay on {relay_addr}",
            opts.duration_s
        ));
        let run = run_rig(cfg, params, &spec, stop, rt, None);
        // Let the last datagrams land before the threads stop.
        std::thread::sleep(Duration::from_millis(300));
        done.store(true, Ordering::SeqCst);
        let attacker = attacker.join().unwrap_or_default();
        let relay = relay.join().unwrap_or_default();
        let _ = back.join();
        let device = device.join().map_err(|_| TwinError::Argument {
            name: "soak",
            message: "the emulator thread panicked".into(),
        })??;
        let run = run?;
        let device = device.first().copied().ok_or_else(|| TwinError::Argument {
            name: "soak",
            message: "the emulator reported no session".into(),
        })?;
        Ok(account(run, device, relay, attacker, ticks))
    })
}

/// Busy answers against HELLOs: every HELLO is answered while the HELLOs stay within the
/// device's REFUSE rate limit; above it, the device answers at least its sustained rate over the
/// window and at most that plus its burst (never more than the HELLOs).
fn busy_check(a: &AttackerCounts) -> SoakCheck {
    let window_s = a.hello_window_ms as f64 * 1e-3;
    let sustained = (DEVICE_REFUSE_PER_S * window_s).floor() as u64;
    let most = (sustained + 2 * DEVICE_REFUSE_PER_S as u64).min(a.hellos);
    let least = sustained
        .saturating_sub(DEVICE_REFUSE_PER_S as u64)
        .min(a.hellos);
    let limited = a.hellos > most;
    let (expected, ok) = if limited {
        (most, (least..=most).contains(&a.busy_answers))
    } else {
        (a.hellos, a.busy_answers == a.hellos)
    };
    SoakCheck {
        what: if limited {
            format!(
                "busy answers = the second sender's HELLOs, up to the device's REFUSE rate limit \
                 ({DEVICE_REFUSE_PER_S}/s: {least}..={most} over {window_s:.1} s)"
            )
        } else {
            "busy answers = the second sender's HELLOs".to_string()
        },
        device: a.busy_answers,
        expected,
        ok,
    }
}

fn account(
    run: RigRunReport,
    device: SessionReport,
    relay: RelayCounts,
    attacker: AttackerCounts,
    expected_ticks: u64,
) -> SoakReport {
    let check = |what: &str, device: u64, expected: u64| SoakCheck {
        what: what.to_string(),
        device,
        expected,
        ok: device == expected,
    };
    let checks = vec![
        check(
            "commands applied + dropped as too old = forwarded intact − overtaken",
            device.commands + device.too_old,
            relay.forwarded - relay.reordered,
        ),
        check(
            "bad tags = corrupted by the relay",
            device.bad_tags,
            relay.corrupted,
        ),
        check(
            "replayed = duplicated + overtaken + replayed by the relay",
            device.replayed,
            relay.duplicated + relay.reordered + relay.replayed,
        ),
        check(
            "foreign = the second sender's non-HELLO datagrams",
            device.foreign,
            attacker.garbage + attacker.captured_replays + attacker.forged_stops,
        ),
        check(
            "HELLOs refused = the second sender's HELLOs",
            device.refused_hellos,
            attacker.hellos,
        ),
        busy_check(&attacker),
        check("ticks run = duration / period", run.ticks, expected_ticks),
    ];
    let passed = checks.iter().all(|c| c.ok) && !run.stopped_by_signal;
    SoakReport {
        run,
        device,
        relay,
        attacker,
        checks,
        passed,
    }
}

/// Client → device, with faults on the commands; every client datagram is also handed to the
/// attacker (it has captured the link).
fn relay_commands(
    from_client: &UdpSocket,
    to_device: &UdpSocket,
    client: &Mutex<Option<SocketAddr>>,
    done: &AtomicBool,
    f: RelayFaults,
    capture: mpsc::Sender<Vec<u8>>,
    commands_seen: &AtomicU64,
) -> RelayCounts {
    let mut c = RelayCounts::default();
    let mut rng = StdRng::seed_from_u64(f.seed);
    let mut held: Option<Vec<u8>> = None;
    let mut history: Vec<Vec<u8>> = Vec::new();
    let mut buf = [0u8; 2048];
    let _ = from_client.set_read_timeout(Some(Duration::from_millis(50)));
    while !done.load(Ordering::SeqCst) {
        let Ok((n, from)) = from_client.recv_from(&mut buf) else {
            continue;
        };
        if let Ok(mut g) = client.lock() {
            *g = Some(from);
        }
        let b = buf[..n].to_vec();
        c.seen += 1;
        let is_command = parse(&b).is_ok_and(|f| f.header.kind == kind::COMMAND);
        if is_command {
            commands_seen.fetch_add(1, Ordering::SeqCst);
            let _ = capture.send(b.clone());
        }
        let send = |x: &[u8]| {
            let _ = to_device.send(x);
        };
        if !is_command {
            // HELLO, STOP: in order, after anything held (which is then not overtaken).
            if let Some(h) = held.take() {
                send(&h);
                c.forwarded += 1;
            }
            send(&b);
            continue;
        }
        let r: f64 = rng.random();
        if r < f.loss {
            c.lost += 1;
        } else if r < f.loss + f.corrupt {
            let mut x = b.clone();
            // Within the authenticated bytes past the framing (session id onwards): the tag
            // must catch it. Framing damage is the decoder's tests' business.
            let i = rng.random_range(8..x.len());
            x[i] ^= 0x20;
            send(&x);
            c.corrupted += 1;
        } else if r < f.loss + f.corrupt + f.reorder && held.is_none() {
            held = Some(b.clone());
        } else {
            send(&b);
            c.forwarded += 1;
            if rng.random::<f64>() < f.duplicate {
                send(&b);
                c.duplicated += 1;
            }
            if let Some(h) = held.take() {
                send(&h);
                c.forwarded += 1;
                c.reordered += 1;
            }
        }
        if history.len() >= 50 && rng.random::<f64>() < f.replay {
            let old = &history[history.len() - 50];
            send(old);
            c.replayed += 1;
        }
        history.push(b);
        if history.len() > 200 {
            history.drain(..100);
        }
    }
    c
}

/// Device → client, untouched (the emulator's own injection acts on the samples).
fn relay_samples(
    to_client: &UdpSocket,
    from_device: &UdpSocket,
    client: &Mutex<Option<SocketAddr>>,
    done: &AtomicBool,
) {
    let mut buf = [0u8; 2048];
    let _ = from_device.set_read_timeout(Some(Duration::from_millis(50)));
    while !done.load(Ordering::SeqCst) {
        let Ok(n) = from_device.recv(&mut buf) else {
            continue;
        };
        let to = client.lock().ok().and_then(|g| *g);
        if let Some(to) = to {
            let _ = to_client.send_to(&buf[..n], to);
        }
    }
}

/// The second sender: at `rate_hz`, in turn, garbage, a captured client datagram, a forged
/// STOP for the session it saw, and a HELLO with the right key; until the client has sent
/// `stop_at` commands.
fn attack(
    device: SocketAddr,
    key: &Key,
    rate_hz: f64,
    (commands_seen, stop_at): (&AtomicU64, u64),
    done: &AtomicBool,
    capture: mpsc::Receiver<Vec<u8>>,
) -> AttackerCounts {
    let mut c = AttackerCounts::default();
    let Ok(sock) = UdpSocket::bind("127.0.0.1:0") else {
        return c;
    };
    let _ = sock.set_nonblocking(true);
    let period = Duration::from_secs_f64(1.0 / rate_hz.max(0.1));
    let mut latest: Option<Vec<u8>> = None;
    let mut first_hello: Option<std::time::Instant> = None;
    let mut buf = [0u8; 2048];
    // Wait for the session to start (the first captured command), then attack until the client
    // has sent `stop_at` commands.
    for step in 0u64.. {
        std::thread::sleep(period);
        while let Ok((n, _)) = sock.recv_from(&mut buf) {
            if ClientHandshake::refusal(&buf[..n]).is_some_and(|r| r.starts_with("busy")) {
                c.busy_answers += 1;
            }
        }
        if done.load(Ordering::SeqCst) {
            break;
        }
        while let Ok(b) = capture.try_recv() {
            latest = Some(b);
        }
        let Some(captured) = latest.clone() else {
            continue;
        };
        if commands_seen.load(Ordering::SeqCst) >= stop_at {
            break;
        }
        let session = parse(&captured).map_or(0, |f| f.header.session);
        let sent = match step % 4 {
            0 => {
                c.garbage += 1;
                sock.send_to(b"\x00not a frame", device)
            }
            1 => {
                c.captured_replays += 1;
                sock.send_to(&captured, device)
            }
            2 => {
                let guess = Key::generate().unwrap_or(Key::NONE);
                let f = hw::protocol::seal(&Frame::Stop { reason: 0 }, session, u64::MAX, &guess);
                c.forged_stops += 1;
                sock.send_to(&f, device)
            }
            _ => match ClientHandshake::start(key, 666, 0, "") {
                Ok((_, hello)) => {
                    let now = std::time::Instant::now();
                    let first = *first_hello.get_or_insert(now);
                    c.hello_window_ms = now.duration_since(first).as_millis() as u64;
                    c.hellos += 1;
                    sock.send_to(&hello, device)
                }
                Err(_) => Ok(0),
            },
        };
        if sent.is_err() {
            break;
        }
    }
    // The last answers.
    std::thread::sleep(Duration::from_millis(100));
    while let Ok((n, _)) = sock.recv_from(&mut buf) {
        if ClientHandshake::refusal(&buf[..n]).is_some_and(|r| r.starts_with("busy")) {
            c.busy_answers += 1;
        }
    }
    c
}
