//! The render crate's one error type.

/// Everything that can go wrong while rendering or encoding.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No graphics adapter could be opened.
    #[error(
        "no graphics adapter for backend `{backend}`: {message}. On a machine without a GPU \
         install Mesa's CPU Vulkan driver (Debian/Ubuntu: `apt-get install mesa-vulkan-drivers`), \
         or pick another backend with BEAMTWIN_WGPU_BACKEND=vulkan|gl|metal|dx12"
    )]
    NoAdapter {
        /// The backend(s) asked for.
        backend: String,
        /// What wgpu said.
        message: String,
    },
    /// The adapter refused a device or a resource.
    #[error("graphics device: {0}")]
    Device(String),
    /// A bad request (size, value, option).
    #[error("invalid render option `{key}`: {message}")]
    Input {
        /// The offending option.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// Writing or reading a file.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What happened.
        message: String,
    },
    /// The video or image encoder failed.
    #[error("encoding {format}: {message}")]
    Encode {
        /// mp4, gif, png.
        format: &'static str,
        /// What happened.
        message: String,
    },
}

pub(crate) fn input(key: &str, message: impl Into<String>) -> RenderError {
    RenderError::Input {
        key: key.to_string(),
        message: message.into(),
    }
}

pub(crate) fn io(path: &std::path::Path, e: impl std::fmt::Display) -> RenderError {
    RenderError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}
