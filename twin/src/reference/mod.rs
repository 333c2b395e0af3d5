//! Independent references the twin is checked against: analytic Euler–Bernoulli (Eq. 3, with
//! and without the tip mass), a Hermite FE beam, and the shared generalized eigen-solver.

pub mod analytic;
pub mod eigen;
pub mod fe;

pub use analytic::Cantilever;
pub use fe::{FeBeam, FeMode, FeOptions};
