//! `udp://HOST:PORT`: the network-DAQ client ([`crate::protocol`], `hw/PROTOCOL.md`). The device
//! paces the loop: each sample frame is answered by one command frame. Lost, duplicated,
//! reordered, malformed, forged and replayed frames are counted and dropped; a missing sample is
//! covered by the hold-then-zero policy, and a device silent for too long ends the run with a
//! clear error. Without a rig key the client talks to loopback addresses only.

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::time::Duration;

use controller::{Command, Sample};

use crate::protocol::frame::v1;
use crate::protocol::{ClientHandshake, DecodeError, Frame, Key, Link};
use crate::realtime::{monotonic_ns, recv_within};
use crate::{Backend, HwError};

/// Client settings.
#[derive(Debug, Clone, PartialEq)]
pub struct UdpOptions {
    /// Free-text options for the device (the emulator reads `excite=…`).
    pub device_options: String,
    /// How long to wait for the device's CONFIG.
    pub handshake_timeout: Duration,
    /// Periods a missing sample is covered by repeating the last one …
    pub hold_periods: u32,
    /// … after which inputs read 0 V, until this many periods end the run.
    pub fail_after_periods: u32,
    /// The rig key ([`Key::NONE`]: none, loopback only).
    pub key: Key,
    /// Allow a non-loopback device without a key (anyone on the path can then drive it).
    pub insecure: bool,
}

impl Default for UdpOptions {
    fn default() -> Self {
        UdpOptions {
            device_options: String::new(),
            handshake_timeout: Duration::from_secs(2),
            hold_periods: 5,
            fail_after_periods: 250,
            key: Key::NONE,
            insecure: false,
        }
    }
}

/// What the link saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct LinkStats {
    /// Samples accepted.
    pub received: u64,
    /// Sequence numbers never seen.
    pub lost: u64,
    /// Repeats of an accepted sequence number.
    pub duplicates: u64,
    /// Samples older than the last accepted (arrived out of order).
    pub reordered: u64,
    /// Frames that failed to decode.
    pub malformed: u64,
    /// Frames whose tag did not verify (corrupted or forged).
    pub bad_tags: u64,
    /// Frames of another session.
    pub wrong_session: u64,
    /// Authentic frames whose counter was not new (replays).
    pub replayed: u64,
    /// Periods covered by holding the last sample.
    pub stale_holds: u64,
    /// Periods covered by zeroed inputs.
    pub stale_zeros: u64,
    /// Watchdog reports from the device.
    pub watchdogs: u64,
}

/// `addr` resolved once (the caller binds or connects to exactly these addresses, not to a
/// second resolution), and whether all of them are loopback. Without a key and without
/// `insecure`, anything but loopback is refused, saying why: anyone who can reach the port could
/// drive the amplifier. The one rule for the client and the device (`beamtwin serve`).
pub fn resolve_link_addr(
    addr: &str,
    key: &Key,
    insecure: bool,
) -> Result<(Vec<SocketAddr>, bool), String> {
    let (addrs, loopback) = resolve_addr(addr)?;
    if !loopback && key.is_none() && !insecure {
        return Err(format!(
            "`{addr}` is not a loopback address, and there is no --key-file: anyone who can reach it could drive the amplifier. \
             Make a key with `beamtwin keygen -o rig.key` and give the same --key-file to `serve` (or the device) and to `run`, \
             or pass --insecure on a network you trust"
        ));
    }
    Ok((addrs, loopback))
}

/// `addr` (`HOST:PORT`) resolved once, and whether every address it names is loopback (none:
/// not loopback). The one resolution behind the loopback rules of the link
/// ([`resolve_link_addr`]) and of the live port (`beamtwin … --live`).
pub fn resolve_addr(addr: &str) -> Result<(Vec<SocketAddr>, bool), String> {
    let addrs: Vec<SocketAddr> = addr
        .to_socket_addrs()
        .map_err(|e| format!("cannot resolve `{addr}`: {e}"))?
        .collect();
    let loopback = !addrs.is_empty() && addrs.iter().all(|a| a.ip().is_loopback());
    Ok((addrs, loopback))
}

/// The network-DAQ backend.
pub struct UdpDaq {
    sock: UdpSocket,
    link: Link,
    addr: String,
    period_s: f64,
    channels: Vec<String>,
    idx_accel: usize,
    idx_pzt: usize,
    opts: UdpOptions,
    last_seq: Option<u32>,
    last: Sample,
    last_values: Vec<f32>,
    missing_run: u32,
    missed_flag: bool,
    min_offset: Option<i128>,
    last_arrival_ns: Option<u64>,
    /// When the session was established (its CONFIG arrived): silence before the first
    /// sample is counted from here.
    connected_ns: u64,
    jitter_ns: u64,
    stats: LinkStats,
}

fn backend_err(addr: &str, message: impl Into<String>) -> HwError {
    HwError::Backend {
        backend: format!("udp://{addr}"),
        message: message.into(),
    }
}

impl UdpDaq {
    /// Open a session with the device at `addr` (`HOST:PORT`).
    pub fn connect(addr: &str, opts: UdpOptions) -> Result<Self, HwError> {
        let (targets, loopback) =
            resolve_link_addr(addr, &opts.key, opts.insecure).map_err(|m| backend_err(addr, m))?;
        // Bind in the target's family, and connect to the very addresses checked above (not a
        // second resolution, whose answer could differ).
        let v6 = targets.first().is_some_and(|a| a.is_ipv6());
        let bind = match (v6, loopback) {
            (false, true) => "127.0.0.1:0",
            (false, false) => "0.0.0.0:0",
            (true, true) => "[::1]:0",
            (true, false) => "[::]:0",
        };
        let sock = UdpSocket::bind(bind).map_err(|e| backend_err(addr, e.to_string()))?;
        sock.connect(&targets[..])
            .map_err(|e| backend_err(addr, format!("cannot reach the device: {e}")))?;
        let (link, period_ns, channels) = handshake(&sock, addr, &opts)?;
        let find = |name: &str| {
            channels.iter().position(|c| c == name).ok_or_else(|| {
                backend_err(
                    addr,
                    format!("the device has no `{name}` channel (it offers {channels:?})"),
                )
            })
        };
        if period_ns == 0 {
            return Err(backend_err(
                addr,
                "the device announced a zero sample period",
            ));
        }
        Ok(UdpDaq {
            idx_accel: find("accel_v")?,
            idx_pzt: find("pzt_sensor_v")?,
            sock,
            link,
            addr: addr.to_string(),
            period_s: period_ns as f64 * 1e-9,
            channels,
            opts,
            last_seq: None,
            last: Sample::default(),
            last_values: Vec::new(),
            missing_run: 0,
            missed_flag: false,
            min_offset: None,
            last_arrival_ns: None,
            connected_ns: monotonic_ns(),
            jitter_ns: 0,
            stats: LinkStats::default(),
        })
    }

    /// Link counters so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Channel names in sample order.
    pub fn channels(&self) -> &[String] {
        &self.channels
    }

    /// The last accepted sample's values (all channels, as the device sent them).
    pub fn last_values(&self) -> &[f32] {
        &self.last_values
    }

    /// The value of a named channel in the last accepted sample.
    pub fn channel(&self, name: &str) -> Option<f32> {
        let i = self.channels.iter().position(|c| c == name)?;
        self.last_values.get(i).copied()
    }

    /// Samples are judged by their sequence number (authenticated with them): a replayed one
    /// is a duplicate or reordered, and dropped.
    fn accept(&mut self, seq: u32, t_ns: u64, values: Vec<f32>) -> bool {
        if let Some(last) = self.last_seq {
            if seq == last {
                self.stats.duplicates += 1;
                return false;
            }
            if seq < last {
                self.stats.reordered += 1;
                return false;
            }
            self.stats.lost += (seq - last - 1) as u64;
            if seq - last > 1 {
                self.missed_flag = true;
            }
        }
        // Arrival jitter against the device's own clock: the transit offset (arrival − device
        // time) above its running minimum (the fastest transit seen is the reference).
        let now = monotonic_ns();
        let offset = now as i128 - t_ns as i128;
        let min = self.min_offset.map_or(offset, |m| m.min(offset));
        self.min_offset = Some(min);
        self.jitter_ns = (offset - min) as u64;
        let get = |i: usize| values.get(i).copied().unwrap_or(0.0) as f64;
        self.last = Sample {
            time_s: t_ns as f64 * 1e-9,
            accel_v: get(self.idx_accel),
            pzt_sensor_v: get(self.idx_pzt),
        };
        self.last_values = values;
        self.last_seq = Some(seq);
        self.stats.received += 1;
        self.missing_run = 0;
        self.last_arrival_ns = Some(now);
        true
    }
}

impl Backend for UdpDaq {
    fn sample_period_s(&self) -> f64 {
        self.period_s
    }

    fn read_sample(&mut self) -> Result<Sample, HwError> {
        self.missed_flag = false;
        // Wait up to 1.5 periods past the expected arrival (the first sample: 1 s).
        let wait_ns = if self.last_seq.is_none() {
            1_000_000_000
        } else {
            (1.5 * self.period_s * 1e9) as u64
        };
        let until = monotonic_ns() + wait_ns;
        let mut buf = [0u8; 2048];
        loop {
            let left = until.saturating_sub(monotonic_ns());
            if left == 0 {
                break;
            }
            match recv_within(&self.sock, &mut buf, Duration::from_nanos(left.max(1000))) {
                Ok(None) => break,
                Ok(Some((n, _))) => match self.link.open(&buf[..n]) {
                    Ok((
                        _,
                        Frame::Sample {
                            seq,
                            device_time_ns,
                            values,
                        },
                    )) => {
                        if self.accept(seq, device_time_ns, values) {
                            return Ok(self.last);
                        }
                    }
                    // Only the device's frame types; then the counter.
                    Ok((counter, f @ (Frame::Watchdog { .. } | Frame::Heartbeat { .. }))) => {
                        match self.link.fresh(counter) {
                            Err(_) => self.stats.replayed += 1,
                            Ok(()) if matches!(f, Frame::Watchdog { .. }) => {
                                self.stats.watchdogs += 1
                            }
                            Ok(()) => {}
                        }
                    }
                    Ok(_) => self.stats.malformed += 1,
                    Err(DecodeError::BadTag) => self.stats.bad_tags += 1,
                    Err(DecodeError::WrongSession { .. }) => self.stats.wrong_session += 1,
                    Err(_) => self.stats.malformed += 1,
                },
                // ECONNREFUSED after the device went away: treat as silence.
                Err(_) => std::thread::sleep(Duration::from_micros(200)),
            }
        }
        // No sample this period: hold, then zero, then give up — judged by wall-clock silence
        // since the last sample (or since the session began, before the first), so the bound
        // holds however long each empty wait took (#24 item 3: a device dead after CONFIG cost
        // 1 s per tick, 251 s in all, and was called "silent for 0.50 s").
        self.missing_run += 1;
        self.missed_flag = true;
        let since = self.last_arrival_ns.unwrap_or(self.connected_ns);
        let silent_s = monotonic_ns().saturating_sub(since) as f64 * 1e-9;
        let allowed_s = self.opts.fail_after_periods as f64 * self.period_s;
        // The first sample may take the first wait (1 s) to come.
        let allowed_s = match self.last_arrival_ns {
            Some(_) => allowed_s,
            None => allowed_s.max(1.0),
        };
        if silent_s >= allowed_s {
            return Err(backend_err(
                &self.addr,
                format!(
                    "the device has been silent for {silent_s:.2} s ({} empty periods) after sample {}; stopping",
                    self.missing_run,
                    self.last_seq.map_or("none".to_string(), |s| s.to_string())
                ),
            ));
        }
        self.last.time_s += self.period_s;
        if silent_s <= self.opts.hold_periods as f64 * self.period_s * 1.5 {
            self.stats.stale_holds += 1;
        } else {
            self.stats.stale_zeros += 1;
            self.last.accel_v = 0.0;
            self.last.pzt_sensor_v = 0.0;
        }
        Ok(self.last)
    }

    fn write_command(&mut self, command: &Command) -> Result<(), HwError> {
        let f = self.link.seal(&Frame::Command {
            seq: self.last_seq.unwrap_or(0),
            dac_v: command.dac_v as f32,
        });
        // A lost command is the device's watchdog's business; a send error is not fatal here.
        let _ = self.sock.send(&f);
        Ok(())
    }

    fn tick(&mut self) -> Result<(), HwError> {
        Ok(())
    }

    fn sample_timing(&self) -> Option<(u64, bool)> {
        Some((self.jitter_ns, self.missed_flag))
    }

    /// The emulator's truth channels, when the device sends them.
    fn probes(&self) -> crate::Probes {
        let f = |n: &str| self.channel(n).map(f64::from);
        crate::Probes {
            tip_accel_mps2: f("tip_accel_mps2"),
            tip_deflection_m: f("tip_deflection_m"),
            amp_v: f("amp_v"),
            generator_v: f("generator_v"),
            dac_held_v: f("dac_held_v"),
            device_seq: self.last_seq.map(u64::from),
        }
    }

    fn shutdown(&mut self) -> Result<(), HwError> {
        let stop = self.link.seal(&Frame::Stop { reason: 0 });
        let _ = self.sock.send(&stop);
        Ok(())
    }
}

/// HELLO until an authentic CONFIG arrives, or say why none did: a REFUSE's reason, a
/// version-1 device (probed once at the end), nothing listening, or silence.
fn handshake(
    sock: &UdpSocket,
    addr: &str,
    opts: &UdpOptions,
) -> Result<(Link, u32, Vec<String>), HwError> {
    let (client, hello) =
        ClientHandshake::start(&opts.key, std::process::id(), 0, &opts.device_options)?;
    let tries = 4u32;
    let per_try = opts.handshake_timeout / tries;
    let start = monotonic_ns();
    let mut buf = [0u8; 2048];
    let mut refusal: Option<String> = None;
    let mut refused_port = false;
    let mut bad_config = false;
    for _ in 0..tries {
        let _ = sock.send(&hello);
        let until = monotonic_ns() + per_try.as_nanos() as u64;
        while monotonic_ns() < until {
            let left = Duration::from_nanos(until.saturating_sub(monotonic_ns()).max(1000));
            match recv_within(sock, &mut buf, left) {
                Ok(None) => break,
                Ok(Some((n, _))) => {
                    let b = &buf[..n];
                    if let Ok((link, c)) = client.finish(b) {
                        return Ok((link, c.sample_period_ns, c.channels));
                    }
                    // A version-1 frame here is only a hint (anyone can forge one): the probe
                    // below confirms a version-1 device.
                    if let Some(r) = ClientHandshake::refusal(b) {
                        refusal = Some(r);
                    } else if crate::protocol::parse(b)
                        .is_ok_and(|s| s.header.kind == crate::protocol::kind::CONFIG)
                    {
                        bad_config = true;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
                    // Nothing listens there (ICMP port unreachable): wait out this try.
                    refused_port = true;
                    std::thread::sleep(Duration::from_nanos(
                        until.saturating_sub(monotonic_ns()).min(50_000_000),
                    ));
                }
                Err(_) => break,
            }
        }
    }
    let waited_s = (monotonic_ns() - start) as f64 * 1e-9;
    if let Some(r) = refusal {
        return Err(backend_err(
            addr,
            format!("the device refused the session (its reason, unauthenticated): {r}"),
        ));
    }
    if bad_config {
        return Err(backend_err(
            addr,
            format!(
                "a CONFIG came back that does not authenticate under this key (id {}): the device holds another key, or someone else answered",
                opts.key.id_hex()
            ),
        ));
    }
    if refused_port {
        return Err(backend_err(
            addr,
            format!("nothing listens there (port unreachable for {waited_s:.1} s): is `beamtwin serve` (or the DAQ) running?"),
        ));
    }
    // Silence: perhaps a device that speaks only version 1 and ignores version-2 frames.
    let _ = sock.send(&v1::hello(std::process::id()));
    let until = monotonic_ns() + 300_000_000;
    while monotonic_ns() < until {
        let left = Duration::from_nanos(until.saturating_sub(monotonic_ns()).max(1000));
        match recv_within(sock, &mut buf, left) {
            Ok(Some((n, _))) if v1::is_frame(&buf[..n]) => {
                let _ = sock.send(&v1::stop());
                return Err(backend_err(
                    addr,
                    "the device speaks protocol version 1 only; this beamtwin speaks version 2 (hw/PROTOCOL.md): \
                     update the device's firmware (or run `beamtwin serve` from this version)",
                ));
            }
            Ok(Some(_)) => {}
            Ok(None) | Err(_) => break,
        }
    }
    Err(backend_err(
        addr,
        format!(
            "no CONFIG reply within {waited_s:.1} s: is `beamtwin serve` (or the DAQ) listening there?"
        ),
    ))
}
