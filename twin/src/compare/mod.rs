//! `beamtwin compare A.mcap B.mcap`: how far two runs are apart — typically the twin (A) against
//! the rig (B), or a run against a reference for regression.
//!
//! 1. Both logs are resampled (linear interpolation) onto their common rate, the lower of the
//!    two. The offset of B against A is the peak of the cross-correlation of the accelerometer
//!    channels over the first `align_window_s` ([`crate::ident::sysid::estimate_delay`], refined below one
//!    sample), or a marker in both (the accelerometer's onset), or given, or none.
//! 2. On the overlap (optionally from `skip_s` into it): NRMSE ‖b − a‖/‖a − ā‖ and the correlation of the accelerometer, the PZT
//!    sensor and the actuator drive (D/A + generator, the amplifier input).
//! 3. Each log is identified on its own ([`crate::ident::from_log`]: f, ζ, φ per mode, ERA beside
//!    the fit), its settling time (5 % of the first 0.4 s peak) and peak drive taken; the
//!    differences B − A are metrics too.
//! 4. Every metric can carry a `--fail-above METRIC=VALUE` threshold on its magnitude;
//!    [`Comparison::passed`] says whether all held.
//!
//! [`write_report`] draws the pictures (overlaid time series, spectra, Lissajous figures, error
//! over time, H1 when both logs have a drive) and writes one self-contained HTML report (PNGs
//! inlined) and a Markdown summary beside them.

mod align;
mod options;
mod pictures;
mod result;
#[cfg(test)]
mod tests;
mod text;

pub use align::*;
pub use options::*;
pub use pictures::*;
pub use result::*;
