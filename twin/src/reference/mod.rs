//! Independent references the twin is checked against: analytic Euler–Bernoulli (Eq. 3, with
//! and without the tip mass), a Hermite FE beam, the physical model (the FE beam calibrated to
//! `[targets]`, with its damping law) and the shared generalized eigen-solver.

pub mod analytic;
pub mod eigen;
pub mod fe;
pub mod physical;

pub use analytic::Cantilever;
pub use fe::{FeBeam, FeMode, FeOptions};
pub use physical::{Calibration, FittedParams, PhysicalModel};
