//! # hw — the seam between beamtwin's control laws and the world
//!
//! A [`Backend`] is anything that delivers input samples and takes actuator commands once per
//! tick: the in-process twin, or a real DAQ. [`Ticker`] is the one control loop all of them
//! share (read a sample, let the [`controller::Controller`] compute, the safety layer, write the
//! command, advance); [`run_loop`] drives it to the end.
//! Nothing here knows about rapier. On every exit path the loop commands 0 V. [`log`] writes and
//! reads the MCAP run logs every backend shares (one schema for twin and rig); [`writer`] records
//! them on a thread of its own, so a tick never waits for a file.
//!
//! ```
//! use controller::{Command, OpenLoop, Sample};
//! use hw::{run_loop, Backend, HwError, LoopOptions};
//! use hw::safety::SafetyLimits;
//!
//! /// A backend that counts ticks and remembers the last command.
//! struct Counter { t: f64, last: f64 }
//! impl Backend for Counter {
//!     fn sample_period_s(&self) -> f64 { 0.002 }
//!     fn read_sample(&mut self) -> Result<Sample, HwError> {
//!         Ok(Sample { time_s: self.t, ..Sample::default() })
//!     }
//!     fn write_command(&mut self, c: &Command) -> Result<(), HwError> { self.last = c.dac_v; Ok(()) }
//!     fn tick(&mut self) -> Result<(), HwError> { self.t += 0.002; Ok(()) }
//! }
//!
//! let mut b = Counter { t: 0.0, last: 1.0 };
//! let safety = SafetyLimits { dac_limit_v: 5.0, slew_v_per_s: f64::INFINITY };
//! let opts = LoopOptions { ticks: 10, safety, stop: None, pace: None };
//! let report = run_loop(&mut b, &mut OpenLoop, &opts, |_, _, _| {}).unwrap();
//! assert_eq!(report.ticks, 10);
//! assert_eq!(b.last, 0.0);
//! ```

#[cfg(feature = "comedi")]
pub mod comedi;
pub mod comedi_ranges;
pub mod error;
pub mod exchange;
pub mod files;
pub mod log;
pub mod protocol;
pub mod realtime;
pub mod safety;
pub mod text;
pub mod tick;
pub mod udp;
pub mod writer;

pub use error::HwError;
pub use exchange::{Probes, Tick, TickTiming};
pub use tick::{run_loop, Backend, LoopOptions, LoopReport, Ticker};
