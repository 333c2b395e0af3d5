//! The `.fmu` archive: `modelDescription.xml`, `binaries/linux64/beamtwin.so` (the
//! `beamtwin-fmu` library) and `resources/` (the rig and the settings), zipped.

use std::io::Write;
use std::path::Path;

use super::description::{model_description, FmiVersion, FmuSettings};
use crate::config::BeamConfig;
use crate::error::TwinError;

/// The FMU's model identifier: the shared library's name inside the archive.
pub const MODEL_IDENTIFIER: &str = "beamtwin";

/// The platform folder of the library inside the archive (FMI 2.0 / FMI 3.0 names).
pub fn platform_dir(v: FmiVersion) -> &'static str {
    match v {
        FmiVersion::Fmi2 => "linux64",
        FmiVersion::Fmi3 => "x86_64-linux",
    }
}

/// The text files of an FMU: its description and resources.
#[derive(Debug, Clone)]
pub struct FmuFiles {
    /// `modelDescription.xml`.
    pub description: String,
    /// `resources/fmu.toml` (the settings).
    pub fmu_toml: String,
    /// `resources/rig.toml` (the rig, as `BeamConfig::to_toml_string` writes it).
    pub rig_toml: String,
    /// The FMI version.
    pub fmi_version: FmiVersion,
}

impl FmuFiles {
    /// The files of an FMU of the rig `cfg` with settings `s`.
    pub fn new(cfg: &BeamConfig, s: &FmuSettings) -> Result<Self, TwinError> {
        let fmu_toml = s.to_toml_string()?;
        let rig_toml = cfg.to_toml_string()?;
        // What the library will parse at instantiation must parse now.
        BeamConfig::from_toml_str(&rig_toml)?;
        Ok(FmuFiles {
            description: model_description(s, cfg, &fmu_toml, &rig_toml),
            fmu_toml,
            rig_toml,
            fmi_version: s.fmi_version,
        })
    }
}

/// Write the FMU of `files` with the shared library `library` (its bytes) to `out`.
pub fn write_fmu(out: &Path, files: &FmuFiles, library: &[u8]) -> Result<(), TwinError> {
    let io = |e: std::io::Error| TwinError::Io {
        path: out.display().to_string(),
        source: e,
    };
    let zerr = |e: zip::result::ZipError| TwinError::Io {
        path: out.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    };
    let file = std::fs::File::create(out).map_err(io)?;
    let mut zip = zip::ZipWriter::new(file);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .unix_permissions(0o644);
    let lib = format!(
        "binaries/{}/{MODEL_IDENTIFIER}.so",
        platform_dir(files.fmi_version)
    );
    for (name, bytes) in [
        ("modelDescription.xml", files.description.as_bytes()),
        (lib.as_str(), library),
        ("resources/fmu.toml", files.fmu_toml.as_bytes()),
        ("resources/rig.toml", files.rig_toml.as_bytes()),
    ] {
        let opts = if name.ends_with(".so") {
            opts.unix_permissions(0o755)
        } else {
            opts
        };
        zip.start_file(name, opts).map_err(zerr)?;
        zip.write_all(bytes).map_err(io)?;
    }
    zip.finish().map_err(zerr)?;
    Ok(())
}

/// The file name of the `beamtwin-fmu` shared library a cargo build writes.
pub const LIBRARY_FILE: &str = "libbeamtwin_fmu.so";

/// The `beamtwin-fmu` library beside the executable `exe` (a workspace build puts both in
/// `target/debug/` or `target/release/`); the error says how to build it.
pub fn library_beside(exe: &Path) -> Result<std::path::PathBuf, TwinError> {
    let dir = exe.parent().unwrap_or(Path::new("."));
    let lib = dir.join(LIBRARY_FILE);
    if lib.is_file() {
        Ok(lib)
    } else {
        let release = if dir.ends_with("release") {
            " --release"
        } else {
            ""
        };
        Err(TwinError::Argument {
            name: "library",
            message: format!(
                "the FMU's shared library {} is missing: build it with `cargo build --workspace --lib{release}` (or give its path with --library)",
                lib.display()
            ),
        })
    }
}
