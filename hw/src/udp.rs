//! `udp://HOST:PORT`: the network-DAQ client ([`crate::protocol`], `hw/PROTOCOL.md`). The device
//! paces the loop: each sample frame is answered by one command frame. Lost, duplicated,
//! reordered, malformed and CRC-bad frames are counted and dropped; a missing sample is covered
//! by the hold-then-zero policy, and a device silent for too long ends the run with a clear error.

use std::net::UdpSocket;
use std::time::Duration;

use controller::{Command, Sample};

use crate::protocol::{decode, encode, DecodeError, Frame};
use crate::realtime::monotonic_ns;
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
}

impl Default for UdpOptions {
    fn default() -> Self {
        UdpOptions {
            device_options: String::new(),
            handshake_timeout: Duration::from_secs(2),
            hold_periods: 5,
            fail_after_periods: 250,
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
    /// Frames that failed to decode (other than CRC).
    pub malformed: u64,
    /// Frames with a bad CRC.
    pub crc_errors: u64,
    /// Periods covered by holding the last sample.
    pub stale_holds: u64,
    /// Periods covered by zeroed inputs.
    pub stale_zeros: u64,
    /// Watchdog reports from the device.
    pub watchdogs: u64,
}

/// The network-DAQ backend.
pub struct UdpDaq {
    sock: UdpSocket,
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
        let bind = if addr.starts_with("127.") || addr.starts_with("localhost") {
            "127.0.0.1:0"
        } else {
            "0.0.0.0:0"
        };
        let sock = UdpSocket::bind(bind).map_err(|e| backend_err(addr, e.to_string()))?;
        sock.connect(addr)
            .map_err(|e| backend_err(addr, format!("cannot reach the device: {e}")))?;
        let hello = encode(&Frame::Hello {
            client_id: std::process::id(),
            sample_period_ns: 0,
            options: opts.device_options.clone(),
        });
        let tries = 4u32;
        let per_try = opts.handshake_timeout / tries;
        let mut buf = [0u8; 2048];
        let mut config = None;
        'outer: for _ in 0..tries {
            let _ = sock.send(&hello);
            let until = monotonic_ns() + per_try.as_nanos() as u64;
            while monotonic_ns() < until {
                let left = Duration::from_nanos(until.saturating_sub(monotonic_ns()).max(1000));
                let _ = sock.set_read_timeout(Some(left));
                match sock.recv(&mut buf) {
                    Ok(n) => {
                        if let Ok(Frame::Config {
                            sample_period_ns,
                            channels,
                            ..
                        }) = decode(&buf[..n])
                        {
                            config = Some((sample_period_ns, channels));
                            break 'outer;
                        }
                    }
                    Err(_) => break,
                }
            }
        }
        let (period_ns, channels) = config.ok_or_else(|| {
            backend_err(
                addr,
                format!(
                    "no CONFIG reply within {:.1} s: is `beamtwin serve` (or the DAQ) listening there?",
                    opts.handshake_timeout.as_secs_f64()
                ),
            )
        })?;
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
            let _ = self
                .sock
                .set_read_timeout(Some(Duration::from_nanos(left.max(1000))));
            match self.sock.recv(&mut buf) {
                Ok(n) => match decode(&buf[..n]) {
                    Ok(Frame::Sample {
                        seq,
                        device_time_ns,
                        values,
                    }) => {
                        if self.accept(seq, device_time_ns, values) {
                            return Ok(self.last);
                        }
                    }
                    Ok(Frame::Watchdog { .. }) => self.stats.watchdogs += 1,
                    Ok(_) => {}
                    Err(DecodeError::Crc) => self.stats.crc_errors += 1,
                    Err(_) => self.stats.malformed += 1,
                },
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    break
                }
                // ECONNREFUSED after the device went away: treat as silence.
                Err(_) => std::thread::sleep(Duration::from_micros(200)),
            }
        }
        // No sample this period: hold, then zero, then give up — judged by wall-clock silence,
        // so the bound holds however long each empty wait took.
        self.missing_run += 1;
        self.missed_flag = true;
        let silent_s = self
            .last_arrival_ns
            .map_or(self.missing_run as f64 * self.period_s, |t| {
                (monotonic_ns() - t) as f64 * 1e-9
            });
        if silent_s > self.opts.fail_after_periods as f64 * self.period_s {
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
        let f = encode(&Frame::Command {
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
            generator_v: None,
        }
    }

    fn shutdown(&mut self) -> Result<(), HwError> {
        let _ = self.sock.send(&encode(&Frame::Stop { reason: 0 }));
        Ok(())
    }
}
