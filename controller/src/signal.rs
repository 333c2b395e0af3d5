//! The signals at the seam, shared by every law and every backend: one [`Sample`] of the input
//! channels, the [`Command`] a law returns, the [`Input`] channel a law reads, and the
//! [`Internals`] a law exposes for the log.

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

/// Which input channel a law reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// The accelerometer (the paper's laws).
    Accelerometer,
    /// The PZT sensor patch (strain: a position-like signal, nearly collocated with the actuator).
    PztSensor,
}

impl Input {
    pub(crate) fn read(self, s: &Sample) -> f64 {
        match self {
            Input::Accelerometer => s.accel_v,
            Input::PztSensor => s.pzt_sensor_v,
        }
    }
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
