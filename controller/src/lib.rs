//! # controller — beamtwin's discrete-time control laws and signal blocks
//!
//! Pure code: no rapier, no I/O, no clock. Time comes in as an argument, so the same law runs
//! against the twin or against a real DAQ unchanged. A law implements [`Controller`]:
//! it sees one [`Sample`] of the input channels per tick and returns the [`Command`] to write.
//!
//! It holds the seam ([`seam`]: the trait and the open-loop law; [`signal`]: its data), the
//! paper's laws
//! ([`laws`]: APF Eq. 15, switching and saturated sliding-mode control Eqs. 44–46, the combined
//! law Eqs. 41–42) plus positive position feedback, the signal blocks they are built from
//! ([`blocks`]: Tustin low- and high-pass, a prewarped resonator, a fractional delay line for the
//! phase-shift time Δt), TOML parameters ([`config`]) and linear analysis ([`analysis`]: each
//! block's exact state-space model, closed-loop eigenvalues, the Hurwitz check of Eq. 20).
//!
//! ```
//! use controller::prelude::*;
//!
//! let mut lp = LowPass1::new(35.0, 0.002).unwrap();
//! let mut law = OpenLoop;
//! let s = Sample { time_s: 0.0, accel_v: 1.0, pzt_sensor_v: 0.0 };
//! assert_eq!(law.step(&s, 0.002).dac_v, 0.0);
//! let y = lp.step(1.0);
//! assert!(y > 0.0 && y < 1.0);
//! ```

pub mod analysis;
pub mod blocks;
pub mod config;
pub mod error;
pub mod laws;
pub mod seam;
pub mod signal;
pub mod state_space;

pub use blocks::{DelayLine, HighPass1, LowPass1, Resonator, MAX_DELAY_S};
pub use config::{toml_error_location, ControllerConfig, Law};
pub use error::ControllerError;
pub use laws::{Apf, Ppf, PpfFilter, SensingPath, SlidingMode, Switching, MAX_LOOP_GAIN_V_PER_V};
pub use seam::{Controller, OpenLoop};
pub use signal::{Command, Input, Internals, Sample};
pub use state_space::{StateSpace, StateSpaceParams, MAX_STATE_SPACE_ORDER};

/// The usual imports.
pub mod prelude {
    pub use crate::analysis::{close_loop, discrete_modes, hurwitz_stable, Plant, Siso};
    pub use crate::blocks::{DelayLine, HighPass1, LowPass1};
    pub use crate::config::{ControllerConfig, Law};
    pub use crate::error::ControllerError;
    pub use crate::laws::{Apf, Ppf, PpfFilter, SensingPath, SlidingMode, Switching};
    pub use crate::seam::{Controller, OpenLoop};
    pub use crate::signal::{Command, Input, Internals, Sample};
    pub use crate::state_space::{StateSpace, StateSpaceParams};
}
