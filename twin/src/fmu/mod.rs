//! The twin as a Functional Mock-up Unit (FMI 2.0 and 3.0 co-simulation): the one table of its
//! variables (`variables`), the `modelDescription.xml` generated from it with the FMU's GUID /
//! instantiation token (`description`), and the `.fmu` archive (`package`). The C ABI that a
//! host loads is the `beamtwin-fmu` crate (`fmu/`), over [`crate::runs::stepper`].

pub mod description;
pub mod package;
pub mod variables;

pub use description::{model_description, token, FmiVersion, FmuSettings};
pub use package::{write_fmu, FmuFiles, MODEL_IDENTIFIER};
pub use variables::{Causality, Kind, Variable, VARIABLES};
