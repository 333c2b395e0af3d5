//! Frames of protocol version 2 and their byte layout: [`seal`] turns a [`Frame`] into a
//! tagged datagram, [`parse`] splits a datagram into header, payload and tag (checking size,
//! magic, version, length and type), [`Sealed::verify`] checks the tag under a key and
//! [`Sealed::frame`] decodes the payload — never a panic, whatever the bytes (property-tested).
//! [`v1`] knows just enough of version 1 to recognise an old peer.

use hmac::Mac;

use super::key::{Key, Nonce};

/// Frame magic, "BTDQ".
pub const MAGIC: [u8; 4] = *b"BTDQ";
/// Protocol version this code speaks.
pub const VERSION: u8 = 2;
/// Header bytes before the payload: magic, version, type, length, session, counter.
pub const HEADER_LEN: usize = 20;
/// Tag bytes after the payload: HMAC-SHA-256 truncated to 128 bits.
pub const TAG_LEN: usize = 16;
/// Largest payload accepted.
pub const MAX_PAYLOAD: usize = 1024;

/// Frame type codes.
pub mod kind {
    /// Client → device: open a session.
    pub const HELLO: u8 = 0x01;
    /// Device → client: the session's sample period, channels and nonce.
    pub const CONFIG: u8 = 0x02;
    /// Device → client: one sample of every channel.
    pub const SAMPLE: u8 = 0x10;
    /// Client → device: the actuator command answering a sample.
    pub const COMMAND: u8 = 0x20;
    /// Either way: liveness.
    pub const HEARTBEAT: u8 = 0x30;
    /// Client → device: end the session, actuator to 0 V.
    pub const STOP: u8 = 0x40;
    /// Device → client: the watchdog zeroed the actuator.
    pub const WATCHDOG: u8 = 0x41;
    /// Device → client: a HELLO was refused (busy, no key, wrong key, replay), with the reason.
    pub const REFUSE: u8 = 0x50;
}

/// A frame type code's name, `None` for an unknown code: the one list of valid codes.
fn kind_name(code: u8) -> Option<&'static str> {
    Some(match code {
        kind::HELLO => "hello",
        kind::CONFIG => "config",
        kind::SAMPLE => "sample",
        kind::COMMAND => "command",
        kind::HEARTBEAT => "heartbeat",
        kind::STOP => "stop",
        kind::WATCHDOG => "watchdog",
        kind::REFUSE => "refuse",
        _ => return None,
    })
}

/// One protocol frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    /// Open a session; `options` is free text for the device (the emulator reads an
    /// excitation, e.g. `excite=tap:0.01`).
    Hello {
        /// Client identifier.
        client_id: u32,
        /// Requested sample period (ns); 0 = the device's default.
        sample_period_ns: u32,
        /// The client's fresh nonce.
        client_nonce: Nonce,
        /// Which key the client tags with ([`Key::id`]; all zero: no key).
        key_id: [u8; 8],
        /// Device options.
        options: String,
    },
    /// The session's configuration.
    Config {
        /// Sample period (ns).
        sample_period_ns: u32,
        /// Channel names in sample order (`accel_v`, `pzt_sensor_v`, …).
        channels: Vec<String>,
        /// Free text describing the device.
        device: String,
        /// The HELLO's nonce, echoed: this CONFIG answers that HELLO and no other.
        client_nonce: Nonce,
        /// The device's fresh nonce.
        device_nonce: Nonce,
    },
    /// One sample.
    Sample {
        /// Sequence number, +1 per sample period.
        seq: u32,
        /// Device clock at sampling (ns).
        device_time_ns: u64,
        /// Channel values in `Config` order.
        values: Vec<f32>,
    },
    /// An actuator command.
    Command {
        /// The sample it answers.
        seq: u32,
        /// D/A volts.
        dac_v: f32,
    },
    /// Liveness.
    Heartbeat {
        /// Sender's sequence.
        seq: u32,
        /// Sender's clock (ns).
        time_ns: u64,
    },
    /// End the session.
    Stop {
        /// 0 normal, 1 error, 2 signal.
        reason: u8,
    },
    /// The device's watchdog zeroed the actuator.
    Watchdog {
        /// Last sample sequence.
        seq: u32,
        /// Periods without a command.
        missed_periods: u32,
    },
    /// A refused HELLO. Tagged with the public no-key, so it authenticates nothing: a client
    /// shows the reason and goes on trying until its handshake times out.
    Refuse {
        /// Why, for the operator.
        reason: String,
    },
}

/// Why bytes are not an acceptable frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Fewer bytes than a header and tag.
    #[error("frame too short: {0} bytes")]
    TooShort(usize),
    /// Not "BTDQ".
    #[error("bad magic")]
    BadMagic,
    /// Another protocol version.
    #[error("protocol version {0} (this side speaks version 2)")]
    Version(u8),
    /// Length field disagrees with the datagram.
    #[error("length field {declared} but {actual} payload bytes")]
    Length {
        /// From the header.
        declared: usize,
        /// In the datagram.
        actual: usize,
    },
    /// Unknown type code.
    #[error("unknown frame type 0x{0:02x}")]
    UnknownType(u8),
    /// The tag does not verify under the session's key (forged, corrupted, or another key).
    #[error("authentication tag does not verify")]
    BadTag,
    /// The frame belongs to another session.
    #[error("session {got:08x}, not this session's {expected:08x}")]
    WrongSession {
        /// In the header.
        got: u32,
        /// This link's.
        expected: u32,
    },
    /// The counter is not above the last one accepted: a replay (or a late duplicate).
    #[error("counter {counter} not above {last}: replayed or stale")]
    Replayed {
        /// In the header.
        counter: u64,
        /// The last accepted.
        last: u64,
    },
    /// The payload does not parse as its type.
    #[error("malformed {0} payload")]
    Payload(&'static str),
}

/// The authenticated header fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Frame type code ([`kind`]).
    pub kind: u8,
    /// Session id (0 before a session: HELLO, REFUSE).
    pub session: u32,
    /// The sender's frame counter in this session (1, 2, …; 0 before a session).
    pub counter: u64,
}

/// A datagram split into its parts, tag not yet checked.
#[derive(Debug, Clone, Copy)]
pub struct Sealed<'a> {
    /// The header.
    pub header: Header,
    authenticated: &'a [u8],
    payload: &'a [u8],
    tag: &'a [u8],
}

struct Writer(Vec<u8>);

impl Writer {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn bytes(&mut self, b: &[u8]) {
        self.0.extend_from_slice(b);
    }
    /// A count byte, then at most 32 items (the mirror of [`Reader::list`]).
    fn list<T>(&mut self, items: &[T], mut item: impl FnMut(&mut Self, &T)) {
        let n = items.len().min(32);
        self.u8(n as u8);
        for x in &items[..n] {
            item(self, x);
        }
    }
    fn str(&mut self, s: &str) {
        let b = s.as_bytes();
        // At most 255 bytes, cut on a character boundary.
        let mut n = b.len().min(255);
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        self.u8(n as u8);
        self.0.extend_from_slice(&b[..n]);
    }
}

struct Reader<'a> {
    b: &'a [u8],
    what: &'static str,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if self.b.len() < n {
            return Err(DecodeError::Payload(self.what));
        }
        let (h, t) = self.b.split_at(n);
        self.b = t;
        Ok(h)
    }
    fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, DecodeError> {
        let t = self.take(4)?;
        Ok(u32::from_le_bytes([t[0], t[1], t[2], t[3]]))
    }
    fn u64(&mut self) -> Result<u64, DecodeError> {
        let t = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(t);
        Ok(u64::from_le_bytes(a))
    }
    fn f32(&mut self) -> Result<f32, DecodeError> {
        let t = self.take(4)?;
        Ok(f32::from_le_bytes([t[0], t[1], t[2], t[3]]))
    }
    fn array<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }
    /// A count byte, then that many items.
    fn list<T>(
        &mut self,
        mut item: impl FnMut(&mut Self) -> Result<T, DecodeError>,
    ) -> Result<Vec<T>, DecodeError> {
        let n = self.u8()? as usize;
        (0..n).map(|_| item(self)).collect()
    }
    fn str(&mut self) -> Result<String, DecodeError> {
        let n = self.u8()? as usize;
        let b = self.take(n)?;
        String::from_utf8(b.to_vec()).map_err(|_| DecodeError::Payload(self.what))
    }
    fn end(&self) -> Result<(), DecodeError> {
        if self.b.is_empty() {
            Ok(())
        } else {
            Err(DecodeError::Payload(self.what))
        }
    }
}

impl Frame {
    fn code(&self) -> u8 {
        match self {
            Frame::Hello { .. } => kind::HELLO,
            Frame::Config { .. } => kind::CONFIG,
            Frame::Sample { .. } => kind::SAMPLE,
            Frame::Command { .. } => kind::COMMAND,
            Frame::Heartbeat { .. } => kind::HEARTBEAT,
            Frame::Stop { .. } => kind::STOP,
            Frame::Watchdog { .. } => kind::WATCHDOG,
            Frame::Refuse { .. } => kind::REFUSE,
        }
    }

    fn payload(&self) -> Vec<u8> {
        let mut p = Writer(Vec::with_capacity(64));
        match self {
            Frame::Hello {
                client_id,
                sample_period_ns,
                client_nonce,
                key_id,
                options,
            } => {
                p.u32(*client_id);
                p.u32(*sample_period_ns);
                p.bytes(client_nonce);
                p.bytes(key_id);
                p.str(options);
            }
            Frame::Config {
                sample_period_ns,
                channels,
                device,
                client_nonce,
                device_nonce,
            } => {
                p.u32(*sample_period_ns);
                p.list(channels, |p, c| p.str(c));
                p.str(device);
                p.bytes(client_nonce);
                p.bytes(device_nonce);
            }
            Frame::Sample {
                seq,
                device_time_ns,
                values,
            } => {
                p.u32(*seq);
                p.u64(*device_time_ns);
                p.list(values, |p, v| p.f32(*v));
            }
            Frame::Command { seq, dac_v } => {
                p.u32(*seq);
                p.f32(*dac_v);
            }
            Frame::Heartbeat { seq, time_ns } => {
                p.u32(*seq);
                p.u64(*time_ns);
            }
            Frame::Stop { reason } => p.u8(*reason),
            Frame::Watchdog {
                seq,
                missed_periods,
            } => {
                p.u32(*seq);
                p.u32(*missed_periods);
            }
            Frame::Refuse { reason } => p.str(reason),
        }
        p.0
    }
}

/// Frame → datagram: header (with `session` and `counter`), payload, and the first
/// [`TAG_LEN`] bytes of HMAC-SHA-256 under `key` over header and payload.
pub fn seal(frame: &Frame, session: u32, counter: u64, key: &Key) -> Vec<u8> {
    let payload = frame.payload();
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len() + TAG_LEN);
    out.extend_from_slice(&MAGIC);
    out.push(VERSION);
    out.push(frame.code());
    out.extend_from_slice(&(payload.len() as u16).to_le_bytes());
    out.extend_from_slice(&session.to_le_bytes());
    out.extend_from_slice(&counter.to_le_bytes());
    out.extend_from_slice(&payload);
    let mut m = key.mac();
    m.update(&out);
    let tag = m.finalize().into_bytes();
    out.extend_from_slice(&tag[..TAG_LEN]);
    out
}

/// Datagram → parts. Checks, in order: size, magic, version, length, type. The tag is not
/// checked here ([`Sealed::verify`]); nothing in the payload is trusted before it is.
pub fn parse(bytes: &[u8]) -> Result<Sealed<'_>, DecodeError> {
    if bytes.len() >= 5 && bytes[..4] == MAGIC && bytes[4] != VERSION {
        return Err(DecodeError::Version(bytes[4]));
    }
    if bytes.len() < HEADER_LEN + TAG_LEN {
        return Err(DecodeError::TooShort(bytes.len()));
    }
    if bytes[..4] != MAGIC {
        return Err(DecodeError::BadMagic);
    }
    let code = bytes[5];
    let declared = u16::from_le_bytes([bytes[6], bytes[7]]) as usize;
    let actual = bytes.len() - HEADER_LEN - TAG_LEN;
    if declared != actual || declared > MAX_PAYLOAD {
        return Err(DecodeError::Length { declared, actual });
    }
    if kind_name(code).is_none() {
        return Err(DecodeError::UnknownType(code));
    }
    let mut s = [0u8; 4];
    s.copy_from_slice(&bytes[8..12]);
    let mut c = [0u8; 8];
    c.copy_from_slice(&bytes[12..20]);
    let end = HEADER_LEN + declared;
    Ok(Sealed {
        header: Header {
            kind: code,
            session: u32::from_le_bytes(s),
            counter: u64::from_le_bytes(c),
        },
        authenticated: &bytes[..end],
        payload: &bytes[HEADER_LEN..end],
        tag: &bytes[end..],
    })
}

impl Sealed<'_> {
    /// Whether the tag verifies under `key` (constant-time comparison).
    pub fn verify(&self, key: &Key) -> bool {
        // `parse` fixes the tag at TAG_LEN bytes; checked again here because the MAC crate
        // accepts a tag of any length from 1 byte.
        if self.tag.len() != TAG_LEN {
            return false;
        }
        let mut m = key.mac();
        m.update(self.authenticated);
        m.verify_truncated_left(self.tag).is_ok()
    }

    /// Decode the payload as its type. Call [`Sealed::verify`] first: before that the
    /// content is only a claim.
    pub fn frame(&self) -> Result<Frame, DecodeError> {
        // `parse` admitted only known codes.
        let what = kind_name(self.header.kind).unwrap_or("refuse");
        let mut r = Reader {
            b: self.payload,
            what,
        };
        let f = match self.header.kind {
            kind::HELLO => Frame::Hello {
                client_id: r.u32()?,
                sample_period_ns: r.u32()?,
                client_nonce: r.array()?,
                key_id: r.array()?,
                options: r.str()?,
            },
            kind::CONFIG => Frame::Config {
                sample_period_ns: r.u32()?,
                channels: r.list(Reader::str)?,
                device: r.str()?,
                client_nonce: r.array()?,
                device_nonce: r.array()?,
            },
            kind::SAMPLE => Frame::Sample {
                seq: r.u32()?,
                device_time_ns: r.u64()?,
                values: r.list(Reader::f32)?,
            },
            kind::COMMAND => Frame::Command {
                seq: r.u32()?,
                dac_v: r.f32()?,
            },
            kind::HEARTBEAT => Frame::Heartbeat {
                seq: r.u32()?,
                time_ns: r.u64()?,
            },
            kind::STOP => Frame::Stop { reason: r.u8()? },
            kind::WATCHDOG => Frame::Watchdog {
                seq: r.u32()?,
                missed_periods: r.u32()?,
            },
            _ => Frame::Refuse { reason: r.str()? },
        };
        r.end()?;
        Ok(f)
    }
}

/// Parse, verify under `key`, decode: a frame outside a session (HELLO, REFUSE), or a test's.
pub fn open_with(bytes: &[u8], key: &Key) -> Result<(Header, Frame), DecodeError> {
    let s = parse(bytes)?;
    if !s.verify(key) {
        return Err(DecodeError::BadTag);
    }
    Ok((s.header, s.frame()?))
}

/// Just enough of protocol version 1 (magic, version byte 1, CRC-32 trailer) to recognise a
/// peer that speaks only it, and to say so instead of timing out.
pub mod v1 {
    use super::MAGIC;

    /// A version-1 HELLO (client id, default period, no options), to probe a silent device.
    pub fn hello(client_id: u32) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        b.extend_from_slice(&[1, super::kind::HELLO, 9, 0]);
        b.extend_from_slice(&client_id.to_le_bytes());
        b.extend_from_slice(&0u32.to_le_bytes());
        b.push(0);
        let crc = crc32fast::hash(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    /// A version-1 STOP, to end a session a probe may have opened.
    pub fn stop() -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        b.extend_from_slice(&[1, super::kind::STOP, 1, 0, 0]);
        let crc = crc32fast::hash(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    /// Whether `bytes` are a well-formed version-1 frame (magic, version 1, length, CRC).
    pub fn is_frame(bytes: &[u8]) -> bool {
        if bytes.len() < 12 || bytes[..4] != MAGIC || bytes[4] != 1 {
            return false;
        }
        let n = u16::from_le_bytes([bytes[6], bytes[7]]) as usize;
        if bytes.len() != 12 + n {
            return false;
        }
        let c = &bytes[8 + n..];
        crc32fast::hash(&bytes[..8 + n]) == u32::from_le_bytes([c[0], c[1], c[2], c[3]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key() -> Key {
        Key::from_hex(&"5a".repeat(32)).unwrap()
    }

    fn all_kinds() -> Vec<Frame> {
        vec![
            Frame::Hello {
                client_id: 9,
                sample_period_ns: 2_000_000,
                client_nonce: [3; 16],
                key_id: [1; 8],
                options: "excite=tap:0.01".into(),
            },
            Frame::Config {
                sample_period_ns: 2_000_000,
                channels: vec!["accel_v".into(), "pzt_sensor_v".into()],
                device: "beamtwin serve".into(),
                client_nonce: [3; 16],
                device_nonce: [4; 16],
            },
            Frame::Sample {
                seq: 12,
                device_time_ns: 24_000_000,
                values: vec![1.5, -0.25, 3.0],
            },
            Frame::Command {
                seq: 12,
                dac_v: 4.5,
            },
            Frame::Heartbeat { seq: 3, time_ns: 5 },
            Frame::Stop { reason: 2 },
            Frame::Watchdog {
                seq: 40,
                missed_periods: 25,
            },
            Frame::Refuse {
                reason: "busy".into(),
            },
        ]
    }

    #[test]
    fn every_frame_kind_round_trips_with_its_header() {
        for f in all_kinds() {
            let b = seal(&f, 0xdead_beef, 41, &key());
            let (h, g) = open_with(&b, &key()).unwrap();
            assert_eq!(g, f);
            assert_eq!((h.session, h.counter), (0xdead_beef, 41));
        }
    }

    #[test]
    fn each_check_rejects_its_own_corruption() {
        let good = seal(&Frame::Command { seq: 1, dac_v: 2.0 }, 5, 6, &key());
        assert_eq!(open_with(&good[..5], &key()), Err(DecodeError::TooShort(5)));
        let mut b = good.clone();
        b[0] = b'X';
        assert_eq!(open_with(&b, &key()), Err(DecodeError::BadMagic));
        let mut b = good.clone();
        b[4] = 1;
        assert_eq!(open_with(&b, &key()), Err(DecodeError::Version(1)));
        let mut b = good.clone();
        b[HEADER_LEN + 1] ^= 0x40;
        assert_eq!(open_with(&b, &key()), Err(DecodeError::BadTag));
        let mut b = good.clone();
        b.push(0);
        assert!(matches!(
            open_with(&b, &key()),
            Err(DecodeError::Length { .. })
        ));
        let mut b = good.clone();
        b[5] = 0x77;
        assert_eq!(open_with(&b, &key()), Err(DecodeError::UnknownType(0x77)));
        // The right bytes under another key.
        assert_eq!(open_with(&good, &Key::NONE), Err(DecodeError::BadTag));
    }

    #[test]
    fn the_version_1_helpers_make_frames_version_1_recognises_and_version_2_refuses() {
        for b in [v1::hello(7), v1::stop()] {
            assert!(v1::is_frame(&b));
            assert_eq!(parse(&b).err(), Some(DecodeError::Version(1)));
        }
        let v2 = seal(&Frame::Stop { reason: 0 }, 1, 1, &key());
        assert!(!v1::is_frame(&v2));
    }

    proptest::proptest! {
        #[test]
        fn decoding_arbitrary_bytes_never_panics(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..200)) {
            let _ = open_with(&bytes, &key());
            if let Ok(s) = parse(&bytes) {
                let _ = s.frame();
            }
            let _ = v1::is_frame(&bytes);
        }

        #[test]
        fn flipping_any_bit_of_a_valid_frame_is_detected(idx in 0usize..1000, bit in 0u8..8) {
            for f in all_kinds() {
                let mut b = seal(&f, 9, 9, &key());
                let i = idx % b.len();
                b[i] ^= 1 << bit;
                proptest::prop_assert!(open_with(&b, &key()).is_err());
            }
        }

        #[test]
        fn valid_headers_with_random_payloads_never_panic(code in 0u8..0x60, payload in proptest::collection::vec(proptest::num::u8::ANY, 0..80)) {
            let mut b = MAGIC.to_vec();
            b.push(VERSION);
            b.push(code);
            b.extend_from_slice(&(payload.len() as u16).to_le_bytes());
            b.extend_from_slice(&[0; 12]);
            b.extend_from_slice(&payload);
            let mut m = key().mac();
            m.update(&b);
            let tag = m.finalize().into_bytes();
            b.extend_from_slice(&tag[..TAG_LEN]);
            let _ = open_with(&b, &key());
        }
    }
}
