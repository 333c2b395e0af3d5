//! What several commands share: the rig argument, value parsers for numbers with a range, the
//! one stop flag (Ctrl-C/SIGTERM/SIGHUP) and its run phase, the one JSON-or-text printer, and
//! the one error report that maps the library's argument names to this program's flags.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

use anyhow::{Context, Result};
use serde::Serialize;
use twin::config::BeamConfig;
use twin::error::TwinError;

/// `--beam FILE`: the rig config; the embedded Qiu et al. 2009 rig without it.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct RigArg {
    /// Rig config (TOML); default: the embedded Qiu et al. 2009 rig.
    #[arg(long)]
    pub beam: Option<PathBuf>,
}

impl RigArg {
    /// Load and validate the rig.
    pub fn load(&self) -> Result<BeamConfig> {
        load_rig(self.beam.as_deref(), None)
    }
}

/// `--key-file FILE` and `--insecure`: how a network-DAQ link is secured (hw/PROTOCOL.md).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct LinkKeyArg {
    /// The rig key (from `beamtwin keygen`), the same file on both sides. Without one the link
    /// is unauthenticated and allowed over loopback only.
    #[arg(long)]
    pub key_file: Option<PathBuf>,
    /// Allow a non-loopback address without a key: anyone who can reach the port can then
    /// drive the amplifier. For a network you trust, and tests.
    #[arg(long)]
    pub insecure: bool,
}

impl LinkKeyArg {
    /// The key ([`hw::protocol::Key::NONE`] without `--key-file`).
    pub fn key(&self) -> Result<hw::protocol::Key> {
        Ok(match &self.key_file {
            Some(p) => {
                hw::protocol::Key::load(p).with_context(|| format!("--key-file {}", p.display()))?
            }
            None => hw::protocol::Key::NONE,
        })
    }
}

/// Refuse, before any work, to write `output` over one of the command's own inputs (#16 item 6:
/// `import -o` onto its CSV and `simulate --beam X -o X` destroyed what they read). Files are
/// compared by identity (device and inode: a hard link or another spelling is the same file);
/// an output that does not exist yet cannot be an input. The writers check again when they
/// write (`hw::files::claim`), against every file the command read.
pub fn refuse_overwrite<'a>(
    output: &Path,
    flag: &str,
    inputs: impl IntoIterator<Item = &'a Path>,
) -> Result<()> {
    for input in inputs {
        if hw::files::same_file(input, output) {
            anyhow::bail!(
                "{flag} {} is also an input of this command: refusing to overwrite it",
                output.display()
            );
        }
    }
    Ok(())
}

/// Load the rig (`beam` or the embedded one), with N overridden.
pub fn load_rig(beam: Option<&Path>, segments: Option<usize>) -> Result<BeamConfig> {
    let mut cfg = match beam {
        Some(p) => BeamConfig::from_file(p).with_context(|| format!("--beam {}", p.display()))?,
        None => BeamConfig::qiu2009(),
    };
    if let Some(n) = segments {
        cfg.twin.segments = n;
        cfg.validate()
            .with_context(|| "--segments gives an invalid twin.segments".to_string())?;
    }
    Ok(cfg)
}

fn number(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be finite, got {s}"))
    }
}

/// A finite number > 0.
pub fn positive(s: &str) -> std::result::Result<f64, String> {
    let v = number(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be > 0, got {v}"))
    }
}

/// A finite number >= 0.
pub fn non_negative(s: &str) -> std::result::Result<f64, String> {
    let v = number(s)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("must be >= 0, got {v}"))
    }
}

/// A value parser for a finite number in `[lo, hi]`, the bounds in its error (#24 item 8: no
/// number a user can type reaches a conversion that panics, e.g. a `Duration` from seconds).
pub fn ranged(
    lo: f64,
    hi: f64,
) -> impl Fn(&str) -> std::result::Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let v = number(s)?;
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(format!("must be in [{lo}, {hi}], got {s}"))
        }
    }
}

/// A pacing speed (times real time) for a watched run or a training session: 0.01–100.
pub fn speed(s: &str) -> std::result::Result<f64, String> {
    ranged(0.01, 100.0)(s)
}

/// The longest wait a flag may ask for (s): an hour.
pub const MAX_WAIT_S: f64 = 3600.0;

/// A number > 0, infinity allowed (no limit).
pub fn positive_or_infinite(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be > 0 (inf for no limit), got {s}"))
    }
}

/// Print `value` as pretty JSON, or else the text `text()` makes.
pub fn print_json_or<T: Serialize>(
    json: bool,
    value: &T,
    text: impl FnOnce() -> String,
) -> Result<()> {
    use std::io::Write;
    let out = if json {
        serde_json::to_string_pretty(value)? + "\n"
    } else {
        text()
    };
    // A write error (a closed pipe, a terminal that went away) is an error, not a panic.
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(out.as_bytes())
        .and_then(|()| stdout.flush())
        .context("writing the report to standard output")?;
    Ok(())
}

/// How many run phases are open ([`run_phase`]).
static RUN_PHASES: AtomicUsize = AtomicUsize::new(0);

/// The one stop flag, set by Ctrl-C, SIGTERM or SIGHUP (the handler installed on first use).
///
/// A signal during a run phase ([`run_phase`]: a run's loop, a training session, a sweep)
/// raises the flag once, and the loop stops cleanly at its next tick (0 V, log finalised); a
/// second signal, or any signal outside a run phase (loading files, computing modes, reading a
/// log), ends the process at once with the signal's usual status (143 for SIGTERM, 130 for
/// SIGINT; #24 item 9: the flag swallowed SIGTERM in every other phase).
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    if let Some(f) = FLAG.get() {
        return Ok(f.clone());
    }
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])
        .context("installing the Ctrl-C/SIGTERM handler")?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            for sig in signals.forever() {
                if RUN_PHASES.load(Ordering::SeqCst) > 0 && !f.swap(true, Ordering::SeqCst) {
                    continue;
                }
                use std::io::Write;
                let _ = writeln!(
                    std::io::stderr(),
                    "beamtwin: {} received: stopped",
                    signal_name(sig)
                );
                // The default action: the process ends as killed by the signal.
                let _ = signal_hook::low_level::emulate_default_handler(sig);
                std::process::exit(128 + sig);
            }
        })
        .context("starting the signal thread")?;
    Ok(FLAG.get_or_init(|| flag).clone())
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        signal_hook::consts::SIGINT => "SIGINT",
        signal_hook::consts::SIGTERM => "SIGTERM",
        signal_hook::consts::SIGHUP => "SIGHUP",
        _ => "a signal",
    }
}

/// A run phase: while the guard lives, the first signal only raises the stop flag (the loop
/// stops at its next tick); outside one, a signal ends the process. See [`stop_flag`].
pub struct RunPhase(());

/// Open a run phase (the stop flag installed first).
pub fn run_phase() -> Result<RunPhase> {
    stop_flag()?;
    RUN_PHASES.fetch_add(1, Ordering::SeqCst);
    Ok(RunPhase(()))
}

impl Drop for RunPhase {
    fn drop(&mut self) {
        RUN_PHASES.fetch_sub(1, Ordering::SeqCst);
    }
}

/// The one controller resolver ([`twin::config::resolve`]), saying on stderr what a
/// state-space law reports at load: its order and the spectral radius of A, an unstable
/// controller as a warning (allowed: some designs are).
pub fn resolve_controller(arg: &str, tick_s: f64) -> Result<Option<twin::config::ControllerSpec>> {
    use std::io::Write;
    let spec = twin::config::resolve(arg)?;
    if let Some(r) = spec.as_ref().and_then(|s| s.load_report(tick_s)) {
        let _ = writeln!(std::io::stderr(), "{r}");
    }
    Ok(spec)
}

/// Say each warning on stderr (a closed stderr is not an error).
pub fn warn_all(warnings: &[String]) {
    use std::io::Write;
    for w in warnings {
        let _ = writeln!(std::io::stderr(), "warning: {w}");
    }
}

/// Read a run log for analysis: a truncated one (a killed run, a full disk) gives its readable
/// prefix, with a warning on stderr.
pub fn read_log(path: &Path) -> Result<hw::log::RunLog> {
    // hw::log reads through hw::files: a regular file (a FIFO, /dev/zero refused), ≤ 2 GiB.
    let (log, warning) = hw::log::read_log_recovering(path)?;
    warn_all(warning.as_slice());
    Ok(log)
}

/// Create the folder a file is to be written in.
pub fn create_parent(path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    Ok(())
}

/// The flag that sets a library argument.
fn flag(name: &str) -> String {
    match name {
        "duration_s" => "--duration".into(),
        "excitation" => "--excite".into(),
        "import_excitation" => "--excitation".into(),
        other => format!("--{}", other.replace('_', "-")),
    }
}

/// The error chain as one line, each cause once, library argument names as flags.
pub fn report(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for c in e.chain() {
        let part = match c.downcast_ref::<TwinError>() {
            Some(TwinError::Argument { name, message }) => {
                format!("invalid {}: {message}", flag(name))
            }
            _ => c.to_string(),
        };
        // An error that prints its source already (`path: No such file…`) is not followed by
        // that source again (#16 item 9: errors repeated their cause).
        if out.ends_with(&part) || out.contains(&format!("{part}: ")) {
            continue;
        }
        if !out.is_empty() {
            out += ": ";
        }
        out += &part;
    }
    // An error may quote what a file or a peer held: printed cleaned (#24: a training script's
    // `\x1b[2J` reached the terminal raw); its own line breaks stay.
    out.split('\n')
        .map(|l| hw::text::printable(l, 4000))
        .collect::<Vec<_>>()
        .join("\n")
}
