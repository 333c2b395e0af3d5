//! `beamtwin serve`: the rig emulator. The twin, with its signal chain, behind the network-DAQ
//! protocol (`hw/PROTOCOL.md`), paced in real time at the configured sample period with
//! absolute deadlines. Its own watchdog drives the actuator to 0 V when no command has arrived
//! for `watchdog_periods` periods, and says so. Optional fault injection on the sample stream
//! (loss, reordering, duplicates, corruption) exercises the client's defences. A session is
//! authenticated (protocol v2): frames that are forged, replayed, from another session or from
//! another address are dropped and counted, and a HELLO during a session is refused, never
//! obeyed. Without a rig key it listens on loopback only.

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use controller::Command;
use hw::protocol::{
    kind, parse, DecodeError, DeviceHandshake, Frame, HelloAccepted, HelloError, Key, Link,
};
use hw::realtime::{monotonic_ns, recv_within, Pacer};
use hw::Backend;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::backend::TwinBackend;
use crate::model::chain::BeamOutputs;
use crate::model::excitation::Excitation;
use crate::model::faults::{is_fault_part, parse_faults, Fault};
use crate::model::{JointParams, TwinModel};

/// Faults injected into the sample stream (probabilities per sample).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Inject {
    /// Drop the sample.
    pub loss: f64,
    /// Hold it back and send it after the next one.
    pub reorder: f64,
    /// Send it twice.
    pub duplicate: f64,
    /// Flip a byte (the tag catches it).
    pub corrupt: f64,
    /// Send a garbage datagram as well.
    pub garbage: f64,
    /// Hold the client's command for a sample back past its deadline (a late command, as a
    /// loaded link or host makes them): the actuator keeps the previous voltage one period
    /// longer; the command is applied in the next period (counted late).
    pub late: f64,
    /// Seed.
    pub seed: u64,
}

/// Parse a `--inject` list: the link's faults (probabilities, [`Inject::parse`]) and the
/// rig's ([`crate::model::faults`]: `stiffness=-2%@30s`, `sensor_gain=accel:0.8@20s`, …), in
/// any order; errors name `inject`.
pub fn parse_inject(spec: &str) -> Result<(Inject, Vec<Fault>), TwinError> {
    let (rig, link): (Vec<&str>, Vec<&str>) = spec
        .split(',')
        .filter(|p| !p.is_empty())
        .partition(|p| is_fault_part(p));
    Ok((
        Inject::parse(&link.join(","))?,
        parse_faults(&rig.join(","), "inject")?,
    ))
}

impl Inject {
    /// Parse `loss=0.02,reorder=0.01,duplicate=0.01,corrupt=0.01,garbage=0.01,late=0.05,seed=3`.
    pub fn parse(spec: &str) -> Result<Self, TwinError> {
        fault_spec(
            spec,
            "inject",
            &["loss", "reorder", "duplicate", "corrupt", "garbage", "late"],
        )
    }
}

/// `key=P,…,seed=N` → `T` (a struct of those fields, missing ones at their default): each key
/// one of `keys` with a probability in [0, 1], or `seed` with a whole number. Errors name the
/// argument `name` and the part.
pub fn fault_spec<T: serde::de::DeserializeOwned>(
    spec: &str,
    name: &'static str,
    keys: &[&str],
) -> Result<T, TwinError> {
    let bad = |part: &str, message: String| TwinError::Argument {
        name,
        message: format!("`{part}`: {message}"),
    };
    let mut fields = serde_json::Map::new();
    for part in spec.split(',').filter(|p| !p.is_empty()) {
        let (k, v) = part
            .split_once('=')
            .ok_or_else(|| bad(part, "expected key=value".into()))?;
        let x: f64 = v.parse().map_err(|_| bad(part, "not a number".into()))?;
        let value = if k == "seed" {
            if !(x.is_finite() && x >= 0.0 && x.fract() == 0.0 && x < 2f64.powi(64)) {
                return Err(bad(part, "a whole number ≥ 0".into()));
            }
            serde_json::Value::from(x as u64)
        } else if !keys.contains(&k) {
            return Err(bad(part, format!("keys: {}, seed", keys.join(", "))));
        } else if !(0.0..=1.0).contains(&x) {
            return Err(bad(part, "a probability in [0, 1]".into()));
        } else {
            serde_json::Value::from(x)
        };
        fields.insert(k.to_string(), value);
    }
    serde_json::from_value(serde_json::Value::Object(fields)).map_err(|e| TwinError::Argument {
        name,
        message: format!("`{spec}`: {e}"),
    })
}

/// Emulator settings.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// Address to listen on.
    pub listen: String,
    /// Periods without a command before the watchdog zeroes the actuator.
    pub watchdog_periods: u32,
    /// A session ends when the client has been silent this long (s).
    pub idle_timeout_s: f64,
    /// Stop after this many sessions (`None`: serve forever).
    pub sessions: Option<u32>,
    /// Fault injection.
    pub inject: Inject,
    /// The rig's faults, played in every session at their times from its start (physical ones
    /// need `model` linear).
    pub faults: Vec<Fault>,
    /// The beam model the emulator steps.
    pub model: TwinModel,
    /// The rig key ([`Key::NONE`]: none, loopback only).
    pub key: Key,
    /// Allow a non-loopback address without a key.
    pub insecure: bool,
    /// Where the emulator's truth goes tick by tick (a live view): the sensors and the tip
    /// as the twin has them, the command it applied, the actuator voltage, the shape at 50 Hz,
    /// the emulator's own timing — every sample a session sent its client, from sample 0.
    /// Sent without waiting: when the receiver lags, ticks are dropped, never delayed.
    pub truth: Option<std::sync::mpsc::SyncSender<hw::log::TickMessages>>,
}

/// What one session did.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SessionReport {
    /// Samples sent.
    pub samples: u64,
    /// Commands applied.
    pub commands: u64,
    /// Commands that arrived after their tick.
    pub late_commands: u64,
    /// Watchdog trips.
    pub watchdog_trips: u64,
    /// Ticks whose deadline had passed before the emulator slept.
    pub missed_ticks: u64,
    /// Commands that were not finite numbers, applied as 0 V (a device does not stop on one).
    pub non_finite_commands: u64,
    /// Datagrams from the peer whose tag or session id did not verify (forged, corrupted).
    pub bad_tags: u64,
    /// Authentic frames whose counter was not new: replays, duplicates, reordered commands.
    pub replayed: u64,
    /// Datagrams from any other address (a second sender changes nothing).
    pub foreign: u64,
    /// HELLOs during the session, from anyone: refused, the session goes on.
    pub refused_hellos: u64,
    /// Datagrams from the peer that are not frames (or not a client's frames).
    pub malformed: u64,
    /// Authentic commands answering a sample over [`MAX_COMMAND_AGE_PERIODS`] old: dropped.
    pub too_old: u64,
}

impl SessionReport {
    /// The one-line account `serve` prints at a session's end.
    pub fn line(&self) -> String {
        format!(
            "{} samples, {} commands ({} late, {} non-finite applied as 0 V), {} watchdog trips, {} missed ticks; dropped: {} too old, {} bad tags, {} replayed, {} foreign, {} malformed, {} HELLOs refused",
            self.samples,
            self.commands,
            self.late_commands,
            self.non_finite_commands,
            self.watchdog_trips,
            self.missed_ticks,
            self.too_old,
            self.bad_tags,
            self.replayed,
            self.foreign,
            self.malformed,
            self.refused_hellos
        )
    }
}

/// The command a device applies for a received D/A value: a non-finite one (NaN, ±∞) is
/// 0 V, and says so.
fn device_command(dac_v: f32) -> (Command, bool) {
    if dac_v.is_finite() {
        (
            Command {
                dac_v: f64::from(dac_v),
            },
            false,
        )
    } else {
        (Command { dac_v: 0.0 }, true)
    }
}

/// Time reserved before each deadline for the physics step of the next sample (ns); commands
/// arriving later are applied one tick later (counted late).
pub const PHYSICS_BUDGET_NS: u64 = 600_000;

/// The channels the emulator sends, in order.
pub const CHANNELS: [&str; 7] = [
    "accel_v",
    "pzt_sensor_v",
    "tip_accel_mps2",
    "tip_deflection_m",
    "amp_v",
    "generator_v",
    "dac_held_v",
];

fn excitation_from(options: &str, cfg: &BeamConfig) -> Result<Excitation, TwinError> {
    for kv in options.split([',', ' ']).filter(|s| !s.is_empty()) {
        if let Some(spec) = kv.strip_prefix("excite=") {
            return Excitation::parse(spec, &cfg.excitation);
        }
    }
    Ok(Excitation::None)
}

/// Bind the emulator's socket on `opts.listen` (resolved once; beyond loopback only with a key
/// or `insecure`, [`hw::udp::resolve_link_addr`]). [`serve_on`] serves on it; the caller can
/// read its address first.
pub fn bind(opts: &ServeOptions) -> Result<UdpSocket, TwinError> {
    let listen_err = |message: String| TwinError::Argument {
        name: "listen",
        message,
    };
    let (addrs, _) =
        hw::udp::resolve_link_addr(&opts.listen, &opts.key, opts.insecure).map_err(listen_err)?;
    UdpSocket::bind(&addrs[..]).map_err(|e| listen_err(format!("cannot bind {}: {e}", opts.listen)))
}

/// Commands answering a sample more than this many periods old are dropped, not applied: an
/// on-path delay cannot replay stale voltages or keep the watchdog armed with them.
pub const MAX_COMMAND_AGE_PERIODS: u64 = 2;

/// REFUSE answers the emulator sends per second at most (a token bucket with a burst of as
/// many): the soak's accounting expects it.
pub const REFUSE_PER_S: f64 = 20.0;

/// REFUSE answers are rate-limited (a token bucket), so that forged sources cannot turn the
/// device into a reflector, and refusal lines are said at most once a second.
struct Refusals {
    tokens: f64,
    last_ns: u64,
    /// When the last refusal line was said, and the line.
    said: Option<(u64, String)>,
    suppressed: u64,
}

impl Refusals {
    const PER_S: f64 = REFUSE_PER_S;

    fn new() -> Self {
        Refusals {
            tokens: Self::PER_S,
            last_ns: monotonic_ns(),
            said: None,
            suppressed: 0,
        }
    }

    /// Answer `to` with `reason` if the budget allows; say it if a second has passed.
    fn refuse(
        &mut self,
        sock: &UdpSocket,
        to: SocketAddr,
        reason: &str,
        say: &mut dyn FnMut(&str),
    ) {
        let now = monotonic_ns();
        self.tokens =
            (self.tokens + (now - self.last_ns) as f64 * 1e-9 * Self::PER_S).min(Self::PER_S);
        self.last_ns = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            let reason = hw::text::printable(reason, 200);
            let _ = sock.send_to(&DeviceHandshake::refuse(&reason), to);
        }
        // Said when it differs from the last line said and a second has passed since: a
        // client repeating its HELLO, or a flood from many ports, does not flood the log.
        let line = format!("{to}: refused: {reason}");
        let quiet = self
            .said
            .as_ref()
            .is_some_and(|(t, said)| now - t < 1_000_000_000 || *said == line);
        if quiet {
            self.suppressed += 1;
            return;
        }
        let more = if self.suppressed > 0 {
            format!(" ({} more refusals since the last line)", self.suppressed)
        } else {
            String::new()
        };
        say(&format!("{line}{more}"));
        self.said = Some((now, line));
        self.suppressed = 0;
    }
}

/// Serve sessions until `opts.sessions` is reached (or forever). `say` hears every event.
pub fn serve(
    cfg: &BeamConfig,
    params: &JointParams,
    opts: &ServeOptions,
    say: impl FnMut(&str),
) -> Result<Vec<SessionReport>, TwinError> {
    serve_on(bind(opts)?, cfg, params, opts, say)
}

/// [`serve`] on a socket from [`bind`].
pub fn serve_on(
    sock: UdpSocket,
    cfg: &BeamConfig,
    params: &JointParams,
    opts: &ServeOptions,
    mut say_raw: impl FnMut(&str),
) -> Result<Vec<SessionReport>, TwinError> {
    // What a client sent (its options, in an error) is printed only cleaned (#24 item 2).
    let mut say = |m: &str| say_raw(&hw::text::printable(m, 400));
    say(&format!(
        "listening on {} (sample period {} ms, watchdog {} periods, {})",
        sock.local_addr()
            .map_or(opts.listen.clone(), |a| a.to_string()),
        cfg.twin.tick_s * 1e3,
        opts.watchdog_periods,
        if opts.key.is_none() {
            "no key: loopback only".to_string()
        } else {
            format!("key id {}", opts.key.id_hex())
        }
    ));
    let mut handshake = DeviceHandshake::new(opts.key.clone());
    let mut refusals = Refusals::new();
    let mut reports = Vec::new();
    let mut buf = [0u8; 2048];
    let mut next: Option<NewHello> = None;
    loop {
        if opts.sessions.is_some_and(|n| reports.len() as u32 >= n) {
            return Ok(reports);
        }
        let NewHello {
            accepted: hello,
            from: peer,
            bytes: hello_bytes,
        } = match next.take() {
            Some(h) => h,
            None => {
                let (n, peer) = sock.recv_from(&mut buf).map_err(|e| TwinError::Io {
                    path: opts.listen.clone(),
                    source: e,
                })?;
                match handshake.accept_hello(&buf[..n]) {
                    Ok(accepted) => NewHello {
                        accepted,
                        from: peer,
                        bytes: buf[..n].to_vec(),
                    },
                    Err(HelloError::Refuse(reason)) => {
                        refusals.refuse(&sock, peer, &reason, &mut say);
                        continue;
                    }
                    Err(HelloError::Ignore(_)) => continue,
                }
            }
        };
        // Everything the client's options decide is built before the session starts: a bad
        // option is refused to that client, and the emulator goes on (#24 item 2).
        let twin = match excitation_from(&hello.options, cfg).and_then(|excitation| {
            let beam = opts.model.build(cfg, params)?;
            TwinBackend::with_model(beam, &cfg.signal_chain, excitation)?.with_faults(&opts.faults)
        }) {
            Ok(t) => t,
            Err(e) => {
                refusals.refuse(&sock, peer, &e.to_string(), &mut say);
                continue;
            }
        };
        say(&format!(
            "{peer}: session start, excitation {}",
            twin.excitation().label()
        ));
        let (link, config) = handshake.start_session(
            &hello,
            (cfg.twin.tick_s * 1e9).round() as u32,
            &CHANNELS,
            &format!("beamtwin serve {}", env!("CARGO_PKG_VERSION")),
        )?;
        let _ = sock.send_to(&config, peer);
        let mut s = Session {
            sock: &sock,
            peer,
            link,
            report: SessionReport::default(),
            busy: format!(
                "busy: another session is running (it ends on its STOP or after {} s of silence)",
                opts.idle_timeout_s
            ),
            hello: hello_bytes,
            config,
            pending: true,
            handshake: &mut handshake,
            refusals: &mut refusals,
        };
        match run_session(cfg, opts, &mut s, twin, &mut say)? {
            Some(replacement) => {
                say(&format!(
                    "{peer}: session replaced before its first command by a new HELLO from {}",
                    replacement.from
                ));
                next = Some(replacement);
            }
            None => {
                say(&format!("{peer}: session end: {}", s.report.line()));
                reports.push(s.report);
            }
        }
    }
}

/// An accepted HELLO: what it asked, where from, and its bytes (a repeat of the same bytes is
/// the client missing its CONFIG).
struct NewHello {
    accepted: HelloAccepted,
    from: SocketAddr,
    bytes: Vec<u8>,
}

/// One session's socket, peer, link and counters.
struct Session<'a> {
    sock: &'a UdpSocket,
    peer: SocketAddr,
    link: Link,
    report: SessionReport,
    busy: String,
    /// The HELLO that opened it and the CONFIG that answered (sent again if the HELLO is).
    hello: Vec<u8>,
    config: Vec<u8>,
    /// No command yet: a new authentic HELLO may still replace the session (a lost CONFIG, a
    /// client restart, or a replayed HELLO that nobody can follow up).
    pending: bool,
    handshake: &'a mut DeviceHandshake,
    refusals: &'a mut Refusals,
}

/// What an incoming datagram asks of the session.
enum Incoming {
    /// An authentic, new command.
    Command { seq: u32, dac_v: f32 },
    /// An authentic, new STOP.
    Stop,
    /// A new authentic HELLO while the session is still pending.
    Replace(NewHello),
    /// Nothing (dropped and counted, or a frame with nothing to do).
    Nothing,
}

impl Session<'_> {
    fn send(&mut self, frame: &Frame) {
        let b = self.link.seal(frame);
        let _ = self.sock.send_to(&b, self.peer);
    }

    /// Apply a received D/A value (a non-finite one as 0 V) and count it.
    fn apply(&mut self, twin: &mut TwinBackend, dac_v: f32) -> Result<(), TwinError> {
        let (command, non_finite) = device_command(dac_v);
        twin.write_command(&command)?;
        self.report.commands += 1;
        self.report.non_finite_commands += u64::from(non_finite);
        Ok(())
    }

    /// Judge one datagram: HELLOs are refused (the session goes on) unless it is still
    /// pending; anything from another address or failing the link's checks is dropped and
    /// counted.
    fn incoming(&mut self, bytes: &[u8], from: SocketAddr, say: &mut dyn FnMut(&str)) -> Incoming {
        let is_hello = matches!(parse(bytes), Ok(s) if s.header.kind == kind::HELLO);
        if is_hello || hw::protocol::frame::v1::is_frame(bytes) {
            if from == self.peer && bytes == self.hello.as_slice() {
                // The client did not get the CONFIG: send it again.
                let _ = self.sock.send_to(&self.config, self.peer);
                return Incoming::Nothing;
            }
            if self.pending && is_hello {
                if let Ok(accepted) = self.handshake.accept_hello(bytes) {
                    return Incoming::Replace(NewHello {
                        accepted,
                        from,
                        bytes: bytes.to_vec(),
                    });
                }
            }
            self.report.refused_hellos += 1;
            self.refusals.refuse(self.sock, from, &self.busy, say);
            return Incoming::Nothing;
        }
        if from != self.peer {
            self.report.foreign += 1;
            return Incoming::Nothing;
        }
        let (counter, frame) = match self.link.open(bytes) {
            Ok(x) => x,
            Err(DecodeError::BadTag | DecodeError::WrongSession { .. }) => {
                self.report.bad_tags += 1;
                return Incoming::Nothing;
            }
            Err(_) => {
                self.report.malformed += 1;
                return Incoming::Nothing;
            }
        };
        // Only the client's frame types; then the counter.
        if !matches!(
            frame,
            Frame::Command { .. } | Frame::Stop { .. } | Frame::Heartbeat { .. }
        ) {
            self.report.malformed += 1;
            return Incoming::Nothing;
        }
        if self.link.fresh(counter).is_err() {
            self.report.replayed += 1;
            return Incoming::Nothing;
        }
        match frame {
            Frame::Command { seq, dac_v } => Incoming::Command { seq, dac_v },
            Frame::Stop { .. } => Incoming::Stop,
            _ => Incoming::Nothing,
        }
    }
}

/// How the start-up wait ended.
enum FirstCommand {
    /// Applied, this long (ns) after sample 0 was last sent.
    Applied(u64),
    /// A timeout or a STOP.
    None,
    /// A new HELLO took the pending session's place.
    Replaced(NewHello),
}

/// Wait for the first COMMAND, repeating sample 0 (first sent at `sent_ns`) every 100 ms.
fn wait_first_command(
    s: &mut Session<'_>,
    twin: &mut TwinBackend,
    sample0: &[u8],
    sent_ns: u64,
    opts: &ServeOptions,
    say: &mut dyn FnMut(&str),
) -> Result<FirstCommand, TwinError> {
    let until = monotonic_ns().saturating_add((opts.idle_timeout_s * 1e9) as u64);
    let mut buf = [0u8; 2048];
    let mut last_sent = sent_ns;
    let mut next_repeat = sent_ns + 100_000_000;
    while monotonic_ns() < until {
        if let Ok(Some((n, from))) = recv_within(s.sock, &mut buf, Duration::from_millis(10)) {
            match s.incoming(&buf[..n], from, say) {
                Incoming::Command { dac_v, .. } => {
                    s.apply(twin, dac_v)?;
                    s.pending = false;
                    return Ok(FirstCommand::Applied(monotonic_ns() - last_sent));
                }
                Incoming::Stop => return Ok(FirstCommand::None),
                Incoming::Replace(h) => return Ok(FirstCommand::Replaced(h)),
                Incoming::Nothing => {}
            }
        }
        if monotonic_ns() >= next_repeat {
            let _ = s.sock.send_to(sample0, s.peer);
            last_sent = monotonic_ns();
            next_repeat += 100_000_000;
        }
    }
    Ok(FirstCommand::None)
}

fn run_session(
    cfg: &BeamConfig,
    opts: &ServeOptions,
    s: &mut Session<'_>,
    mut twin: TwinBackend,
    say: &mut dyn FnMut(&str),
) -> Result<Option<NewHello>, TwinError> {
    let peer = s.peer;
    let period_s = cfg.twin.tick_s;
    let mut rng = StdRng::seed_from_u64(opts.inject.seed);
    let mut held: Option<Vec<u8>> = None;
    // A command `inject.late` held back past its deadline, applied in the next period.
    let mut deferred: Option<f32> = None;
    let mut pacer = Pacer::start(Duration::from_secs_f64(period_s));
    let t0 = monotonic_ns();
    let mut last_cmd_k: Option<u64> = None;
    let mut zeroed = false;
    let idle_periods = (opts.idle_timeout_s / period_s).ceil() as u64;
    let mut buf = [0u8; 2048];
    for k in 0u64.. {
        let smp = twin.read_sample()?;
        let out = twin.beam().outputs();
        let values = vec![
            smp.accel_v as f32,
            smp.pzt_sensor_v as f32,
            out.tip_accel_mps2 as f32,
            out.tip_deflection_m as f32,
            twin.drive().amp_v as f32,
            twin.generator_v() as f32,
            // The D/A's readback: what it held over the period that ended now.
            twin.drive().dac_out_v as f32,
        ];
        // The physics for this sample ran before its deadline: wake on the deadline and send
        // at once, so the sample's timing is the wake-up's, not the physics step's.
        let mut timing = hw::log::LoopTiming {
            t_s: k as f64 * period_s,
            jitter_us: 0.0,
            latency_us: 0.0,
            missed: false,
        };
        if k > 0 {
            let (late_ns, missed) = pacer.wait();
            timing.jitter_us = late_ns as f64 / 1e3;
            timing.missed = missed;
            if missed {
                s.report.missed_ticks += 1;
            }
        }
        let sent_ns = monotonic_ns();
        let frame = s.link.seal(&Frame::Sample {
            seq: k as u32,
            device_time_ns: monotonic_ns() - t0,
            values,
        });
        let first = (k == 0).then(|| frame.clone());
        let send = |b: &[u8]| {
            let _ = s.sock.send_to(b, peer);
        };
        let inj = &opts.inject;
        if rng.random::<f64>() < inj.loss {
            // dropped
        } else if rng.random::<f64>() < inj.reorder && held.is_none() {
            held = Some(frame);
        } else {
            let mut f = frame;
            if rng.random::<f64>() < inj.corrupt {
                let i = rng.random_range(0..f.len());
                f[i] ^= 0x5a;
            }
            send(&f);
            if rng.random::<f64>() < inj.duplicate {
                send(&f);
            }
            if let Some(h) = held.take() {
                send(&h);
            }
        }
        if rng.random::<f64>() < inj.garbage {
            send(b"\x00garbage that is not a frame");
        }
        s.report.samples += 1;
        if k == 0 {
            // Start-up: the session clock starts with the client's first command, so samples do
            // not queue while the client gets ready. Sample 0 is repeated every 100 ms meanwhile.
            let sample0 = first.unwrap_or_default();
            match wait_first_command(s, &mut twin, &sample0, sent_ns, opts, say)? {
                FirstCommand::Applied(latency_ns) => {
                    last_cmd_k = Some(0);
                    pacer = Pacer::start(Duration::from_secs_f64(period_s));
                    if let Some(tx) = &opts.truth {
                        timing.latency_us = latency_ns as f64 / 1e3;
                        let _ = tx.try_send(truth(&twin, k, period_s, &smp, &out, timing));
                    }
                    twin.tick()?;
                    continue;
                }
                FirstCommand::Replaced(h) => return Ok(Some(h)),
                FirstCommand::None => {
                    say(&format!(
                        "{peer}: no first command within {:.1} s",
                        opts.idle_timeout_s
                    ));
                    return Ok(None);
                }
            }
        }
        // Take commands until the next deadline less the physics budget.
        let deadline = pacer.next_deadline_ns().saturating_sub(PHYSICS_BUDGET_NS);
        let mut got = false;
        if let Some(dac_v) = deferred.take() {
            s.report.late_commands += 1;
            s.apply(&mut twin, dac_v)?;
        }
        loop {
            let now = monotonic_ns();
            if now + 20_000 >= deadline {
                break;
            }
            let wait = Duration::from_nanos(deadline - now - 20_000);
            let Ok(Some((n, from))) = recv_within(s.sock, &mut buf, wait) else {
                break;
            };
            match s.incoming(&buf[..n], from, say) {
                Incoming::Command { seq, .. } if (seq as u64) + MAX_COMMAND_AGE_PERIODS < k => {
                    s.report.too_old += 1;
                }
                Incoming::Command { seq, dac_v }
                    if seq as u64 >= k && rng.random::<f64>() < opts.inject.late =>
                {
                    deferred = Some(dac_v);
                    last_cmd_k = Some(k);
                    zeroed = false;
                    got = true;
                    timing.latency_us = (monotonic_ns() - sent_ns) as f64 / 1e3;
                }
                Incoming::Command { seq, dac_v } => {
                    if (seq as u64) < k {
                        s.report.late_commands += 1;
                    }
                    s.apply(&mut twin, dac_v)?;
                    last_cmd_k = Some(k);
                    zeroed = false;
                    if seq as u64 >= k {
                        got = true;
                        timing.latency_us = (monotonic_ns() - sent_ns) as f64 / 1e3;
                    }
                }
                Incoming::Stop => {
                    twin.write_command(&Command { dac_v: 0.0 })?;
                    return Ok(None);
                }
                Incoming::Replace(..) | Incoming::Nothing => {}
            }
            if got {
                break;
            }
        }
        let since = k - last_cmd_k.unwrap_or(0);
        if since >= opts.watchdog_periods as u64 && !zeroed {
            twin.write_command(&Command { dac_v: 0.0 })?;
            zeroed = true;
            s.report.watchdog_trips += 1;
            s.send(&Frame::Watchdog {
                seq: k as u32,
                missed_periods: since as u32,
            });
            say(&format!(
                "{peer}: watchdog: no command for {since} periods ({:.0} ms); actuator 0 V",
                since as f64 * period_s * 1e3
            ));
        }
        if since >= idle_periods.max(1) {
            say(&format!(
                "{peer}: client silent for {:.1} s",
                opts.idle_timeout_s
            ));
            return Ok(None);
        }
        if let Some(tx) = &opts.truth {
            if !got {
                // No command for this sample within its period: the wait lasted this long.
                timing.missed = true;
                timing.latency_us = (monotonic_ns() - sent_ns) as f64 / 1e3;
            }
            let _ = tx.try_send(truth(&twin, k, period_s, &smp, &out, timing));
        }
        twin.tick()?;
    }
    Ok(None)
}

/// The emulator's truth at tick `k`: what it sampled, the tip (`out`, read with the sample: the
/// beam has not moved since), the command it holds and the actuator voltage it applies, the
/// shape every 10th tick, and its own `timing`: the wake-up's lateness against its tick grid
/// (`jitter_us`), sample sent → the client's command for it in (`latency_us`; for sample 0 from
/// its last repeat), `missed` when the wake-up missed its deadline or no command came within
/// the period (the wait's length is then the latency).
fn truth(
    twin: &TwinBackend,
    k: u64,
    period_s: f64,
    smp: &controller::Sample,
    out: &BeamOutputs,
    timing: hw::log::LoopTiming,
) -> hw::log::TickMessages {
    let t_s = k as f64 * period_s;
    let drive = twin.drive();
    hw::log::TickMessages {
        sample: hw::log::DaqSample {
            t_s,
            accel_v: smp.accel_v,
            pzt_sensor_v: smp.pzt_sensor_v,
            tip_accel_mps2: Some(out.tip_accel_mps2),
            tip_deflection_m: Some(out.tip_deflection_m),
            dac_held_v: None,
            device_seq: None,
        },
        command: hw::log::DaqCommand {
            t_s,
            dac_v: drive.dac_out_v,
            amp_v: Some(drive.amp_v),
            generator_v: None,
        },
        state: hw::log::ControllerState {
            t_s,
            law: "emulator (the client's law)".into(),
            filtered_v: None,
            sliding_v: None,
            ppf_v: None,
            state_norm: None,
            output_v: None,
        },
        timing: Some(timing),
        shape: k
            .is_multiple_of(10)
            .then(|| twin.shape())
            .flatten()
            .map(|sh| hw::log::TwinShape {
                t_s,
                segment_length_m: sh.segment_length_m,
                actuator_v: drive.amp_v,
                poses: sh.poses,
            }),
        extra: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_non_finite_command_is_applied_as_zero_volts_and_said_to_be() {
        // #16 item 1: one NaN command made `serve` stop ("beam state went non-finite").
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let (c, flagged) = device_command(bad);
            assert_eq!((c.dac_v, flagged), (0.0, true), "{bad}");
        }
        let (c, flagged) = device_command(-1.25);
        assert_eq!((c.dac_v, flagged), (-1.25, false));
    }
}
