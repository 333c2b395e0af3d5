//! `beamtwin train`: operator training on the twin. A [`Scenario`] (TOML, `assets/scenarios/`)
//! sets the initial controller and excitation, schedules disturbances and faults, states an
//! objective with scoring rules and hints, and carries a reference solution script. A
//! [`Session`] runs it tick by tick on the twin — the same law code as on the rig, the faults
//! applied at the DAQ seam (sensor channel, amplifier) — taking operator actions from the console
//! or from a script, logging everything to MCAP (`/operator/action`, `/scenario/event`, `/score`
//! beside the usual channels) and ending in a [`ScoreCard`]; [`debrief`] sets it against the
//! reference solution's.
//!
//! ```
//! use twin::train::{preset_scenario, Scenario, Script};
//! let s = Scenario::from_toml_str(preset_scenario("tune_apf").unwrap()).unwrap();
//! let reference = Script::from_lines(&s.reference).unwrap();
//! assert!(!reference.lines.is_empty());
//! ```
//!
//! Actions (keys in the console, lines in a script — `T_S ACTION ARGS`, `#` comments):
//! `tap [N_S]`, `arm`, `disarm`, `estop`, `reset` (clear an e-stop), `controller NAME`
//! (a shipped preset or `none`), `set PARAM VALUE` with PARAM `gain` (APF V/V), `dt_ms`
//! (phase-shift delay), `q` (VSC Q as a fraction of full scale), `k_r`, `sigma` (VSC boundary
//! layer, 0 = switching), `report QUANTITY VALUE` (`f1_hz`, `f2_hz`), `hint` (next hint now).

mod debrief;
mod faults;
mod messages;
mod scenario;
mod score;
mod script;
mod session;

pub use debrief::*;
pub use faults::{Faults, FaultyDaq};
pub use messages::{topic, OperatorAction, ScenarioEvent, ScoreState};
pub use scenario::*;
pub use score::*;
pub use script::*;
pub use session::*;
