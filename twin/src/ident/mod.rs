//! Identification: damped-sinusoid fits and matrix pencil, subspace identification (ERA and
//! covariance SSI with a stabilisation diagram, clustering and jackknife intervals), spectra
//! (Welch/H1, delay by cross-correlation), f, ζ and the Lissajous phase lags from run logs, and
//! the twin's own free-decay experiment.

pub mod experiment;
pub mod fit;
pub mod from_log;
pub mod subspace;
pub mod sysid;

pub use from_log::{
    combine, detect_excitation, identify_log, ExcitationDetected, Identification,
    LogIdentification, ModeIdentification,
};
