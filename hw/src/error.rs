//! The crate's one error type, [`HwError`].

/// Everything that can go wrong at the seam.
#[derive(Debug, thiserror::Error)]
pub enum HwError {
    /// The backend failed to deliver or accept data.
    #[error("backend `{backend}`: {message}")]
    Backend {
        /// Which backend.
        backend: String,
        /// What happened.
        message: String,
    },
    /// A log could not be written or read.
    #[error("log {path}: {message}")]
    Log {
        /// The file.
        path: String,
        /// What happened.
        message: String,
    },
    /// A log is cut short or damaged (`log::read_log_recovering` reads its prefix).
    #[error("log {path} is truncated or damaged: {message}")]
    TruncatedLog {
        /// The file.
        path: String,
        /// What happened and how much was readable.
        message: String,
        /// Samples readable before the damage.
        samples_readable: usize,
    },
    /// An input file cannot be read or an output file cannot be written (`files`).
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What is wrong, a full disk named as such.
        message: String,
    },
    /// A key file cannot be used.
    #[error("key file {path}: {message}")]
    Key {
        /// The file.
        path: String,
        /// What is wrong and what to do.
        message: String,
    },
    /// A controller produced a non-finite command.
    #[error(
        "controller `{law}` produced a non-finite command at t = {time_s} s; actuator set to 0 V"
    )]
    NonFiniteCommand {
        /// The law's name.
        law: String,
        /// When.
        time_s: f64,
    },
}
