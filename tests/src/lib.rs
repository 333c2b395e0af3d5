//! End-to-end tests of beamtwin, driving the `beamtwin` binary the way a user does.
//!
//! The helpers here locate the binary that `cargo test --workspace` builds beside the test
//! executables.
//!
//! ```no_run
//! let out = beamtwin_tests::beamtwin(&["modes", "--json"]).unwrap();
//! assert!(out.status.success());
//! ```

use std::path::PathBuf;
use std::process::{Command, Output};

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

/// A fresh scratch directory for one test (`name` keeps tests apart; the process id keeps runs
/// apart).
pub fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("beamtwin-{}-{name}", std::process::id()));
    // A leftover from an aborted run is replaced.
    let _ = std::fs::remove_dir_all(&d);
    if let Err(e) = std::fs::create_dir_all(&d) {
        panic!("cannot create {}: {e}", d.display());
    }
    d
}

/// A finished command's stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}
