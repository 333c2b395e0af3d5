//! The pre-shared rig key: 256 random bits in a text file (64 hex digits) named on both sides
//! with `--key-file`, made by `beamtwin keygen`. One key per rig; whoever holds it can drive the
//! amplifier, so the file must be readable by its owner only (as ssh insists for its keys).

use std::fmt;
use std::io::Write;
use std::path::Path;

use hmac::{Hmac, Mac};
use sha2::Sha256;

use crate::HwError;

/// Bytes of a handshake nonce.
pub const NONCE_LEN: usize = 16;

/// A handshake nonce: 128 random bits from each side, fresh per session.
pub type Nonce = [u8; NONCE_LEN];

/// Key bytes.
pub const KEY_LEN: usize = 32;

/// A 256-bit key (the rig's pre-shared key, or a session key derived from it).
#[derive(Clone, PartialEq, Eq)]
pub struct Key([u8; KEY_LEN]);

impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Never print a key.
        write!(f, "Key(id {})", hex(&self.id()))
    }
}

/// Bytes as lower-case hex (key ids in messages and key files).
pub(crate) fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn key_err(path: &Path, message: impl Into<String>) -> HwError {
    HwError::Key {
        path: path.display().to_string(),
        message: message.into(),
    }
}

impl Key {
    /// The public all-zero key used when no key file is given: its tags catch corruption as a
    /// CRC would, but authenticate nothing, so such a link is allowed over loopback only.
    pub const NONE: Key = Key([0; KEY_LEN]);

    /// Whether this is [`Key::NONE`].
    pub fn is_none(&self) -> bool {
        self.0 == [0; KEY_LEN]
    }

    /// 256 bits from the operating system's random source.
    pub fn generate() -> Result<Key, HwError> {
        Ok(Key(random()?))
    }

    /// 64 hex digits → key.
    pub fn from_hex(s: &str) -> Option<Key> {
        let s = s.trim();
        if s.len() != 2 * KEY_LEN || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
            return None;
        }
        let mut k = [0u8; KEY_LEN];
        for (i, b) in k.iter_mut().enumerate() {
            *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
        }
        Some(Key(k))
    }

    /// Read a key file: `#` comment lines, then one line of 64 hex digits. Refused, naming the
    /// file: not a regular file, larger than 4 KiB, owned by someone else (other than root),
    /// readable by group or others, malformed, or the all-zero key. The file is opened once and
    /// checked through that handle, so what is checked is what is read.
    pub fn load(path: &Path) -> Result<Key, HwError> {
        // The one way to open an input (crate::files): non-blocking, a regular file checked on
        // the handle, at most 4 KiB read.
        let as_key = |e: HwError| match e {
            HwError::File { message, .. } => key_err(path, message),
            other => other,
        };
        let input = crate::files::open_input(path, crate::files::InputKind::Key).map_err(as_key)?;
        let meta = input.metadata().clone();
        #[cfg(unix)]
        {
            use std::os::unix::fs::MetadataExt;
            let me = nix::unistd::geteuid().as_raw();
            if meta.uid() != me && meta.uid() != 0 {
                return Err(key_err(
                    path,
                    format!(
                        "belongs to user id {}, not to this user ({me}) or root: whoever owns it can replace the key",
                        meta.uid()
                    ),
                ));
            }
            let mode = meta.mode();
            if mode & 0o077 != 0 {
                return Err(key_err(
                    path,
                    format!(
                        "is readable by others (mode {:03o}); whoever reads it can drive the amplifier: chmod 600 {}",
                        mode & 0o777,
                        path.display()
                    ),
                ));
            }
        }
        let text = input.read_text().map_err(as_key)?;
        let lines: Vec<(usize, &str)> = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
            .collect();
        let [(line, hexkey)] = lines[..] else {
            return Err(key_err(
                path,
                format!(
                    "expected one line of {} hex digits (a file from `beamtwin keygen`), found {} non-comment lines",
                    2 * KEY_LEN,
                    lines.len()
                ),
            ));
        };
        let key = Key::from_hex(hexkey).ok_or_else(|| {
            key_err(
                path,
                format!(
                    "line {line}: expected {} hex digits, got {} characters",
                    2 * KEY_LEN,
                    hexkey.chars().count()
                ),
            )
        })?;
        if key.is_none() {
            return Err(key_err(
                path,
                format!("line {line}: the all-zero key is the public no-key"),
            ));
        }
        Ok(key)
    }

    /// Make a new key and write it to `path` (which must not exist), readable by its owner only.
    pub fn create(path: &Path) -> Result<Key, HwError> {
        let key = Key::generate()?;
        let mut o = std::fs::OpenOptions::new();
        o.write(true).create_new(true);
        #[cfg(unix)]
        {
            use std::os::unix::fs::OpenOptionsExt;
            o.mode(0o600);
        }
        let mut f = o.open(path).map_err(|e| key_err(path, e.to_string()))?;
        let text = format!(
            "# beamtwin rig key (id {}): the same file on the controller and the device; keep it secret\n{}\n",
            hex(&key.id()),
            hex(&key.0)
        );
        f.write_all(text.as_bytes())
            .and_then(|_| f.sync_all())
            .map_err(|e| key_err(path, e.to_string()))?;
        Ok(key)
    }

    /// HMAC-SHA-256 keyed with this key: the frames' tags and the derivations below.
    pub(crate) fn mac(&self) -> Hmac<Sha256> {
        // HMAC takes keys of any length: this cannot fail.
        <Hmac<Sha256> as Mac>::new_from_slice(&self.0).expect("HMAC accepts any key length")
    }

    fn prf(&self, parts: &[&[u8]]) -> [u8; 32] {
        let mut m = self.mac();
        for p in parts {
            m.update(p);
        }
        m.finalize().into_bytes().into()
    }

    /// A public fingerprint (8 bytes; all zero for [`Key::NONE`]), so the two sides can say
    /// "different keys" rather than just "bad tag". It reveals nothing usable about the key.
    pub fn id(&self) -> [u8; 8] {
        if self.is_none() {
            return [0; 8];
        }
        let h = self.prf(&[b"beamtwin-v2 key id"]);
        let mut id = [0u8; 8];
        id.copy_from_slice(&h[..8]);
        id
    }

    /// The live-control token (#24): what a Foxglove viewer off loopback presents (the string
    /// parameter `token`) before a run started with `--live-control` takes its changes. 128 bits
    /// of HMAC-SHA-256 under this key over a fixed label, as 32 hex digits: whoever holds the
    /// key file can compute it (`beamtwin keygen --live-token rig.key`), nobody else can, and it
    /// reveals nothing usable about the key itself.
    pub fn live_token(&self) -> String {
        hex(&self.prf(&[b"beamtwin live-control token v1"])[..16])
    }

    /// Whether `given` is [`Key::live_token`], compared in time that does not depend on where
    /// they differ. Never true for [`Key::NONE`].
    pub fn is_live_token(&self, given: &str) -> bool {
        let want = self.live_token();
        let given = given.trim().as_bytes();
        !self.is_none()
            && given.len() == want.len()
            && want
                .as_bytes()
                .iter()
                .zip(given)
                .fold(0u8, |acc, (a, b)| acc | (a ^ b.to_ascii_lowercase()))
                == 0
    }

    /// The fingerprint as hex.
    pub fn id_hex(&self) -> String {
        hex(&self.id())
    }

    /// The session's two keys, one per direction (client → device, device → client):
    /// HMAC-SHA-256 under this key over a direction label, both nonces and the session id.
    /// Fresh nonces make them fresh, so nothing from an earlier session verifies; one key per
    /// direction means a frame sent back to its sender (reflected) does not verify either.
    pub fn session_keys(&self, client: &Nonce, device: &Nonce, session: u32) -> (Key, Key) {
        let one = |label: &[u8]| Key(self.prf(&[label, client, device, &session.to_le_bytes()]));
        (
            one(b"beamtwin-v2 client to device"),
            one(b"beamtwin-v2 device to client"),
        )
    }
}

/// `n` random bytes for nonces and session ids.
pub(crate) fn random<const N: usize>() -> Result<[u8; N], HwError> {
    let mut b = [0u8; N];
    getrandom::fill(&mut b).map_err(|e| HwError::Backend {
        backend: "random".into(),
        message: format!("the operating system's random source failed: {e}"),
    })?;
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("hw-key-{}-{name}", std::process::id()));
        let _ = std::fs::remove_file(&d);
        d
    }

    #[test]
    fn the_live_token_is_the_keys_own_and_checked_whole() {
        let a = Key::from_hex(&"ab".repeat(32)).unwrap();
        let b = Key::from_hex(&"cd".repeat(32)).unwrap();
        let t = a.live_token();
        assert_eq!(t.len(), 32);
        assert!(t.bytes().all(|c| c.is_ascii_hexdigit()));
        assert_ne!(t, b.live_token());
        assert!(a.is_live_token(&t));
        assert!(a.is_live_token(&format!(" {} ", t.to_uppercase())));
        assert!(!b.is_live_token(&t));
        assert!(!a.is_live_token(&t[..31]));
        assert!(!a.is_live_token(&format!("{t}0")));
        assert!(!a.is_live_token(""));
        assert!(!Key::NONE.is_live_token(&Key::NONE.live_token()));
        // Not the key's own digits, nor its public id.
        assert!(!a.is_live_token(&"ab".repeat(16)));
        assert!(!t.contains(&a.id_hex()));
    }

    #[test]
    fn a_created_key_loads_back_and_is_private() {
        let p = tmp("ok");
        let k = Key::create(&p).unwrap();
        assert_eq!(Key::load(&p).unwrap(), k);
        assert!(!k.is_none());
        // Not twice onto the same file.
        assert!(Key::create(&p).is_err());
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).unwrap();
            let e = Key::load(&p).unwrap_err().to_string();
            assert!(e.contains("chmod 600"), "{e}");
        }
        std::fs::remove_file(&p).ok();
        let e = Key::load(Path::new("/dev/zero")).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
    }

    #[test]
    fn malformed_key_files_name_the_file_and_the_line() {
        for (text, says) in [
            ("", "found 0"),
            ("abcd\n", "line 1"),
            ("# c\n\nzz\n", "line 3"),
            (
                &format!("{}\n{}\n", "ab".repeat(32), "cd".repeat(32)),
                "found 2",
            ),
            (&format!("{}\n", "00".repeat(32)), "no-key"),
            (&"0".repeat(5000), "bytes"),
        ] {
            let p = tmp("bad");
            std::fs::write(&p, text).unwrap();
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
            }
            let e = Key::load(&p).unwrap_err().to_string();
            assert!(
                e.contains(&p.display().to_string()) && e.contains(says),
                "{text:?}: {e}"
            );
            std::fs::remove_file(&p).ok();
        }
    }

    #[test]
    fn ids_tell_keys_apart_and_the_debug_form_hides_the_key() {
        let a = Key::from_hex(&"11".repeat(32)).unwrap();
        let b = Key::from_hex(&"12".repeat(32)).unwrap();
        assert_ne!(a.id(), b.id());
        assert_eq!(Key::NONE.id(), [0; 8]);
        assert!(!format!("{a:?}").contains("1111"));
        let (up, down) = a.session_keys(&[1; 16], &[2; 16], 3);
        assert_ne!(up, down);
        assert_ne!(up, a.session_keys(&[1; 16], &[2; 16], 4).0);
        assert_ne!(up, a.session_keys(&[9; 16], &[2; 16], 3).0);
        assert_ne!(up, b.session_keys(&[1; 16], &[2; 16], 3).0);
        assert!(Key::from_hex(&format!("+a{}", "00".repeat(31))).is_none());
    }
}
