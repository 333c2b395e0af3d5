//! The network-DAQ protocol, version 2 (`hw/PROTOCOL.md`), I/O-free: the frame codec
//! ([`frame`]), the pre-shared rig key ([`key`]) and the authenticated session on top of both
//! ([`link`]: HELLO/CONFIG handshake with a nonce from each side, a per-sender counter against
//! replays, an HMAC-SHA-256 tag on every frame). Sockets live in [`crate::udp`] (client) and the
//! emulator (device); neither parses bytes itself.
//!
//! ```
//! use hw::protocol::{ClientHandshake, DeviceHandshake, Frame, Key};
//!
//! let key = Key::from_hex(&"ab".repeat(32)).unwrap();
//! let (client, hello) = ClientHandshake::start(&key, 7, 0, "excite=tap").unwrap();
//! let mut device = DeviceHandshake::new(key.clone());
//! let accepted = device.accept_hello(&hello).unwrap();
//! let (mut dev_link, config) = device
//!     .start_session(&accepted, 2_000_000, &["accel_v", "pzt_sensor_v"], "doc")
//!     .unwrap();
//! let (mut cli_link, _) = client.finish(&config).unwrap();
//! let cmd = cli_link.seal(&Frame::Command { seq: 0, dac_v: 1.5 });
//! assert_eq!(dev_link.receive(&cmd).unwrap(), Frame::Command { seq: 0, dac_v: 1.5 });
//! // The same bytes again: a replay, refused.
//! assert!(dev_link.receive(&cmd).is_err());
//! ```

pub mod frame;
pub mod key;
pub mod link;

pub use frame::{kind, open_with, parse, seal, DecodeError, Frame, Header, Sealed};
pub use key::{Key, Nonce};
pub use link::{ClientHandshake, Configured, DeviceHandshake, HelloAccepted, HelloError, Link};
