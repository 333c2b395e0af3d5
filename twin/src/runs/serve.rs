//! `beamtwin serve`: the rig emulator. The twin, with its signal chain, behind the network-DAQ
//! protocol (`hw/PROTOCOL.md`), paced in real time at the configured sample period with
//! absolute deadlines. Its own watchdog drives the actuator to 0 V when no command has arrived
//! for `watchdog_periods` periods, and says so. Optional fault injection on the sample stream
//! (loss, reordering, duplicates, corruption) exercises the client's defences.

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use controller::Command;
use hw::protocol::{decode, encode, Frame};
use hw::realtime::{monotonic_ns, Pacer};
use hw::Backend;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::backend::TwinBackend;
use crate::model::excitation::Excitation;
use crate::model::{Beam, JointParams};

/// Faults injected into the sample stream (probabilities per sample).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Inject {
    /// Drop the sample.
    pub loss: f64,
    /// Hold it back and send it after the next one.
    pub reorder: f64,
    /// Send it twice.
    pub duplicate: f64,
    /// Flip a byte (the CRC catches it).
    pub corrupt: f64,
    /// Send a garbage datagram as well.
    pub garbage: f64,
    /// Seed.
    pub seed: u64,
}

impl Inject {
    /// Parse `loss=0.02,reorder=0.01,duplicate=0.01,corrupt=0.01,garbage=0.01,seed=3`.
    pub fn parse(spec: &str) -> Result<Self, TwinError> {
        let mut i = Inject::default();
        for part in spec.split(',').filter(|p| !p.is_empty()) {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| bad(part, "expected key=value"))?;
            let x: f64 = v.parse().map_err(|_| bad(part, "not a number"))?;
            let p = || {
                if (0.0..=1.0).contains(&x) {
                    Ok(x)
                } else {
                    Err(bad(part, "a probability in [0, 1]"))
                }
            };
            match k {
                "loss" => i.loss = p()?,
                "reorder" => i.reorder = p()?,
                "duplicate" => i.duplicate = p()?,
                "corrupt" => i.corrupt = p()?,
                "garbage" => i.garbage = p()?,
                "seed" => i.seed = x as u64,
                _ => {
                    return Err(bad(
                        part,
                        "keys: loss, reorder, duplicate, corrupt, garbage, seed",
                    ))
                }
            }
        }
        Ok(i)
    }
}

fn bad(part: &str, message: &str) -> TwinError {
    TwinError::Argument {
        name: "inject",
        message: format!("`{part}`: {message}"),
    }
}

/// Emulator settings.
#[derive(Debug, Clone, PartialEq)]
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
}

/// What one session did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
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
pub const CHANNELS: [&str; 5] = [
    "accel_v",
    "pzt_sensor_v",
    "tip_accel_mps2",
    "tip_deflection_m",
    "amp_v",
];

fn excitation_from(options: &str, cfg: &BeamConfig) -> Result<Excitation, TwinError> {
    for kv in options.split([',', ' ']).filter(|s| !s.is_empty()) {
        if let Some(spec) = kv.strip_prefix("excite=") {
            return Excitation::parse(spec, &cfg.excitation);
        }
    }
    Ok(Excitation::None)
}

/// Serve sessions until `opts.sessions` is reached (or forever). `say` hears every event.
pub fn serve(
    cfg: &BeamConfig,
    params: &JointParams,
    opts: &ServeOptions,
    mut say: impl FnMut(&str),
) -> Result<Vec<SessionReport>, TwinError> {
    let sock = UdpSocket::bind(&opts.listen).map_err(|e| TwinError::Argument {
        name: "listen",
        message: format!("cannot bind {}: {e}", opts.listen),
    })?;
    say(&format!(
        "listening on {} (sample period {} ms, watchdog {} periods)",
        sock.local_addr()
            .map_or(opts.listen.clone(), |a| a.to_string()),
        cfg.twin.tick_s * 1e3,
        opts.watchdog_periods
    ));
    let mut reports = Vec::new();
    let mut buf = [0u8; 2048];
    loop {
        if opts.sessions.is_some_and(|n| reports.len() as u32 >= n) {
            return Ok(reports);
        }
        sock.set_read_timeout(None).ok();
        let (n, peer) = sock.recv_from(&mut buf).map_err(|e| TwinError::Io {
            path: opts.listen.clone(),
            source: e,
        })?;
        let Ok(Frame::Hello { options, .. }) = decode(&buf[..n]) else {
            continue;
        };
        let excitation = match excitation_from(&options, cfg) {
            Ok(e) => e,
            Err(e) => {
                say(&format!("{peer}: refused: {e}"));
                continue;
            }
        };
        say(&format!(
            "{peer}: session start, excitation {}",
            excitation.label()
        ));
        let r = session(cfg, params, opts, &sock, peer, excitation, &mut say)?;
        say(&format!(
            "{peer}: session end: {} samples, {} commands ({} late, {} non-finite applied as 0 V), {} watchdog trips, {} missed ticks",
            r.samples, r.commands, r.late_commands, r.non_finite_commands, r.watchdog_trips, r.missed_ticks
        ));
        reports.push(r);
    }
}

/// Wait for the first COMMAND, repeating sample 0 every 100 ms; `None` on timeout, else whether
/// the command was non-finite (applied as 0 V).
fn wait_first_command(
    sock: &UdpSocket,
    peer: SocketAddr,
    twin: &mut TwinBackend,
    sample0: &[u8],
    opts: &ServeOptions,
) -> Result<Option<bool>, TwinError> {
    let until = monotonic_ns() + (opts.idle_timeout_s * 1e9) as u64;
    let mut buf = [0u8; 2048];
    let mut next_repeat = monotonic_ns() + 100_000_000;
    while monotonic_ns() < until {
        sock.set_read_timeout(Some(Duration::from_millis(10))).ok();
        if let Ok((n, from)) = sock.recv_from(&mut buf) {
            if from == peer {
                if let Ok(Frame::Command { dac_v, .. }) = decode(&buf[..n]) {
                    let (command, non_finite) = device_command(dac_v);
                    twin.write_command(&command)?;
                    return Ok(Some(non_finite));
                }
            }
        }
        if monotonic_ns() >= next_repeat {
            let _ = sock.send_to(sample0, peer);
            next_repeat += 100_000_000;
        }
    }
    Ok(None)
}

#[allow(clippy::too_many_arguments)]
fn session(
    cfg: &BeamConfig,
    params: &JointParams,
    opts: &ServeOptions,
    sock: &UdpSocket,
    peer: SocketAddr,
    excitation: Excitation,
    say: &mut impl FnMut(&str),
) -> Result<SessionReport, TwinError> {
    let period_s = cfg.twin.tick_s;
    let beam = Beam::with_params(cfg, cfg.twin.segments, params.clone())?;
    let mut twin = TwinBackend::new(beam, excitation)?;
    let config = encode(&Frame::Config {
        sample_period_ns: (period_s * 1e9).round() as u32,
        channels: CHANNELS.iter().map(|c| c.to_string()).collect(),
        device: format!("beamtwin serve {}", env!("CARGO_PKG_VERSION")),
    });
    let send = |b: &[u8]| {
        let _ = sock.send_to(b, peer);
    };
    send(&config);
    let mut rng = StdRng::seed_from_u64(opts.inject.seed);
    let mut held: Option<Vec<u8>> = None;
    let mut r = SessionReport::default();
    let mut pacer = Pacer::start(Duration::from_secs_f64(period_s));
    let t0 = monotonic_ns();
    let mut last_cmd_k: Option<u64> = None;
    let mut zeroed = false;
    let idle_periods = (opts.idle_timeout_s / period_s).ceil() as u64;
    let mut buf = [0u8; 2048];
    for k in 0u64.. {
        let s = twin.read_sample()?;
        let out = twin.beam().outputs();
        let values = vec![
            s.accel_v as f32,
            s.pzt_sensor_v as f32,
            out.tip_accel_mps2 as f32,
            out.tip_deflection_m as f32,
            twin.drive().amp_v as f32,
        ];
        // The physics for this sample ran before its deadline: wake on the deadline and send
        // at once, so the sample's timing is the wake-up's, not the physics step's.
        if k > 0 {
            let (_, missed) = pacer.wait();
            if missed {
                r.missed_ticks += 1;
            }
        }
        let frame = encode(&Frame::Sample {
            seq: k as u32,
            device_time_ns: monotonic_ns() - t0,
            values,
        });
        let first = (k == 0).then(|| frame.clone());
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
        r.samples += 1;
        if k == 0 {
            // Start-up: the session clock starts with the client's first command, so samples do
            // not queue while the client gets ready. Sample 0 is repeated every 100 ms meanwhile.
            let sample0 = first.unwrap_or_default();
            match wait_first_command(sock, peer, &mut twin, &sample0, opts)? {
                Some(non_finite) => {
                    r.commands += 1;
                    r.non_finite_commands += u64::from(non_finite);
                    last_cmd_k = Some(0);
                    pacer = Pacer::start(Duration::from_secs_f64(period_s));
                    twin.tick()?;
                    continue;
                }
                None => {
                    say(&format!(
                        "{peer}: no first command within {:.1} s",
                        opts.idle_timeout_s
                    ));
                    return Ok(r);
                }
            }
        }
        // Take commands until the next deadline less the physics budget.
        let deadline = pacer.next_deadline_ns().saturating_sub(PHYSICS_BUDGET_NS);
        let mut got = false;
        loop {
            let now = monotonic_ns();
            if now + 20_000 >= deadline {
                break;
            }
            sock.set_read_timeout(Some(Duration::from_nanos(deadline - now - 20_000)))
                .ok();
            match sock.recv_from(&mut buf) {
                Ok((n, from)) if from == peer => match decode(&buf[..n]) {
                    Ok(Frame::Command { seq, dac_v }) => {
                        if (seq as u64) < k {
                            r.late_commands += 1;
                        }
                        let (command, non_finite) = device_command(dac_v);
                        twin.write_command(&command)?;
                        r.non_finite_commands += u64::from(non_finite);
                        r.commands += 1;
                        last_cmd_k = Some(k);
                        zeroed = false;
                        if seq as u64 >= k {
                            got = true;
                        }
                    }
                    Ok(Frame::Stop { .. }) => {
                        twin.write_command(&Command { dac_v: 0.0 })?;
                        return Ok(r);
                    }
                    Ok(Frame::Hello { .. }) => {
                        // The client restarted: this session is over; it will re-handshake.
                        twin.write_command(&Command { dac_v: 0.0 })?;
                        return Ok(r);
                    }
                    _ => {}
                },
                Ok(_) => {}
                Err(_) => break,
            }
            if got {
                break;
            }
        }
        let since = k - last_cmd_k.unwrap_or(0);
        if since >= opts.watchdog_periods as u64 && !zeroed {
            twin.write_command(&Command { dac_v: 0.0 })?;
            zeroed = true;
            r.watchdog_trips += 1;
            send(&encode(&Frame::Watchdog {
                seq: k as u32,
                missed_periods: since as u32,
            }));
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
            return Ok(r);
        }
        twin.tick()?;
    }
    Ok(r)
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
