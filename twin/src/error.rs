//! The twin crate's one error type.

fn location(line: usize, key: &str) -> String {
    match (line, key.is_empty()) {
        (0, true) => "(no position)".into(),
        (0, false) => format!("at key `{key}`"),
        (l, true) => format!("at line {l}"),
        (l, false) => format!("at line {l}, key `{key}`"),
    }
}

/// Everything that can go wrong in `twin`.
#[derive(Debug, thiserror::Error)]
pub enum TwinError {
    /// A config value broke a validation rule.
    #[error("invalid config key `{key}`: {message}")]
    Config {
        /// Dotted TOML path of the offending key.
        key: String,
        /// What is wrong with it.
        message: String,
    },
    /// The TOML could not be parsed or had the wrong shape.
    #[error("cannot parse config {}: {message}", location(*.line, .key))]
    Parse {
        /// The offending key path (empty when there is none, e.g. a syntax error).
        key: String,
        /// Its line, from 1 (0: unknown).
        line: usize,
        /// The parser's message.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A CSV line is wrong (import).
    #[error("{path}, line {line}: {message}")]
    Csv {
        /// The file.
        path: String,
        /// The line, from 1.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// Serialising a config failed.
    #[error("cannot serialise config: {0}")]
    Serialize(String),
    /// A numerical method failed (no root bracketed, singular matrix, ...).
    #[error("numerical failure in {what}: {message}")]
    Numerical {
        /// Which computation.
        what: &'static str,
        /// Details.
        message: String,
    },
    /// Tuning did not reach its targets.
    #[error("tuning did not converge: {0}")]
    Tuning(String),
    /// Building the rapier model failed.
    #[error("cannot build the rapier chain: {0}")]
    Build(String),
    /// The loop, a backend or a log failed.
    #[error(transparent)]
    Hw(#[from] hw::HwError),
    /// An argument of a library call is out of its range (`duration_s`, `excitation`, …; the
    /// command line maps these names to its flags).
    #[error("invalid {name}: {message}")]
    Argument {
        /// The argument's name in the library (snake case).
        name: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// An error with what was being done when it happened.
    #[error("{context}")]
    Context {
        /// What was being done (`controller apf.toml`, `the rig config stored in run.mcap`).
        context: String,
        /// The cause.
        #[source]
        source: Box<TwinError>,
    },
    /// A controller file or parameter is invalid.
    #[error(transparent)]
    Controller(#[from] controller::ControllerError),
}
