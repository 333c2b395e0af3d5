//! The seam every law implements: the [`Controller`] trait (a tick's step, the law's small-signal
//! model for analysis, bumpless retuning) and [`OpenLoop`], the law that commands 0 V.

use crate::analysis;
use crate::signal::{Command, Input, Internals, Sample};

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
    /// The law itself, for [`Controller::carry_state`] to recognise its own kind by
    /// downcasting (a wrapper forwards its law's).
    fn running(&self) -> Option<&dyn std::any::Any> {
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
