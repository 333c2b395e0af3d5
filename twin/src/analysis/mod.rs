//! Analysis on the twin's linear models: the modal table of `beamtwin modes` (paper, analytic,
//! FE, untuned and tuned twin), and a law's small-signal loop on the linearised tick map
//! (closed-loop modes, the stable gain range, the Hurwitz check of Eq. 20).

pub mod closed_loop;
pub mod loop_model;
pub mod modes;

pub use closed_loop::analyse;
pub use modes::ModesReport;
