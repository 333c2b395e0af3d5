//! Runs: one logged closed-loop run on the twin (`simulate`), the same loop against a backend by
//! URL in real time (`run`), the rig emulator behind the network-DAQ protocol (`serve`), the
//! comedi backend's opener, the twin a tick at a time under a caller's command (`stepper`: the Python
//! package and the FMU), and the metrics every run is summarised by.

pub mod comedi;
pub mod live_law;
pub mod metrics;
pub mod rig;
pub mod serve;
pub mod simulate;
pub mod soak;
pub mod stepper;

pub use metrics::{summarise, RunSummary, SummaryInputs};
pub use simulate::{run_meta, simulate, RunResult, RunSpec};
