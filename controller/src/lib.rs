//! # controller — beamtwin's discrete-time control laws and signal blocks
//!
//! Pure code: no rapier, no I/O, no clock. Time comes in as an argument, so the same law runs
//! against the twin or against a real DAQ unchanged. A law implements [`Controller`]:
//! it sees one [`Sample`] of the input channels per tick and returns the [`Command`] to write.
//!
//! It holds the seam (the trait and its data), the open-loop law, the paper's laws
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
pub mod state_space;

pub use blocks::{DelayLine, HighPass1, LowPass1, Resonator, MAX_DELAY_S};
pub use config::{toml_error_location, ControllerConfig, Law};
pub use error::ControllerError;
pub use laws::{
    Apf, Input, Ppf, PpfFilter, SensingPath, SlidingMode, Switching, MAX_LOOP_GAIN_V_PER_V,
};
pub use state_space::{StateSpace, StateSpaceParams, MAX_STATE_SPACE_ORDER};

/// One sample of the input channels, as the DAQ delivers them (volts at the A/D).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Sample time.
    pub time_s: f64,
    /// Accelerometer charge-amplifier output.
    pub accel_v: f64,
    /// PZT-sensor charge-amplifier output.
    pub pzt_sensor_v: f64,
}

/// What a law asks the D/A to output this tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// D/A output voltage (before the high-voltage amplifier).
    pub dac_v: f64,
}

/// A discrete-time control law.
pub trait Controller {
    /// Short name for logs.
    fn name(&self) -> &str;
    /// One tick: `dt_s` is the time since the previous sample.
    fn step(&mut self, sample: &Sample, dt_s: f64) -> Command;
    /// Forget all internal state.
    fn reset(&mut self);
    /// Internal signals after the last step, for logs (`/controller/state`).
    fn internals(&self) -> Internals {
        Internals::default()
    }
    /// The law's small-signal discrete model from accelerometer volts to D/A volts, if it
    /// has one (switching laws do not: sgn has no finite gain at 0).
    fn linear_model(&self) -> Option<analysis::Siso> {
        None
    }
    /// The law's small-signal discrete model from its input channels (in order) to D/A volts:
    /// by default [`Controller::linear_model`] read as the accelerometer's. A law on another
    /// channel, or on both (`state_space`), says which.
    fn law_model(&self) -> Option<analysis::LawModel> {
        self.linear_model()
            .map(|m| analysis::LawModel::single(Input::Accelerometer, &m))
    }
    /// The law itself, for [`Controller::carry_state`] (a wrapper forwards its law's).
    fn running(&self) -> Option<Running<'_>> {
        None
    }
    /// Bumpless retuning (#25 item 4): take the running state of `old` — the law this one
    /// replaces at a tick boundary — where it is the same kind of law: delay-line history,
    /// filter states, controller state, so a parameter change never restarts the law from rest
    /// (its output never drops to 0 V for a delay). A law of another kind leaves this one at
    /// rest (the default).
    fn carry_state(&mut self, old: &dyn Controller) {
        let _ = old;
    }
}

/// A running law by its kind: what [`Controller::carry_state`] reads from the law it replaces.
#[derive(Debug, Clone, Copy)]
pub enum Running<'a> {
    /// APF.
    Apf(&'a Apf),
    /// A sliding-mode law (with its APF term, if any).
    SlidingMode(&'a SlidingMode),
    /// PPF.
    Ppf(&'a Ppf),
    /// A state-space law.
    StateSpace(&'a StateSpace),
}

/// Internal signals a law exposes for logging.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Internals {
    /// The delayed, filtered acceleration a_c (Eq. 17–18), D/A-side volts.
    pub filtered_v: Option<f64>,
    /// The sliding variable s_a (Eq. 40).
    pub sliding_v: Option<f64>,
    /// PPF filter outputs (one per filtered mode).
    pub ppf_v: Option<[f64; 2]>,
    /// A state-space law: the Euclidean norm of its state x[k+1] after the step.
    pub state_norm: Option<f64>,
    /// A state-space law: its output gain·(C x + D y) before the D/A clamp (V).
    pub output_v: Option<f64>,
}

/// No control: the actuator stays at 0 V (the paper's open-loop runs).
#[derive(Debug, Clone, Copy, Default)]
pub struct OpenLoop;

impl Controller for OpenLoop {
    fn name(&self) -> &str {
        "open-loop"
    }
    fn step(&mut self, _sample: &Sample, _dt_s: f64) -> Command {
        Command { dac_v: 0.0 }
    }
    fn reset(&mut self) {}
    fn linear_model(&self) -> Option<analysis::Siso> {
        Some(analysis::Siso::gain(0.0))
    }
}

/// The usual imports.
pub mod prelude {
    pub use crate::analysis::{close_loop, discrete_modes, hurwitz_stable, Plant, Siso};
    pub use crate::blocks::{DelayLine, HighPass1, LowPass1};
    pub use crate::config::{ControllerConfig, Law};
    pub use crate::error::ControllerError;
    pub use crate::laws::{Apf, Input, Ppf, PpfFilter, SensingPath, SlidingMode, Switching};
    pub use crate::state_space::{StateSpace, StateSpaceParams};
    pub use crate::{Command, Controller, Internals, OpenLoop, Running, Sample};
}
