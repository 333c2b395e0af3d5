//! The one way to open an input file and the one way to claim an output file (#24 items 6, 9).
//! It lives here, at the lowest floor that reads files (`hw` reads logs and key files; `twin`
//! and `beamtwin` import it), so every reader and every writer of the program goes through it.
//!
//! **Inputs**: [`open_input`] opens without blocking (`O_NONBLOCK`: a FIFO never blocks the
//! open), checks on the open handle (`fstat`, so what is checked is what is read) that it is a
//! regular file or a pipe — a device, a socket or a folder is refused — refuses a file larger
//! than its kind's cap ([`InputKind::cap_bytes`]) and reads with the cap enforced while reading
//! (a file that grows is cut off, never read without end). A pipe (`--script <(…)`, a named
//! FIFO) is read to its end with the same cap, and a pipe that sends nothing for
//! [`PIPE_SILENCE_S`] seconds is an error, never a hang. Once [`remember_inputs`] was called (the
//! `beamtwin` binary does, first thing), it remembers each file's identity (device and inode)
//! for the rest of the process.
//!
//! **Outputs**: [`claim`] refuses a path that is — by identity, so a hard link, a symbolic link
//! or another spelling is caught — a file this process read, or a path that exists and is not a
//! regular file; the caller writes to [`Claim::tmp_path`], a temporary file in the same folder
//! (same extension), and [`Claim::commit`] renames it into place: a failed or interrupted write
//! never leaves a half file under the final name. [`claim_in_folder`] is the same for the files a
//! command writes into a folder it was given (`compare --out`, `identify --out`): a file of the
//! same name is replaced only if beamtwin wrote it there, which the folder's manifest
//! [`MANIFEST`] records (the SHA-256 of each file it wrote); a user's own `report.md` is refused.
//! [`check_output`] is the check for a writer that must write in place (a run log, so that a
//! killed run leaves its readable prefix under its name; a character device such as
//! `/dev/null` takes it too).

use std::fs::{File, Metadata};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use sha2::{Digest, Sha256};

use crate::HwError;

/// What an input file is, which decides its size cap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    /// A TOML file: rig, controller, scenario, sweep plan, import map (1 MiB).
    Toml,
    /// A rig key file (4 KiB).
    Key,
    /// A training script (1 MiB).
    Script,
    /// A DAQ logger's CSV (64 MiB: over half an hour of four channels at 500 Hz; parsed, a
    /// CSV takes about 16 bytes of memory per byte at most).
    Csv,
    /// An MCAP run log (2 GiB).
    Log,
    /// A state-space law's matrix file, JSON or NumPy `.npz` (8 MiB: a 200-state law's
    /// matrices are about 1 MiB of JSON).
    Matrices,
}

impl InputKind {
    /// The largest file of this kind that is read.
    pub const fn cap_bytes(self) -> u64 {
        match self {
            InputKind::Toml | InputKind::Script => 1 << 20,
            InputKind::Key => 4 << 10,
            InputKind::Csv => 64 << 20,
            InputKind::Log => 2 << 30,
            InputKind::Matrices => 8 << 20,
        }
    }

    /// What it is, in a message.
    pub const fn what(self) -> &'static str {
        match self {
            InputKind::Toml => "a TOML file",
            InputKind::Key => "a key file",
            InputKind::Script => "a script",
            InputKind::Csv => "a CSV",
            InputKind::Log => "a run log",
            InputKind::Matrices => "a matrix file",
        }
    }
}

/// A byte count for a message (`1 MiB`, `256 MiB`, `2 GiB`, `812 bytes`).
pub fn bytes_text(n: u64) -> String {
    match n {
        n if n >= 1 << 30 && n % (1 << 30) == 0 => format!("{} GiB", n >> 30),
        n if n >= 1 << 20 => format!("{:.0} MiB", n as f64 / (1u64 << 20) as f64),
        n if n >= 1 << 10 => format!("{:.0} KiB", n as f64 / 1024.0),
        n => format!("{n} bytes"),
    }
}

fn file_err(path: &Path, message: impl Into<String>) -> HwError {
    HwError::File {
        path: path.display().to_string(),
        message: message.into(),
    }
}

/// An I/O error in words, naming a full disk as such (ENOSPC, EDQUOT).
pub fn io_message(e: &std::io::Error) -> String {
    match e.raw_os_error() {
        Some(c) if c == nix::libc::ENOSPC => {
            "no space left on the device: the disk is full".to_string()
        }
        Some(c) if c == nix::libc::EDQUOT => "the disk quota is exhausted".to_string(),
        _ => e.to_string(),
    }
}

/// A file's identity: device and inode.
type Identity = (u64, u64);

fn identity(m: &Metadata) -> Identity {
    use std::os::unix::fs::MetadataExt;
    (m.dev(), m.ino())
}

/// The files this process read through [`open_input`]: identity and the path as given.
static INPUTS: Mutex<Vec<(Identity, PathBuf)>> = Mutex::new(Vec::new());
/// Whether [`open_input`] remembers its files ([`remember_inputs`]).
static REMEMBER: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// From now on, remember every input file this process opens, and refuse each as an output.
/// A command-line program (one command per process) calls it first; a library user that reads
/// a file and later means to write it (a test writing one log again) leaves it off.
pub fn remember_inputs() {
    REMEMBER.store(true, std::sync::atomic::Ordering::SeqCst);
}

fn remember(id: Identity, path: &Path) {
    if REMEMBER.load(std::sync::atomic::Ordering::SeqCst) {
        note(id, path);
    }
}

fn note(id: Identity, path: &Path) {
    let mut inputs = INPUTS.lock().unwrap_or_else(|p| p.into_inner());
    if !inputs.iter().any(|(i, _)| *i == id) {
        inputs.push((id, path.to_path_buf()));
    }
}

fn input_named(id: Identity) -> Option<PathBuf> {
    let inputs = INPUTS.lock().unwrap_or_else(|p| p.into_inner());
    inputs
        .iter()
        .find(|(i, _)| *i == id)
        .map(|(_, p)| p.clone())
}

fn file_type_name(m: &Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = m.file_type();
    if t.is_dir() {
        "a folder"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// How long a pipe given as an input may stay silent (no writer yet, or a writer that sends
/// nothing) before reading it is an error.
pub const PIPE_SILENCE_S: u64 = 10;

/// An input file, open and checked: a regular file no larger than its kind's cap, or a pipe.
pub struct Input {
    file: File,
    meta: Metadata,
    path: PathBuf,
    kind: InputKind,
}

/// Open an input file of `kind`: non-blocking, a regular file (checked on the handle), within
/// the kind's cap; remembered as an input of this process (see [`claim`]).
pub fn open_input(path: &Path, kind: InputKind) -> Result<Input, HwError> {
    use std::os::unix::fs::OpenOptionsExt;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(nix::libc::O_NONBLOCK | nix::libc::O_NOCTTY)
        .open(path)
        .map_err(|e| file_err(path, io_message(&e)))?;
    let meta = file
        .metadata()
        .map_err(|e| file_err(path, io_message(&e)))?;
    if !meta.is_file() && !is_pipe(&meta) {
        return Err(file_err(
            path,
            format!(
                "is {}, not a regular file or a pipe ({} must be one)",
                file_type_name(&meta),
                kind.what()
            ),
        ));
    }
    let cap = kind.cap_bytes();
    if meta.len() > cap {
        return Err(file_err(
            path,
            format!(
                "is {} ({} bytes); {} is read only up to {}",
                bytes_text(meta.len()),
                meta.len(),
                kind.what(),
                bytes_text(cap)
            ),
        ));
    }
    remember(identity(&meta), path);
    Ok(Input {
        file,
        meta,
        path: path.to_path_buf(),
        kind,
    })
}

impl Input {
    /// The file's metadata, from the open handle.
    pub fn metadata(&self) -> &Metadata {
        &self.meta
    }

    /// All its bytes, the cap enforced while reading (a file that grew past it is refused).
    pub fn read_bytes(mut self) -> Result<Vec<u8>, HwError> {
        let cap = self.kind.cap_bytes();
        let buf = if is_pipe(&self.meta) {
            read_pipe(&mut self.file, cap + 1, PIPE_SILENCE_S * 1000)
                .map_err(|e| file_err(&self.path, e))?
        } else {
            let mut buf = Vec::with_capacity(self.meta.len() as usize);
            Read::take(&mut self.file, cap + 1)
                .read_to_end(&mut buf)
                .map_err(|e| file_err(&self.path, io_message(&e)))?;
            buf
        };
        if buf.len() as u64 > cap {
            return Err(file_err(
                &self.path,
                format!(
                    "grew past {} while being read; {} is read only up to that",
                    bytes_text(cap),
                    self.kind.what()
                ),
            ));
        }
        Ok(buf)
    }

    /// All of it as UTF-8 text.
    pub fn read_text(self) -> Result<String, HwError> {
        let path = self.path.clone();
        let what = self.kind.what();
        String::from_utf8(self.read_bytes()?).map_err(|e| {
            file_err(
                &path,
                format!(
                    "is not UTF-8 text (byte {}): {what} is text",
                    e.utf8_error().valid_up_to()
                ),
            )
        })
    }
}

fn is_pipe(m: &Metadata) -> bool {
    use std::os::unix::fs::FileTypeExt;
    m.file_type().is_fifo()
}

/// Read a pipe opened non-blocking to its end, at most `limit` bytes, waiting at most
/// `silence_ms` for each chunk (a named FIFO with no writer yet waits for one that long).
fn read_pipe(file: &mut File, limit: u64, silence_ms: u64) -> Result<Vec<u8>, String> {
    use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
    use std::os::fd::AsFd;
    let mut buf = Vec::new();
    let mut chunk = [0u8; 64 * 1024];
    let timeout = PollTimeout::try_from(silence_ms).unwrap_or(PollTimeout::MAX);
    loop {
        if buf.len() as u64 >= limit {
            return Ok(buf);
        }
        let ready = {
            let mut fds = [PollFd::new(file.as_fd(), PollFlags::POLLIN)];
            poll(&mut fds, timeout).map_err(|e| e.to_string())?
        };
        if ready == 0 {
            return Err(format!(
                "is a pipe that sent nothing for {:.1} s (no writer, or one that stalled)",
                silence_ms as f64 / 1000.0
            ));
        }
        let want = (limit - buf.len() as u64).min(chunk.len() as u64) as usize;
        match file.read(&mut chunk[..want]) {
            Ok(0) => return Ok(buf),
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => continue,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(io_message(&e)),
        }
    }
}

/// [`open_input`] and read it whole.
pub fn read_input(path: &Path, kind: InputKind) -> Result<Vec<u8>, HwError> {
    open_input(path, kind)?.read_bytes()
}

/// [`open_input`] and read it whole as UTF-8 text.
pub fn read_input_text(path: &Path, kind: InputKind) -> Result<String, HwError> {
    open_input(path, kind)?.read_text()
}

/// Refuse `path` as an output written in place: when it is one of this process's inputs (by
/// identity), or exists and is neither a regular file nor a character device (`/dev/null`,
/// `/dev/full` take a log; a FIFO would block the open, a folder is no file). An output that does
/// not exist yet is fine.
pub fn check_output(path: &Path) -> Result<(), HwError> {
    check(path, false)
}

fn check(path: &Path, regular_only: bool) -> Result<(), HwError> {
    use std::os::unix::fs::FileTypeExt;
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(file_err(path, io_message(&e))),
    };
    if let Some(input) = input_named(identity(&meta)) {
        let same = if input == path {
            String::new()
        } else {
            format!(" ({} is the same file)", input.display())
        };
        return Err(file_err(
            path,
            format!("is also an input of this command{same}: refusing to overwrite it"),
        ));
    }
    let char_device = meta.file_type().is_char_device();
    if !(meta.is_file() || (char_device && !regular_only)) {
        return Err(file_err(
            path,
            format!(
                "is {}: an output is written as a regular file",
                file_type_name(&meta)
            ),
        ));
    }
    Ok(())
}

/// Make way for an output that a library writes itself at `path` (a picture, a video frame):
/// refused when it is one of this process's inputs (by identity) or not a regular file; an
/// existing entry is removed first, so a symbolic or hard link planted there is replaced by a
/// new file and never written through (#24: `render LOG -o DIR` wrote frames through a link onto
/// its own log).
pub fn fresh_output(path: &Path) -> Result<(), HwError> {
    check(path, true)?;
    match std::fs::symlink_metadata(path) {
        Ok(_) => std::fs::remove_file(path).map_err(|e| file_err(path, io_message(&e))),
        Err(_) => Ok(()),
    }
}

/// Whether two paths name the same existing file (device and inode).
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => identity(&x) == identity(&y),
        _ => false,
    }
}

/// An output file claimed: written to [`Claim::tmp_path`], renamed into place by
/// [`Claim::commit`]; dropped uncommitted, the temporary file is removed.
#[derive(Debug)]
pub struct Claim {
    path: PathBuf,
    tmp: PathBuf,
    manifest: Option<PathBuf>,
    done: bool,
}

/// The file name a folder's manifest has: one line per file beamtwin wrote there,
/// `SHA256-HEX  NAME`.
pub const MANIFEST: &str = ".beamtwin-outputs";

fn tmp_name(path: &Path) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let stem = path
        .file_stem()
        .map_or("out".into(), |s| s.to_string_lossy().into_owned());
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    let name = format!(".{stem}.beamtwin-tmp-{}-{n}{ext}", std::process::id());
    path.with_file_name(name)
}

/// Claim `path` as an output: never one of this process's inputs (by identity), and when it
/// exists a regular file (it is replaced by a rename); its folder is created.
pub fn claim(path: &Path) -> Result<Claim, HwError> {
    if path.file_name().is_none() {
        return Err(file_err(path, "names no file"));
    }
    check(path, true)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| file_err(dir, io_message(&e)))?;
    }
    Ok(Claim {
        path: path.to_path_buf(),
        tmp: tmp_name(path),
        manifest: None,
        done: false,
    })
}

fn sha256_of(path: &Path) -> Result<String, HwError> {
    let mut f = File::open(path).map_err(|e| file_err(path, io_message(&e)))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f
            .read(&mut buf)
            .map_err(|e| file_err(path, io_message(&e)))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

fn read_manifest(manifest: &Path) -> Vec<(String, String)> {
    let Ok(text) = read_input_text(manifest, InputKind::Toml) else {
        return Vec::new();
    };
    text.lines()
        .filter_map(|l| l.split_once("  "))
        .map(|(h, n)| (h.to_string(), n.to_string()))
        .collect()
}

/// Claim the file `name` in the output folder `dir` (created): as [`claim`], and an existing
/// file of that name is replaced only when beamtwin wrote it there (its SHA-256 is the one the
/// folder's [`MANIFEST`] records); `flag` names the folder's option in the refusal.
pub fn claim_in_folder(dir: &Path, name: &str, flag: &str) -> Result<Claim, HwError> {
    std::fs::create_dir_all(dir).map_err(|e| file_err(dir, io_message(&e)))?;
    let path = dir.join(name);
    let mut c = claim(&path)?;
    let manifest = dir.join(MANIFEST);
    if path.exists() {
        let ours = read_manifest(&manifest)
            .iter()
            .any(|(h, n)| n == name && sha256_of(&path).is_ok_and(|now| &now == h));
        if !ours {
            return Err(file_err(
                &path,
                format!(
                    "exists and is not a file beamtwin wrote there (or was changed since): refusing to replace it; move it away or give {flag} another folder"
                ),
            ));
        }
    }
    c.manifest = Some(manifest);
    Ok(c)
}

impl Claim {
    /// Where to write (a temporary file beside the output, with its extension).
    pub fn tmp_path(&self) -> &Path {
        &self.tmp
    }

    /// The output's final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Rename the written temporary file into place (and, in a claimed folder, record it in the
    /// manifest).
    pub fn commit(mut self) -> Result<PathBuf, HwError> {
        // Checked again: an input read since the claim, or a file made there meanwhile.
        check(&self.path, true)?;
        let hash = match &self.manifest {
            Some(_) => Some(sha256_of(&self.tmp)?),
            None => None,
        };
        std::fs::rename(&self.tmp, &self.path).map_err(|e| file_err(&self.path, io_message(&e)))?;
        self.done = true;
        if let (Some(manifest), Some(hash)) = (&self.manifest, hash) {
            let name = self
                .path
                .file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned());
            let mut rows = read_manifest(manifest);
            rows.retain(|(_, n)| *n != name);
            rows.push((hash, name));
            let text: String = rows.iter().map(|(h, n)| format!("{h}  {n}\n")).collect();
            let tmp = tmp_name(manifest);
            write_new(&tmp, text.as_bytes())?;
            std::fs::rename(&tmp, manifest).map_err(|e| file_err(manifest, io_message(&e)))?;
        }
        Ok(self.path.clone())
    }

    /// Write `bytes` and commit.
    pub fn write(self, bytes: &[u8]) -> Result<PathBuf, HwError> {
        write_new(&self.tmp, bytes)?;
        self.commit()
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Create `path` and write `bytes` to it, a full disk named as such.
fn write_new(path: &Path, bytes: &[u8]) -> Result<(), HwError> {
    let mut f = File::create(path).map_err(|e| file_err(path, io_message(&e)))?;
    write_to(&mut f, path, bytes)
}

fn write_to(f: &mut File, path: &Path, bytes: &[u8]) -> Result<(), HwError> {
    f.write_all(bytes)
        .and_then(|()| f.flush())
        .map_err(|e| file_err(path, format!("writing: {}", io_message(&e))))
}

/// Write an output file whole: [`claim`], the bytes to the temporary file, renamed into place.
pub fn write_output(path: &Path, bytes: &[u8]) -> Result<PathBuf, HwError> {
    claim(path)?.write(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("hw-files-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn special_files_are_refused_on_the_handle_without_blocking() {
        let d = dir("special");
        let e = read_input(Path::new("/dev/zero"), InputKind::Log)
            .unwrap_err()
            .to_string();
        assert!(e.contains("character device"), "{e}");
        let e = read_input(&d, InputKind::Csv).unwrap_err().to_string();
        assert!(e.contains("folder"), "{e}");
    }

    fn mkfifo(path: &Path) {
        let made = std::process::Command::new("mkfifo")
            .arg(path)
            .status()
            .unwrap();
        assert!(made.success());
    }

    #[test]
    fn a_pipe_is_read_to_its_end_within_the_cap_and_a_silent_one_is_an_error() {
        let d = dir("pipe");
        // A named FIFO whose writer comes after the open, as `--script <(...)` or `mkfifo`.
        let fifo = d.join("pipe.toml");
        mkfifo(&fifo);
        let writer = {
            let fifo = fifo.clone();
            std::thread::spawn(move || {
                std::thread::sleep(std::time::Duration::from_millis(200));
                std::fs::write(&fifo, "a = 1\n").unwrap();
            })
        };
        assert_eq!(read_input_text(&fifo, InputKind::Toml).unwrap(), "a = 1\n");
        writer.join().unwrap();
        // A writer sending more than the kind's cap is cut off with an error, not read on.
        let big = d.join("big.key");
        mkfifo(&big);
        let writer = {
            let big = big.clone();
            std::thread::spawn(move || {
                let _ = std::fs::write(&big, vec![b'0'; 64 << 10]);
            })
        };
        let e = read_input(&big, InputKind::Key).unwrap_err().to_string();
        assert!(e.contains("grew past 4 KiB"), "{e}");
        writer.join().unwrap();
        // No writer at all: an error after the silence, never a hang.
        let silent = d.join("silent.toml");
        mkfifo(&silent);
        let input = open_input(&silent, InputKind::Toml).unwrap();
        let mut file = input.file;
        let started = std::time::Instant::now();
        let e = read_pipe(&mut file, 1 << 20, 300).unwrap_err();
        assert!(e.contains("sent nothing for 0.3 s"), "{e}");
        assert!(started.elapsed() >= std::time::Duration::from_millis(300));
    }

    #[test]
    fn a_file_over_its_cap_is_refused_and_one_within_is_read() {
        let d = dir("cap");
        let big = d.join("big.key");
        std::fs::write(&big, vec![b'a'; 5000]).unwrap();
        let e = read_input(&big, InputKind::Key).unwrap_err().to_string();
        assert!(e.contains("5 KiB") && e.contains("4 KiB"), "{e}");
        let small = d.join("small.toml");
        std::fs::write(&small, "a = 1\n").unwrap();
        assert_eq!(read_input_text(&small, InputKind::Toml).unwrap(), "a = 1\n");
        let bad = d.join("bad.toml");
        std::fs::write(&bad, [b'a', 0xff, b'b']).unwrap();
        let e = read_input_text(&bad, InputKind::Toml)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not UTF-8") && e.contains("byte 1"), "{e}");
    }

    #[test]
    fn an_output_that_is_an_input_by_any_name_is_refused() {
        let d = dir("claim");
        let input = d.join("in.toml");
        std::fs::write(&input, "x = 1\n").unwrap();
        // As `open_input` does after `remember_inputs` (not switched on for the whole test
        // process: other tests read and write one file again).
        let opened = open_input(&input, InputKind::Toml).unwrap();
        note(identity(opened.metadata()), &input);
        let link = d.join("hard.toml");
        std::fs::hard_link(&input, &link).unwrap();
        for out in [input.clone(), link, d.join(".").join("in.toml")] {
            let e = claim(&out).unwrap_err().to_string();
            assert!(e.contains("also an input"), "{out:?}: {e}");
        }
        assert_eq!(std::fs::read_to_string(&input).unwrap(), "x = 1\n");
        let out = d.join("out.txt");
        let c = claim(&out).unwrap();
        let tmp = c.tmp_path().to_path_buf();
        assert!(tmp.to_string_lossy().ends_with(".txt"), "{tmp:?}");
        c.write(b"new").unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"new");
        assert!(!tmp.exists());
        // Dropped uncommitted: no temporary file left, nothing at the path.
        let c = claim(&d.join("never.txt")).unwrap();
        std::fs::write(c.tmp_path(), b"half").unwrap();
        let tmp = c.tmp_path().to_path_buf();
        drop(c);
        assert!(!tmp.exists() && !d.join("never.txt").exists());
        let e = claim(Path::new("/dev/null")).unwrap_err().to_string();
        assert!(e.contains("character device"), "{e}");
        // Written in place (a run log), a character device takes it; a FIFO never.
        check_output(Path::new("/dev/null")).unwrap();
        let fifo = d.join("out.fifo");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        let e = check_output(&fifo).unwrap_err().to_string();
        assert!(e.contains("FIFO"), "{e}");
    }

    #[test]
    fn a_folder_output_replaces_only_what_beamtwin_wrote() {
        let d = dir("folder");
        claim_in_folder(&d, "report.md", "--out")
            .unwrap()
            .write(b"ours 1")
            .unwrap();
        // Ours: replaced.
        claim_in_folder(&d, "report.md", "--out")
            .unwrap()
            .write(b"ours 2")
            .unwrap();
        assert_eq!(std::fs::read(d.join("report.md")).unwrap(), b"ours 2");
        // Edited by the user since: refused, kept.
        std::fs::write(d.join("report.md"), b"my notes").unwrap();
        let e = claim_in_folder(&d, "report.md", "--out")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("not a file beamtwin wrote") && e.contains("--out"),
            "{e}"
        );
        // A user's own file that was never ours: refused.
        std::fs::write(d.join("summary.md"), b"mine").unwrap();
        assert!(claim_in_folder(&d, "summary.md", "--out").is_err());
        assert_eq!(std::fs::read(d.join("report.md")).unwrap(), b"my notes");
        assert_eq!(std::fs::read(d.join("summary.md")).unwrap(), b"mine");
    }

    #[test]
    fn a_full_disk_is_named_with_its_file() {
        let e = std::io::Error::from_raw_os_error(nix::libc::ENOSPC);
        assert!(io_message(&e).contains("disk is full"));
        let mut full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let e = write_to(&mut full, Path::new("/dev/full"), &[0u8; 1 << 16])
            .unwrap_err()
            .to_string();
        assert!(e.contains("/dev/full") && e.contains("disk is full"), "{e}");
    }
}
