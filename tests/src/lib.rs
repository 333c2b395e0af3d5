//! End-to-end tests of beamtwin, driving the `beamtwin` binary the way a user does.
//!
//! The helpers here locate the binary that `cargo test --workspace` builds beside the test
//! executables and run it. A command line is given either as a slice of arguments
//! ([`beamtwin`]) or as one string split on whitespace followed by extra arguments that are
//! passed as they are: paths, and anything else that may hold spaces ([`beamtwin_line`],
//! [`beamtwin_command`], [`beamtwin_ok`], [`beamtwin_json`], [`simulate_log`]).
//!
//! [`beamtwin_ok`], [`beamtwin_json`] and [`simulate_log`] expect the command to succeed and
//! panic with its command line, exit status and stderr when it does not; [`beamtwin`],
//! [`beamtwin_line`] and [`beamtwin_command`] leave the exit status to the test, for commands
//! that are meant to fail; [`assert_exit_1`], [`assert_failed`] and [`assert_contains_all`] check
//! what such a command said. [`tmp_dir`] gives a test its scratch directory, removed when the
//! test is done.
//!
//! ```no_run
//! let out = beamtwin_tests::beamtwin(&["modes", "--segments", "1"]).unwrap();
//! assert!(!out.status.success());
//! let v = beamtwin_tests::beamtwin_json("modes --json --segments 10", &[]);
//! assert_eq!(v["segments"], 10);
//! let dir = beamtwin_tests::tmp_dir("doc");
//! let log = beamtwin_tests::simulate_log(&dir, "tap.mcap", "--excite tap --duration 4");
//! let id = beamtwin_tests::beamtwin_json("identify --json", &[log.to_str().unwrap()]);
//! ```

use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use hw::protocol::{ClientHandshake, Frame, Key, Link};

use serde_json::Value;

mod assert_near;

/// Path of the `beamtwin` binary of the current build profile.
pub fn beamtwin_path() -> std::io::Result<PathBuf> {
    // target/<profile>/deps/<test-exe> → target/<profile>/beamtwin
    let exe = std::env::current_exe()?;
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .ok_or_else(|| std::io::Error::other("test executable has no target dir"))?;
    let bin = dir.join(format!("beamtwin{}", std::env::consts::EXE_SUFFIX));
    if bin.exists() {
        Ok(bin)
    } else {
        Err(std::io::Error::other(format!(
            "{} not found: run the tests with `cargo test --workspace`, which builds it",
            bin.display()
        )))
    }
}

/// Run `beamtwin` with arguments and capture its output.
pub fn beamtwin(args: &[&str]) -> std::io::Result<Output> {
    Command::new(beamtwin_path()?).args(args).output()
}

/// The arguments of `line` split on whitespace, followed by `extra` unsplit.
fn line_args<'a>(line: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    line.split_whitespace()
        .chain(extra.iter().copied())
        .collect()
}

/// `beamtwin ARGS` as a shell would show it: arguments that are empty or hold whitespace are
/// quoted.
fn shown(args: &[&str]) -> String {
    let mut s = String::from("beamtwin");
    for a in args {
        s.push(' ');
        if a.is_empty() || a.contains(char::is_whitespace) {
            s.push_str(&format!("{a:?}"));
        } else {
            s.push_str(a);
        }
    }
    s
}

/// A `beamtwin` command, not yet started, with the arguments of `line` split on whitespace
/// followed by `extra` as they are; the caller sets its environment and standard streams and
/// runs it.
pub fn beamtwin_command(line: &str, extra: &[&str]) -> std::io::Result<Command> {
    let mut c = Command::new(beamtwin_path()?);
    c.args(line_args(line, extra));
    Ok(c)
}

/// Run `beamtwin` with the arguments of `line` split on whitespace followed by `extra` as they
/// are, and capture its output; the exit status is left to the caller.
pub fn beamtwin_line(line: &str, extra: &[&str]) -> std::io::Result<Output> {
    beamtwin(&line_args(line, extra))
}

/// Run `beamtwin` as [`beamtwin_line`] does and expect it to succeed: panics with the command
/// line, the exit status and stderr when it fails (or cannot be started). Returns its output.
pub fn beamtwin_ok(line: &str, extra: &[&str]) -> Output {
    let args = line_args(line, extra);
    let o = beamtwin(&args).unwrap_or_else(|e| panic!("cannot run `{}`: {e}", shown(&args)));
    assert!(
        o.status.success(),
        "`{}` failed ({}):\n{}",
        shown(&args),
        o.status,
        stderr(&o)
    );
    o
}

/// Run `beamtwin` as [`beamtwin_ok`] does (it must succeed) and parse its stdout as JSON:
/// panics with the command line and stdout when that is not JSON.
pub fn beamtwin_json(line: &str, extra: &[&str]) -> Value {
    let o = beamtwin_ok(line, extra);
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "`{}` printed no JSON ({e}):\n{}",
            shown(&line_args(line, extra)),
            String::from_utf8_lossy(&o.stdout)
        )
    })
}

/// Simulate a run into the log `dir/name`: `beamtwin simulate LINE -o dir/name`, with `line`
/// split on whitespace; it must succeed, as for [`beamtwin_ok`]. Returns the log's path.
pub fn simulate_log(dir: &Path, name: &str, line: &str) -> PathBuf {
    let p = dir.join(name);
    let path = p
        .to_str()
        .unwrap_or_else(|| panic!("{} is not UTF-8", p.display()));
    beamtwin_ok(&format!("simulate {line}"), &["-o", path]);
    p
}

/// A fresh scratch directory for one test (`name` keeps tests apart; the process id keeps runs
/// apart), removed when the returned guard goes out of scope.
pub fn tmp_dir(name: &str) -> TmpDir {
    let d = std::env::temp_dir().join(format!("beamtwin-{}-{name}", std::process::id()));
    // A leftover from an aborted run is replaced.
    let _ = std::fs::remove_dir_all(&d);
    if let Err(e) = std::fs::create_dir_all(&d) {
        panic!("cannot create {}: {e}", d.display());
    }
    TmpDir(d)
}

/// A scratch directory made by [`tmp_dir`]; it derefs to its path. Dropping it removes the
/// directory, except while a panic unwinds: a test that fails an assertion leaves its files for
/// a look.
#[derive(Debug)]
pub struct TmpDir(PathBuf);

impl std::ops::Deref for TmpDir {
    type Target = Path;

    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TmpDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A finished command's stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Write `contents` to the file `dir/name` (panics, naming it, when that fails); returns its path.
pub fn write_file(dir: &Path, name: &str, contents: impl AsRef<[u8]>) -> PathBuf {
    let p = dir.join(name);
    if let Err(e) = std::fs::write(&p, contents) {
        panic!("cannot write {}: {e}", p.display());
    }
    p
}

/// Assert that a finished command failed (any exit status but success) and said `needle` on
/// stderr; the failure shows its stderr.
#[track_caller]
pub fn assert_failed(o: &Output, needle: &str) {
    let e = stderr(o);
    assert!(!o.status.success(), "it succeeded:\n{e}");
    assert!(e.contains(needle), "want `{needle}` in:\n{e}");
}

/// Assert that a finished command ended with exit status 1 (an error it reports, not a usage
/// error or a panic) and said `needle` on stderr; the failure shows its stderr.
#[track_caller]
pub fn assert_exit_1(o: &Output, needle: &str) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains(needle), "want `{needle}` in:\n{e}");
}

/// Assert that `text` holds each of `needles`; the failure names the one missing and shows the
/// text.
#[track_caller]
pub fn assert_contains_all(text: &str, needles: &[&str]) {
    for n in needles {
        assert!(text.contains(n), "missing `{n}` in:\n{text}");
    }
}

/// The port in what a `--live 127.0.0.1:0` child printed (`live: ws://127.0.0.1:PORT …`).
pub fn live_port_of(said: &str) -> Option<u16> {
    said.split("live: ws://")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|a| a.rsplit_once(':'))
        .and_then(|(_, p)| p.parse().ok())
}

/// A child process that is killed (and reaped) when dropped, pass or fail (#24 item 15: a
/// failed test left its `serve` children running). Derefs to the [`Child`].
pub struct KillOnDrop(Option<Child>);

impl KillOnDrop {
    /// Guard `child`.
    pub fn new(child: Child) -> KillOnDrop {
        KillOnDrop(Some(child))
    }

    /// Wait for it to exit and collect its output (as [`Child::wait_with_output`]).
    pub fn wait_with_output(mut self) -> std::io::Result<Output> {
        self.0
            .take()
            .ok_or_else(|| std::io::Error::other("already waited for"))?
            .wait_with_output()
    }
}

impl std::ops::Deref for KillOnDrop {
    type Target = Child;
    fn deref(&self) -> &Child {
        self.0.as_ref().expect("a guarded child until waited for")
    }
}

impl std::ops::DerefMut for KillOnDrop {
    fn deref_mut(&mut self) -> &mut Child {
        self.0.as_mut().expect("a guarded child until waited for")
    }
}

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Spawn `cmd` as a [`KillOnDrop`] child.
pub fn spawn_guarded(cmd: &mut Command) -> std::io::Result<KillOnDrop> {
    cmd.spawn().map(KillOnDrop::new)
}

/// Start `beamtwin serve --listen 127.0.0.1:0` with `extra` arguments; returns the child (killed
/// when dropped), its address and its stderr lines.
pub fn spawn_serve(extra: &[&str]) -> (KillOnDrop, String, std::sync::mpsc::Receiver<String>) {
    let (child, addr, _, rx) = spawn_serve_live(extra);
    (child, addr, rx)
}

/// [`spawn_serve`], also returning the port of its live view when `extra` asks for one
/// (`--live 127.0.0.1:0`).
pub fn spawn_serve_live(
    extra: &[&str],
) -> (
    KillOnDrop,
    String,
    Option<u16>,
    std::sync::mpsc::Receiver<String>,
) {
    // A live client's Python first (made on first use, a minute): not while serve runs.
    if extra.contains(&"--live") {
        drop(python3());
    }
    let mut child = spawn_guarded(
        beamtwin_command("serve --listen 127.0.0.1:0", extra)
            .expect("serve starts")
            .stderr(Stdio::piped())
            .stdout(Stdio::null()),
    )
    .expect("serve starts");
    let err = child.stderr.take().expect("serve starts");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut live_port = None;
    loop {
        let line = rx
            .recv_timeout(deadline - Instant::now())
            .expect("serve starts");
        live_port = live_port.or(live_port_of(&line));
        if let Some(rest) = line.split("listening on ").nth(1) {
            let addr = rest
                .split_whitespace()
                .next()
                .expect("serve starts")
                .to_string();
            return (child, addr, live_port, rx);
        }
    }
}

/// The tests' own Python (a venv under `target/test-python` with the pinned
/// `tests/python/requirements.txt`: the official MCAP reader, pyarrow, websockets, NumPy, SciPy,
/// python-control), made on first use by `tests/python/venv.sh` — once, even when several test
/// binaries ask at the same time. A command for it, run in the `tests` folder.
pub fn python3() -> Command {
    static PYTHON: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    let python = PYTHON.get_or_init(|| {
        set_up_in_target(
            "python/venv.sh",
            "test-python",
            "the tests' Python environment could not be made (tests/python/venv.sh)",
        )
    });
    let mut c = Command::new(python);
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// The Foxglove client (`python/live_client.py`, no Foxglove code) against a live server on
/// `port` until it closes (at most `timeout_s`), with its `T:NAME:VALUE` parameter sets; its
/// JSON summary (panics, with the client's stderr, when the client fails).
pub fn live_client(port: u16, timeout_s: u32, sets: &[&str]) -> Value {
    let (port, timeout) = (port.to_string(), timeout_s.to_string());
    let mut args = vec!["python/live_client.py", port.as_str(), timeout.as_str()];
    args.extend(sets);
    let out = python3().args(&args).output().expect("python3 runs");
    assert!(
        out.status.success(),
        "client: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the client's JSON summary")
}

/// The tests' Node.js packages (Foxglove's own client library `@foxglove/ws-protocol`,
/// `@foxglove/schemas`, `ws`, `ajv`, `protobufjs`, pinned in `tests/node/package-lock.json`),
/// installed on first use under `target/test-node` by `tests/node/install.sh` — once, even when
/// several test binaries ask at the same time. Their `node_modules` folder. Panics, pointing to
/// `tests/run`, when Node.js or npm is missing or the install fails: no live-view test skips.
pub fn node_modules() -> PathBuf {
    static MODULES: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    MODULES
        .get_or_init(|| {
            set_up_in_target(
                "node/install.sh",
                "test-node",
                "the tests' Node.js packages could not be installed (tests/node/install.sh; \
                 tests/run installs Node.js and npm where missing, then runs it)",
            )
        })
        .clone()
}

/// Run the set-up script `script` (relative to this crate) on `target/NAME` (the build's target
/// folder, beside the binary) and return the path it prints; `failure` is the panic's message.
/// The scripts lock and make their folder once, so parallel test binaries may all call it.
fn set_up_in_target(script: &str, name: &str, failure: &str) -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    let target = beamtwin_path()
        .ok()
        .and_then(|b| b.parent().and_then(|d| d.parent()).map(Path::to_path_buf))
        .unwrap_or_else(|| here.join("../target"));
    let out = Command::new("bash")
        .arg(here.join(script))
        .arg(target.join(name))
        .stderr(Stdio::inherit())
        .output()
        .unwrap_or_else(|e| panic!("bash runs tests/{script}: {e}"));
    assert!(out.status.success(), "{failure}");
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}

/// Foxglove's own client library (`tests/node/live_client.cjs`: `@foxglove/ws-protocol`
/// offering `foxglove.sdk.v1`, no code of this repository) against a live server on
/// `opts["port"]` until the server closes; `opts` as that file says (`timeout_s`, `ops`,
/// `keep`, `stagger_ms`, `ready_file`, `subprotocol`). Its JSON summary (panics, with the
/// client's stderr, when the client fails).
pub fn node_client(opts: &Value) -> Value {
    let modules = node_modules();
    let out = Command::new("node")
        .arg("node/live_client.cjs")
        .arg(opts.to_string())
        .env("NODE_PATH", &modules)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("node runs (tests/run installs Node.js where missing)");
    assert!(
        out.status.success(),
        "node client {opts}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "the node client's JSON summary ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// A tmux server of its own (socket named after `tag` and this process) running `shell` in a
/// 132×44 window: a real terminal for the consoles. Killed when dropped.
pub struct Tmux {
    socket: String,
}

impl Tmux {
    /// Start `shell` in window `bt`.
    pub fn start(tag: &str, shell: &str) -> Tmux {
        let tmux = Tmux {
            socket: format!("beamtwin-{tag}-{}", std::process::id()),
        };
        tmux.cmd(&[
            "new-session",
            "-d",
            "-s",
            "bt",
            "-x",
            "132",
            "-y",
            "44",
            shell,
        ]);
        tmux
    }

    /// Run a tmux command on this server; its stdout.
    pub fn cmd(&self, args: &[&str]) -> String {
        let o = Command::new("tmux")
            .arg("-L")
            .arg(&self.socket)
            .args(args)
            .output()
            .expect("tmux is installed (.ci/run installs it)");
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// Type `keys` into the window.
    pub fn keys(&self, keys: &str) {
        self.cmd(&["send-keys", "-t", "bt", keys]);
    }

    /// The window's text.
    pub fn screen(&self) -> String {
        self.cmd(&["capture-pane", "-p", "-t", "bt"])
    }

    /// The screen once it shows `what`, or as it is after `timeout`.
    pub fn wait_for(&self, what: &str, timeout: Duration) -> String {
        let t0 = Instant::now();
        loop {
            let s = self.screen();
            if s.contains(what) || t0.elapsed() > timeout {
                return s;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["-L", &self.socket, "kill-server"])
            .output();
    }
}

/// `beamtwin ARGS -o LOG 2> ERR` in a tmux window (a real terminal for the consoles), its exit
/// status printed after it (`BEAMTWIN-EXIT=N`).
pub fn in_tmux(tag: &str, args: &str, log: &Path, err: &Path) -> std::io::Result<Tmux> {
    let shell = format!(
        "{} {args} -o {} 2> {}; echo BEAMTWIN-EXIT=$?; sleep 60",
        beamtwin_path()?.display(),
        log.display(),
        err.display()
    );
    Ok(Tmux::start(tag, &shell))
}

/// The port a `--live 127.0.0.1:0` child wrote to its stderr file, once it has (panics after
/// 30 s without).
pub fn live_port_in(err: &Path) -> u16 {
    let t0 = Instant::now();
    loop {
        let said = std::fs::read_to_string(err).unwrap_or_default();
        if let Some(p) = live_port_of(&said) {
            return p;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "no live address in {said}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Every line a child printed, once it has exited: its last lines may still be on their way
/// through the reader thread, so wait for the channel to close (the end of its stderr), at most
/// 5 s per line.
pub fn lines_after_exit(lines: &std::sync::mpsc::Receiver<String>) -> Vec<String> {
    let mut said = Vec::new();
    while let Ok(l) = lines.recv_timeout(Duration::from_secs(5)) {
        said.push(l);
    }
    said
}

/// `beamtwin run --duration 1 --backend BACKEND` with `extra` arguments, which must be refused:
/// exit status 1 and no log written. Returns its stderr, for the reason.
pub fn run_refused(backend: &str, extra: &[&str]) -> String {
    let d = tmp_dir(&format!(
        "run-refused-{}",
        backend.replace(['/', ':', '.'], "_")
    ));
    let log = d.join("refused.mcap");
    let l = log.to_str().expect("a UTF-8 temp path");
    let args = [&["--backend", backend, "-o", l][..], extra].concat();
    let o = beamtwin_line("run --duration 1", &args).expect("beamtwin runs");
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "run on {backend} {extra:?}: {e}");
    assert!(!log.exists(), "run on {backend} {extra:?} wrote a log: {e}");
    e
}

/// A hand-driven protocol client: the library's handshake and link over a plain socket, for
/// tests that send what `run` never would (NaN commands, replays, forgeries).
pub struct RawClient {
    /// The socket, connected to the device.
    pub sock: UdpSocket,
    /// The session.
    pub link: Link,
    /// Every datagram sent, in order (what an eavesdropper would have captured).
    pub sent: Vec<Vec<u8>>,
}

impl RawClient {
    /// HELLO with `key` and `options` until the device's CONFIG (5 s at most).
    pub fn connect(addr: &str, key: &Key, options: &str) -> std::io::Result<RawClient> {
        let sock = UdpSocket::bind("127.0.0.1:0")?;
        sock.connect(addr)?;
        sock.set_read_timeout(Some(Duration::from_millis(200)))?;
        let (hs, hello) = ClientHandshake::start(key, 7, 0, options)
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut buf = [0u8; 2048];
        while Instant::now() < deadline {
            sock.send(&hello)?;
            if let Ok(n) = sock.recv(&mut buf) {
                if let Ok((link, _)) = hs.finish(&buf[..n]) {
                    sock.set_read_timeout(Some(Duration::from_secs(5)))?;
                    return Ok(RawClient {
                        sock,
                        link,
                        sent: vec![hello],
                    });
                }
            }
        }
        Err(std::io::Error::other("no CONFIG within 5 s"))
    }

    /// Seal and send a frame.
    pub fn send(&mut self, f: &Frame) -> std::io::Result<()> {
        let b = self.link.seal(f);
        self.sock.send(&b)?;
        self.sent.push(b);
        Ok(())
    }

    /// The next datagram, as a frame if it is an authentic one of this session.
    pub fn recv(&mut self) -> std::io::Result<Option<Frame>> {
        let mut buf = [0u8; 2048];
        let n = self.sock.recv(&mut buf)?;
        Ok(self.link.receive(&buf[..n]).ok())
    }
}

/// Wait until `path` exists, polling every 20 ms; panics naming it (and `what` it stands for)
/// past `timeout`. A generous bound on a child's progress, not a timing assertion.
pub fn wait_for_file(path: &Path, timeout: Duration, what: &str) {
    let t0 = Instant::now();
    while !path.exists() {
        assert!(
            t0.elapsed() < timeout,
            "{what}: {} never appeared within {timeout:?}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
