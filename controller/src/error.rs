//! The controller crate's one error type.

/// Bad controller or block parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    /// A parameter broke a rule; `key` names it.
    #[error("invalid controller parameter `{key}`: {message}")]
    Param {
        /// The parameter's name.
        key: String,
        /// What is wrong.
        message: String,
    },
}

pub(crate) fn param(key: &str, message: impl Into<String>) -> ControllerError {
    ControllerError::Param {
        key: key.to_string(),
        message: message.into(),
    }
}
