//! What several commands share: the rig argument, value parsers for numbers with a range, the
//! one stop flag (Ctrl-C/SIGTERM), the one JSON-or-text printer, and the one error report that
//! maps the library's argument names to this program's flags.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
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
            Some(p) => hw::protocol::Key::load(p)?,
            None => hw::protocol::Key::NONE,
        })
    }
}

/// Refuse to write `output` over one of the command's own inputs (#16 item 6: `import -o` onto
/// its CSV and `simulate --beam X -o X` destroyed what they read). Paths are compared after
/// resolving links; an output that does not exist yet cannot be an input.
pub fn refuse_overwrite<'a>(
    output: &Path,
    flag: &str,
    inputs: impl IntoIterator<Item = &'a Path>,
) -> Result<()> {
    let Ok(out) = output.canonicalize() else {
        return Ok(());
    };
    for input in inputs {
        if input.canonicalize().is_ok_and(|i| i == out) {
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
        Some(p) => BeamConfig::from_file(p).with_context(|| format!("loading {}", p.display()))?,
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

/// The one stop flag, set by Ctrl-C and SIGTERM (installed on first use).
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    if let Some(f) = FLAG.get() {
        return Ok(f.clone());
    }
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    ctrlc::set_handler(move || f.store(true, std::sync::atomic::Ordering::Relaxed))
        .context("installing the Ctrl-C/SIGTERM handler")?;
    Ok(FLAG.get_or_init(|| flag).clone())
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
    out
}
