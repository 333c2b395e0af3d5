//! The network-DAQ protocol (version 1), I/O-free: [`encode`] turns a [`Frame`] into bytes,
//! [`decode`] turns bytes back into a frame or a [`DecodeError`] — never a panic, whatever the
//! input (property-tested). The wire format is specified in `hw/PROTOCOL.md`.
//!
//! ```
//! use hw::protocol::{decode, encode, Frame};
//!
//! let f = Frame::Command { seq: 7, dac_v: -1.25 };
//! assert_eq!(decode(&encode(&f)).unwrap(), f);
//! ```

/// Frame magic, "BTDQ".
pub const MAGIC: [u8; 4] = *b"BTDQ";
/// Protocol version this code speaks.
pub const VERSION: u8 = 1;
/// Header bytes before the payload.
pub const HEADER_LEN: usize = 8;
/// CRC bytes after the payload.
pub const CRC_LEN: usize = 4;
/// Largest payload accepted.
pub const MAX_PAYLOAD: usize = 1024;

/// Frame type codes.
pub mod kind {
    /// Client → device: open a session.
    pub const HELLO: u8 = 0x01;
    /// Device → client: the session's sample period and channels.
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
}

/// Why bytes are not a frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Fewer bytes than a header and CRC.
    #[error("frame too short: {0} bytes")]
    TooShort(usize),
    /// Not "BTDQ".
    #[error("bad magic")]
    BadMagic,
    /// Another protocol version.
    #[error("unsupported protocol version {0}")]
    Version(u8),
    /// Length field disagrees with the datagram.
    #[error("length field {declared} but {actual} payload bytes")]
    Length {
        /// From the header.
        declared: usize,
        /// In the datagram.
        actual: usize,
    },
    /// CRC mismatch.
    #[error("CRC mismatch")]
    Crc,
    /// Unknown type code.
    #[error("unknown frame type 0x{0:02x}")]
    UnknownType(u8),
    /// The payload does not parse as its type.
    #[error("malformed {0} payload")]
    Payload(&'static str),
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
    fn str(&mut self, s: &str) {
        let b = s.as_bytes();
        let n = b.len().min(255);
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

/// Frame → bytes (header, payload, CRC-32/IEEE over header and payload).
pub fn encode(frame: &Frame) -> Vec<u8> {
    let mut p = Writer(Vec::with_capacity(64));
    let code = match frame {
        Frame::Hello {
            client_id,
            sample_period_ns,
            options,
        } => {
            p.u32(*client_id);
            p.u32(*sample_period_ns);
            p.str(options);
            kind::HELLO
        }
        Frame::Config {
            sample_period_ns,
            channels,
            device,
        } => {
            p.u32(*sample_period_ns);
            let n = channels.len().min(32);
            p.u8(n as u8);
            for c in &channels[..n] {
                p.str(c);
            }
            p.str(device);
            kind::CONFIG
        }
        Frame::Sample {
            seq,
            device_time_ns,
            values,
        } => {
            p.u32(*seq);
            p.u64(*device_time_ns);
            let n = values.len().min(32);
            p.u8(n as u8);
            for v in &values[..n] {
                p.f32(*v);
            }
            kind::SAMPLE
        }
        Frame::Command { seq, dac_v } => {
            p.u32(*seq);
            p.f32(*dac_v);
            kind::COMMAND
        }
        Frame::Heartbeat { seq, time_ns } => {
            p.u32(*seq);
            p.u64(*time_ns);
            kind::HEARTBEAT
        }
        Frame::Stop { reason } => {
            p.u8(*reason);
            kind::STOP
        }
        Frame::Watchdog {
            seq,
            missed_periods,
        } => {
            p.u32(*seq);
            p.u32(*missed_periods);
            kind::WATCHDOG
        }
    };
    let payload = p.0;
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len() + CRC_LEN);
    out.extend_from_slice(&MAGIC);
    out.push(VERSION);
    out.push(code);
    out.extend_from_slice(&(payload.len() as u16).to_le_bytes());
    out.extend_from_slice(&payload);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Bytes → frame. Checks, in order: size, magic, version, length, CRC, type, payload.
pub fn decode(bytes: &[u8]) -> Result<Frame, DecodeError> {
    if bytes.len() < HEADER_LEN + CRC_LEN {
        return Err(DecodeError::TooShort(bytes.len()));
    }
    if bytes[..4] != MAGIC {
        return Err(DecodeError::BadMagic);
    }
    if bytes[4] != VERSION {
        return Err(DecodeError::Version(bytes[4]));
    }
    let code = bytes[5];
    let declared = u16::from_le_bytes([bytes[6], bytes[7]]) as usize;
    let actual = bytes.len() - HEADER_LEN - CRC_LEN;
    if declared != actual || declared > MAX_PAYLOAD {
        return Err(DecodeError::Length { declared, actual });
    }
    let body_end = HEADER_LEN + declared;
    let c = &bytes[body_end..];
    let crc = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    if crc32fast::hash(&bytes[..body_end]) != crc {
        return Err(DecodeError::Crc);
    }
    let payload = &bytes[HEADER_LEN..body_end];
    let what = match code {
        kind::HELLO => "hello",
        kind::CONFIG => "config",
        kind::SAMPLE => "sample",
        kind::COMMAND => "command",
        kind::HEARTBEAT => "heartbeat",
        kind::STOP => "stop",
        kind::WATCHDOG => "watchdog",
        other => return Err(DecodeError::UnknownType(other)),
    };
    let mut r = Reader { b: payload, what };
    let f = match code {
        kind::HELLO => Frame::Hello {
            client_id: r.u32()?,
            sample_period_ns: r.u32()?,
            options: r.str()?,
        },
        kind::CONFIG => Frame::Config {
            sample_period_ns: r.u32()?,
            channels: r.list(Reader::str)?,
            device: r.str()?,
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
        _ => Frame::Watchdog {
            seq: r.u32()?,
            missed_periods: r.u32()?,
        },
    };
    r.end()?;
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all_kinds() -> Vec<Frame> {
        vec![
            Frame::Hello {
                client_id: 9,
                sample_period_ns: 2_000_000,
                options: "excite=tap:0.01".into(),
            },
            Frame::Config {
                sample_period_ns: 2_000_000,
                channels: vec!["accel_v".into(), "pzt_sensor_v".into()],
                device: "beamtwin serve".into(),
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
        ]
    }

    #[test]
    fn every_frame_kind_round_trips() {
        for f in all_kinds() {
            assert_eq!(decode(&encode(&f)).unwrap(), f);
        }
    }

    #[test]
    fn each_check_rejects_its_own_corruption() {
        let good = encode(&Frame::Command { seq: 1, dac_v: 2.0 });
        assert_eq!(decode(&good[..5]), Err(DecodeError::TooShort(5)));
        let mut b = good.clone();
        b[0] = b'X';
        assert_eq!(decode(&b), Err(DecodeError::BadMagic));
        let mut b = good.clone();
        b[4] = 2;
        assert_eq!(decode(&b), Err(DecodeError::Version(2)));
        let mut b = good.clone();
        b[9] ^= 0x40;
        assert_eq!(decode(&b), Err(DecodeError::Crc));
        let mut b = good.clone();
        b.push(0);
        assert!(matches!(decode(&b), Err(DecodeError::Length { .. })));
        // A valid CRC over an unknown type.
        let mut b = good[..good.len() - 4].to_vec();
        b[5] = 0x77;
        let crc = crc32fast::hash(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        assert_eq!(decode(&b), Err(DecodeError::UnknownType(0x77)));
    }

    proptest::proptest! {
        #[test]
        fn decoding_arbitrary_bytes_never_panics(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..200)) {
            let _ = decode(&bytes);
        }

        #[test]
        fn flipping_any_bit_of_a_valid_frame_is_detected(idx in 0usize..1000, bit in 0u8..8) {
            for f in all_kinds() {
                let mut b = encode(&f);
                let i = idx % b.len();
                b[i] ^= 1 << bit;
                // Either rejected, or (magic/version bytes aside) never silently a different frame.
                if let Ok(g) = decode(&b) {
                    proptest::prop_assert_eq!(g, f);
                }
            }
        }

        #[test]
        fn valid_headers_with_random_payloads_never_panic(code in 0u8..0x50, payload in proptest::collection::vec(proptest::num::u8::ANY, 0..80)) {
            let mut b = MAGIC.to_vec();
            b.push(VERSION);
            b.push(code);
            b.extend_from_slice(&(payload.len() as u16).to_le_bytes());
            b.extend_from_slice(&payload);
            let crc = crc32fast::hash(&b);
            b.extend_from_slice(&crc.to_le_bytes());
            let _ = decode(&b);
        }
    }
}
