//! Shadow mode (#27): a steady-state Kalman filter on the twin's exported plant that runs beside
//! a run (twin or rig), fed each tick's command and measurements, with its virtual sensors, the
//! innovations and their NIS, and a detector that names what parted: a sensor, the model, the
//! actuator.
//!
//! `messages` (the `/shadow/*` channels) → `chi2` (the χ² tail and quantile) → `estimator`
//! (the filter bank and virtual sensors, sans I/O) → `detector` (windowed χ² tests and their
//! classification) → `tracker` (covariance SSI on a sliding window: f1, f2 with intervals, a
//! moved mode's alarm) → `stage` (the estimator on a run's log writer thread); `summary` reads
//! a log's shadow channels back (`identify`, `compare`).

pub mod chi2;
pub mod detector;
pub mod estimator;
pub mod messages;
pub mod stage;
pub mod summary;
#[cfg(test)]
mod tests;
pub mod tracker;

pub use detector::{Detector, DetectorSpec};
pub use estimator::{Shadow, ShadowInput, ShadowModel, ShadowSpec, ShadowStep};
pub use messages::{
    AlarmKind, ModeEstimate, ShadowAlarm, ShadowModes, ShadowResidual, ShadowState, TrackedMode,
};
pub use stage::{ShadowReport, ShadowStage};
pub use summary::{log_summary, summary_text, LogShadow, ShadowLogSummary};
pub use tracker::{ModalTracker, TrackerSpec};
