//! What one tick exchanged, as the loop hands it to its hook and the log and live view record
//! it: the sample the law saw, the command written, the tick's timing ([`Tick`]), and what the
//! backend knows beyond the DAQ's channels ([`Probes`]). Producer ([`crate::tick`]) and
//! consumers ([`crate::log`], [`crate::writer`]) share these types.

use controller::{Command, Sample};

/// What a backend knows beyond the DAQ's channels; `None` where it does not.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Probes {
    /// True tip acceleration (m/s²).
    pub tip_accel_mps2: Option<f64>,
    /// True tip deflection (m).
    pub tip_deflection_m: Option<f64>,
    /// Amplifier output reaching the PZT actuator (V).
    pub amp_v: Option<f64>,
    /// Signal-generator voltage at the amplifier input (V).
    pub generator_v: Option<f64>,
    /// The D/A voltage the device held over the period that ended at this sample (a network
    /// DAQ's readback, V): what was applied when a command came late.
    pub dac_held_v: Option<f64>,
    /// The device's number of the sample this tick used (a network DAQ's sequence number; a
    /// tick run on a held sample repeats it, a lost sample skips one).
    pub device_seq: Option<u64>,
}

/// One tick's timing, as `on_tick` sees it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickTiming {
    /// Wake-up (or sample-arrival) lateness against the tick grid (ns).
    pub jitter_ns: u64,
    /// Sample in → command out (ns).
    pub latency_ns: u64,
    /// The deadline was missed or samples were missing.
    pub missed: bool,
}

/// One tick's exchange, as the per-tick hook sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// The sample the law saw.
    pub sample: Sample,
    /// The command actually written (after the safety layer).
    pub command: Command,
    /// Its timing.
    pub timing: TickTiming,
}
