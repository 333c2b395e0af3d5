//! The authenticated session, I/O-free. A client's [`ClientHandshake`] makes a HELLO with a fresh
//! nonce, tagged with the rig key; the device's [`DeviceHandshake`] checks it (tag, a nonce never
//! seen before) and answers with a CONFIG that echoes the client's nonce and carries its own.
//! Both sides then derive the session keys (one per direction) from the rig key, the two nonces
//! and the session id, and every later frame goes through a [`Link`]: tagged with the sender's
//! direction key, numbered by a
//! per-sender counter, and accepted only if the session id, the tag and a counter above the
//! last accepted all check — so a frame from an earlier session, a forged one and a replayed
//! one are all refused, and counted by the caller.

use std::collections::{HashSet, VecDeque};

use super::frame::{kind, open_with, parse, seal, DecodeError, Frame};
use super::key::Nonce;
use super::key::{hex, random, Key};
use crate::HwError;

/// One side of an established session.
#[derive(Debug, Clone)]
pub struct Link {
    send_key: Key,
    recv_key: Key,
    session: u32,
    sent: u64,
    last_received: u64,
}

impl Link {
    fn new(send_key: Key, recv_key: Key, session: u32) -> Self {
        Link {
            send_key,
            recv_key,
            session,
            sent: 0,
            last_received: 0,
        }
    }

    /// The session id.
    pub fn session(&self) -> u32 {
        self.session
    }

    /// Frame → datagram, with this side's next counter.
    pub fn seal(&mut self, frame: &Frame) -> Vec<u8> {
        self.sent += 1;
        seal(frame, self.session, self.sent, &self.send_key)
    }

    /// Datagram → (counter, frame), if it belongs to this session and its tag verifies. Does
    /// not judge freshness: see [`Link::fresh`].
    pub fn open(&self, bytes: &[u8]) -> Result<(u64, Frame), DecodeError> {
        let s = parse(bytes)?;
        if s.header.session != self.session {
            return Err(DecodeError::WrongSession {
                got: s.header.session,
                expected: self.session,
            });
        }
        if !s.verify(&self.recv_key) {
            return Err(DecodeError::BadTag);
        }
        Ok((s.header.counter, s.frame()?))
    }

    /// Accept `counter` if it is above every counter accepted so far.
    pub fn fresh(&mut self, counter: u64) -> Result<(), DecodeError> {
        if counter <= self.last_received {
            return Err(DecodeError::Replayed {
                counter,
                last: self.last_received,
            });
        }
        self.last_received = counter;
        Ok(())
    }

    /// [`Link::open`] and [`Link::fresh`]: the frame, if it is authentic and new.
    pub fn receive(&mut self, bytes: &[u8]) -> Result<Frame, DecodeError> {
        let (counter, frame) = self.open(bytes)?;
        self.fresh(counter)?;
        Ok(frame)
    }
}

/// What the device's CONFIG announced.
#[derive(Debug, Clone, PartialEq)]
pub struct Configured {
    /// Sample period (ns).
    pub sample_period_ns: u32,
    /// Channel names in sample order.
    pub channels: Vec<String>,
    /// The device's description.
    pub device: String,
}

/// The client's half of the handshake.
#[derive(Debug, Clone)]
pub struct ClientHandshake {
    key: Key,
    nonce: Nonce,
}

impl ClientHandshake {
    /// A fresh nonce and the HELLO carrying it, tagged with `key` ([`Key::NONE`]: no key).
    pub fn start(
        key: &Key,
        client_id: u32,
        sample_period_ns: u32,
        options: &str,
    ) -> Result<(Self, Vec<u8>), HwError> {
        if options.len() > 255 {
            return Err(HwError::Backend {
                backend: "udp".into(),
                message: format!(
                    "device options are {} bytes; a HELLO carries at most 255",
                    options.len()
                ),
            });
        }
        let nonce: Nonce = random()?;
        let hello = seal(
            &Frame::Hello {
                client_id,
                sample_period_ns,
                client_nonce: nonce,
                key_id: key.id(),
                options: options.to_string(),
            },
            0,
            0,
            key,
        );
        Ok((
            ClientHandshake {
                key: key.clone(),
                nonce,
            },
            hello,
        ))
    }

    /// The device's answer → the session, if it is a CONFIG for this HELLO whose tag verifies
    /// under the session key (so the device holds the same rig key).
    pub fn finish(&self, bytes: &[u8]) -> Result<(Link, Configured), DecodeError> {
        let s = parse(bytes)?;
        if s.header.kind != kind::CONFIG {
            return Err(DecodeError::Payload("config"));
        }
        let Frame::Config {
            sample_period_ns,
            channels,
            device,
            client_nonce,
            device_nonce,
        } = s.frame()?
        else {
            return Err(DecodeError::Payload("config"));
        };
        if client_nonce != self.nonce || s.header.session == 0 {
            return Err(DecodeError::BadTag);
        }
        let (up, down) = self
            .key
            .session_keys(&self.nonce, &device_nonce, s.header.session);
        if !s.verify(&down) {
            return Err(DecodeError::BadTag);
        }
        let mut link = Link::new(up, down, s.header.session);
        link.fresh(s.header.counter)?;
        Ok((
            link,
            Configured {
                sample_period_ns,
                channels,
                device,
            },
        ))
    }

    /// The reason in a device's REFUSE, if `bytes` are one. REFUSE frames authenticate nothing
    /// (the public no-key): show the reason, do not act on it beyond giving up in time.
    pub fn refusal(bytes: &[u8]) -> Option<String> {
        match open_with(bytes, &Key::NONE) {
            // Shown to an operator: no control characters (terminal escapes) from the network.
            Ok((_, Frame::Refuse { reason })) => Some(
                reason
                    .chars()
                    .map(|c| if c.is_control() { '?' } else { c })
                    .collect(),
            ),
            _ => None,
        }
    }
}

/// A HELLO the device accepted.
#[derive(Debug, Clone, PartialEq)]
pub struct HelloAccepted {
    /// The client's id.
    pub client_id: u32,
    /// The period it asked for (0: the device's).
    pub sample_period_ns: u32,
    /// Its device options.
    pub options: String,
    client_nonce: Nonce,
}

/// Why a datagram did not open a session.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HelloError {
    /// Not a HELLO at all (garbage, another frame type): drop and count it.
    Ignore(DecodeError),
    /// A HELLO refused: tell the peer (a REFUSE frame) and the operator why.
    Refuse(String),
}

/// How many HELLO nonces the device remembers to refuse their replay.
pub const REMEMBERED_NONCES: usize = 4096;

/// The device's half of the handshake: its key and the nonces it has seen.
#[derive(Debug, Clone)]
pub struct DeviceHandshake {
    key: Key,
    seen: VecDeque<Nonce>,
    seen_set: HashSet<Nonce>,
}

impl DeviceHandshake {
    /// A device holding `key` ([`Key::NONE`]: no key).
    pub fn new(key: Key) -> Self {
        DeviceHandshake {
            key,
            seen: VecDeque::new(),
            seen_set: HashSet::new(),
        }
    }

    /// Check a datagram as a HELLO.
    pub fn accept_hello(&mut self, bytes: &[u8]) -> Result<HelloAccepted, HelloError> {
        let s = match parse(bytes) {
            Ok(s) => s,
            // Answered only for a whole, valid version-1 frame: a few bytes with a version
            // byte must not buy a longer answer to a forged source address.
            Err(DecodeError::Version(1)) if super::frame::v1::is_frame(bytes) => {
                return Err(HelloError::Refuse(
                    "the peer speaks protocol version 1; this device speaks version 2 (hw/PROTOCOL.md): upgrade it".into(),
                ))
            }
            Err(e) => return Err(HelloError::Ignore(e)),
        };
        if s.header.kind != kind::HELLO {
            return Err(HelloError::Ignore(DecodeError::Payload("hello")));
        }
        let Frame::Hello {
            client_id,
            sample_period_ns,
            client_nonce,
            key_id,
            options,
        } = s.frame().map_err(HelloError::Ignore)?
        else {
            return Err(HelloError::Ignore(DecodeError::Payload("hello")));
        };
        if !s.verify(&self.key) {
            let reason = if key_id == [0; 8] && s.verify(&Key::NONE) {
                "the client has no key and this device requires one: give `run` the device's --key-file".to_string()
            } else if self.key.is_none() {
                format!(
                    "the client tags with key id {} but this device has no key: start it with that --key-file",
                    hex(&key_id)
                )
            } else if key_id != self.key.id() {
                format!(
                    "the client's key (id {}) is not this device's (id {})",
                    hex(&key_id),
                    self.key.id_hex()
                )
            } else {
                "HELLO failed authentication (forged or corrupted)".to_string()
            };
            return Err(HelloError::Refuse(reason));
        }
        if !self.seen_set.insert(client_nonce) {
            return Err(HelloError::Refuse(
                "replayed HELLO (its nonce opened a session before)".into(),
            ));
        }
        self.seen.push_back(client_nonce);
        if self.seen.len() > REMEMBERED_NONCES {
            if let Some(old) = self.seen.pop_front() {
                self.seen_set.remove(&old);
            }
        }
        Ok(HelloAccepted {
            client_id,
            sample_period_ns,
            options,
            client_nonce,
        })
    }

    /// Open the session `hello` asked for: a fresh nonce and session id, the session key, and
    /// the CONFIG to send (the link's first frame).
    pub fn start_session(
        &self,
        hello: &HelloAccepted,
        sample_period_ns: u32,
        channels: &[&str],
        device: &str,
    ) -> Result<(Link, Vec<u8>), HwError> {
        let device_nonce: Nonce = random()?;
        let session = u32::from_le_bytes(random::<4>()?).max(1);
        let (up, down) = self
            .key
            .session_keys(&hello.client_nonce, &device_nonce, session);
        let mut link = Link::new(down, up, session);
        let config = link.seal(&Frame::Config {
            sample_period_ns,
            channels: channels.iter().map(|c| c.to_string()).collect(),
            device: device.to_string(),
            client_nonce: hello.client_nonce,
            device_nonce,
        });
        Ok((link, config))
    }

    /// A REFUSE frame carrying `reason` (cut to 255 bytes by the codec; tagged with the public
    /// no-key: informational only).
    pub fn refuse(reason: &str) -> Vec<u8> {
        seal(
            &Frame::Refuse {
                reason: reason.to_string(),
            },
            0,
            0,
            &Key::NONE,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(b: u8) -> Key {
        Key::from_hex(&format!("{b:02x}").repeat(32)).unwrap()
    }

    fn session(client_key: &Key, device_key: &Key) -> Result<(Link, Link), String> {
        let (c, hello) = ClientHandshake::start(client_key, 1, 0, "").unwrap();
        let mut d = DeviceHandshake::new(device_key.clone());
        let h = d.accept_hello(&hello).map_err(|e| format!("{e:?}"))?;
        let (dl, config) = d.start_session(&h, 2_000_000, &["accel_v"], "t").unwrap();
        let (cl, cfg) = c.finish(&config).map_err(|e| e.to_string())?;
        assert_eq!(cfg.channels, vec!["accel_v".to_string()]);
        Ok((cl, dl))
    }

    #[test]
    fn a_keyed_session_carries_frames_both_ways_and_refuses_replays() {
        let (mut c, mut d) = session(&key(1), &key(1)).unwrap();
        for k in 0..5u32 {
            let s = d.seal(&Frame::Sample {
                seq: k,
                device_time_ns: 0,
                values: vec![0.5],
            });
            assert!(matches!(c.receive(&s), Ok(Frame::Sample { seq, .. }) if seq == k));
            let cmd = c.seal(&Frame::Command { seq: k, dac_v: 1.0 });
            assert!(d.receive(&cmd).is_ok());
            assert!(matches!(d.receive(&cmd), Err(DecodeError::Replayed { .. })));
        }
    }

    #[test]
    fn a_frame_sent_back_to_its_sender_does_not_verify() {
        let (mut c, mut d) = session(&key(1), &key(1)).unwrap();
        let sample = d.seal(&Frame::Sample {
            seq: 0,
            device_time_ns: 0,
            values: vec![],
        });
        assert_eq!(d.receive(&sample), Err(DecodeError::BadTag));
        let cmd = c.seal(&Frame::Command { seq: 0, dac_v: 1.0 });
        assert_eq!(c.receive(&cmd), Err(DecodeError::BadTag));
        assert!(d.receive(&cmd).is_ok());
    }

    #[test]
    fn nothing_from_another_session_or_key_verifies() {
        let (mut c1, mut d1) = session(&key(1), &key(1)).unwrap();
        let (mut c2, _d2) = session(&key(1), &key(1)).unwrap();
        // A command of session 2 (same rig key) shown to session 1's device.
        let cmd2 = c2.seal(&Frame::Command { seq: 0, dac_v: 9.0 });
        assert!(matches!(
            d1.receive(&cmd2),
            Err(DecodeError::WrongSession { .. })
        ));
        // The same, with session 1's id patched in: the tag fails.
        let mut forged = cmd2.clone();
        forged[8..12].copy_from_slice(&d1.session().to_le_bytes());
        assert_eq!(d1.receive(&forged), Err(DecodeError::BadTag));
        // A fresh counter on an old frame: the tag fails.
        let cmd1 = c1.seal(&Frame::Command { seq: 0, dac_v: 1.0 });
        d1.receive(&cmd1).unwrap();
        let mut bumped = cmd1.clone();
        bumped[12] = 200;
        assert_eq!(d1.receive(&bumped), Err(DecodeError::BadTag));
    }

    #[test]
    fn the_device_says_why_a_hello_is_refused() {
        let why = |c: &Key, d: &Key| session(c, d).unwrap_err();
        assert!(why(&Key::NONE, &key(1)).contains("has no key"));
        assert!(why(&key(1), &Key::NONE).contains("this device has no key"));
        assert!(why(&key(1), &key(2)).contains("is not this device's"));
        assert!(session(&Key::NONE, &Key::NONE).is_ok());
        // A replayed HELLO.
        let (_, hello) = ClientHandshake::start(&key(1), 1, 0, "").unwrap();
        let mut d = DeviceHandshake::new(key(1));
        assert!(d.accept_hello(&hello).is_ok());
        assert!(
            matches!(d.accept_hello(&hello), Err(HelloError::Refuse(r)) if r.contains("replayed"))
        );
        // A version-1 peer.
        assert!(matches!(
            d.accept_hello(&super::super::frame::v1::hello(3)),
            Err(HelloError::Refuse(r)) if r.contains("version 1")
        ));
        // Garbage is ignored, not answered.
        assert!(matches!(
            d.accept_hello(b"garbage"),
            Err(HelloError::Ignore(_))
        ));
        // Five bytes with a version byte get no answer.
        assert!(matches!(
            d.accept_hello(b"BTDQ\x01"),
            Err(HelloError::Ignore(_))
        ));
        // A REFUSE reads back, cut to 255 bytes, without control characters.
        let r = DeviceHandshake::refuse(&"x".repeat(400));
        assert_eq!(ClientHandshake::refusal(&r).map(|s| s.len()), Some(255));
        let r = DeviceHandshake::refuse("busy\x1b[2J");
        assert_eq!(ClientHandshake::refusal(&r).as_deref(), Some("busy?[2J"));
        // Over-long options are refused at the client, not cut.
        assert!(ClientHandshake::start(&key(1), 1, 0, &"o".repeat(256)).is_err());
    }

    #[test]
    fn a_config_for_another_hello_or_from_another_key_is_not_accepted() {
        let (c, hello) = ClientHandshake::start(&key(1), 1, 0, "").unwrap();
        let (other, other_hello) = ClientHandshake::start(&key(1), 2, 0, "").unwrap();
        let mut d = DeviceHandshake::new(key(1));
        let h = d.accept_hello(&other_hello).unwrap();
        let (_, config) = d.start_session(&h, 2_000_000, &["a"], "t").unwrap();
        assert_eq!(c.finish(&config).err(), Some(DecodeError::BadTag));
        assert!(other.finish(&config).is_ok());
        // A device with the wrong key answering our HELLO (it cannot, but suppose it tried).
        let mut wrong = DeviceHandshake::new(key(2));
        let _ = wrong.accept_hello(&hello);
        let forged_h = DeviceHandshake::new(key(1)).accept_hello(&hello).unwrap();
        let (_, config) = wrong
            .start_session(&forged_h, 2_000_000, &["a"], "t")
            .unwrap();
        assert_eq!(c.finish(&config).err(), Some(DecodeError::BadTag));
    }

    proptest::proptest! {
        #[test]
        fn mutated_handshakes_and_frames_never_panic_and_never_open_a_forged_session(
            idx in proptest::collection::vec(0usize..400, 1..4),
            bits in proptest::collection::vec(0u8..8, 1..4),
            cut in 0usize..400,
        ) {
            let k = key(7);
            let (c, hello) = ClientHandshake::start(&k, 1, 0, "excite=tap").unwrap();
            let mut d = DeviceHandshake::new(k.clone());
            // Flip bits at the positions (a bit flipped twice is flipped back: then flip one more).
            let flip = |b: &[u8]| {
                let mut out = b.to_vec();
                for (i, bit) in idx.iter().zip(&bits) {
                    let j = i % out.len();
                    out[j] ^= 1 << bit;
                }
                if out == b {
                    out[0] ^= 1;
                }
                out
            };
            // A damaged HELLO is refused or ignored, never accepted.
            proptest::prop_assert!(d.accept_hello(&flip(&hello)).is_err());
            let _ = d.accept_hello(&hello[..cut.min(hello.len() - 1)]);
            let h = DeviceHandshake::new(k.clone()).accept_hello(&hello).unwrap();
            let (mut dl, config) = d.start_session(&h, 2_000_000, &["accel_v", "pzt_sensor_v"], "t").unwrap();
            proptest::prop_assert!(c.finish(&flip(&config)).is_err());
            let _ = c.finish(&config[..cut.min(config.len() - 1)]);
            let (mut cl, _) = c.finish(&config).unwrap();
            let cmd = cl.seal(&Frame::Command { seq: 3, dac_v: 2.0 });
            proptest::prop_assert!(dl.receive(&flip(&cmd)).is_err());
            let _ = dl.receive(&cmd[..cut.min(cmd.len() - 1)]);
            proptest::prop_assert!(dl.receive(&cmd).is_ok());
        }
    }
}
