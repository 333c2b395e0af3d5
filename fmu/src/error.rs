//! `FmuError`, the crate's one error enum: every refusal the ABI logs to the host.

use twin::error::TwinError;

/// Why a call was refused (the message the host's logger receives).
#[derive(Debug, thiserror::Error)]
pub enum FmuError {
    /// A resource file is missing or unreadable.
    #[error("cannot read the FMU resource {path}: {message}")]
    Resource {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// The host's GUID / instantiation token is not this FMU's.
    #[error("the {what} {given} is not this FMU's ({expected}): its modelDescription.xml and resources do not belong together")]
    Token {
        /// `GUID` or `instantiation token`.
        what: &'static str,
        /// What the host passed.
        given: String,
        /// What the resources give.
        expected: String,
    },
    /// The twin refused (a bad config key, a bad parameter, a non-finite state).
    #[error(transparent)]
    Twin(#[from] TwinError),
    /// A call that the current state does not allow.
    #[error("{call} is not allowed {state}")]
    Order {
        /// The function called.
        call: &'static str,
        /// The state it was called in ("after fmi2Instantiate", …).
        state: &'static str,
    },
    /// A value reference the FMU does not have, or of another type.
    #[error("value reference {vr} is not a {kind} variable of this FMU")]
    UnknownVr {
        /// The value reference.
        vr: u32,
        /// The type the call asked for.
        kind: &'static str,
    },
    /// A variable the host may not set now.
    #[error("variable `{name}` cannot be set {when}")]
    NotSettable {
        /// The variable.
        name: &'static str,
        /// Why not.
        when: &'static str,
    },
    /// A non-finite value for a real variable.
    #[error("variable `{name}` must be finite, got {value}")]
    NotFinite {
        /// The variable.
        name: &'static str,
        /// The value.
        value: f64,
    },
    /// A value out of the variable's range.
    #[error("variable `{name}`: {message}")]
    Value {
        /// The variable.
        name: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// A communication step that is not a whole number of ticks.
    #[error("communication step {step_s} s is not a whole positive number of the twin's {tick_s} s ticks")]
    Step {
        /// The step asked for.
        step_s: f64,
        /// The tick.
        tick_s: f64,
    },
    /// A communication point that is not the FMU's time.
    #[error("communication point {given_s} s is not the FMU's time {expected_s} s")]
    Time {
        /// The host's current communication point.
        given_s: f64,
        /// The FMU's time.
        expected_s: f64,
    },
    /// An argument the host passed is unusable (a null pointer, a bad string).
    #[error("{0}")]
    Argument(String),
    /// Something the FMU does not provide (canGetAndSetFMUstate="false", …).
    #[error("{0} is not provided by this FMU")]
    Unsupported(&'static str),
    /// A panic inside the twin, caught at the ABI.
    #[error("internal error (a panic, caught): {0}")]
    Panic(String),
}
