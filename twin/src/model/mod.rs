//! The twin itself: the rapier3d multibody chain (layout, joint parameters, the beam), its
//! linear model and step-map modal analysis, the placement of its band modes at the physical
//! model's, the signal chain, the excitations and the twin behind `hw::Backend`.

pub mod backend;
pub mod chain;
pub mod excitation;
pub mod layout;
pub mod linear;
pub mod modal;
pub mod params;
pub mod placement;
pub mod signal_chain;
pub mod tuning;

pub use backend::TwinBackend;
pub use chain::{Beam, BeamOutputs, ChainState};
pub use excitation::Excitation;
pub use layout::ChainLayout;
pub use linear::LinearChain;
pub use modal::{twin_modes, TwinMode};
pub use params::{JointParams, PlacedMode, StepPlacement};
pub use signal_chain::SignalChain;
pub use tuning::{tuned_params, twin_params};
