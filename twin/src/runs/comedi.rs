//! `comedi:///dev/comediN`: the paper's PCL-818HD / PCL-727 cards through libcomedi (cargo
//! feature `comedi`, which needs libcomedi-dev). The raw ↔ volts conversion is
//! `hw::comedi_ranges` (tested without a card); the device calls are `hw::comedi`.

use crate::config::BeamConfig;
use crate::error::TwinError;

/// Open the cards named by the URL's device and the rig's `[comedi]` table.
#[cfg(feature = "comedi")]
pub fn open(dev: &str, cfg: &BeamConfig) -> Result<hw::comedi::ComediDaq, TwinError> {
    Ok(hw::comedi::ComediDaq::open(hw::comedi::ComediConfig {
        device: dev.to_string(),
        channels: cfg.comedi.clone(),
        sample_period_s: cfg.twin.tick_s,
    })?)
}

/// Without the feature: say how to get it.
#[cfg(not(feature = "comedi"))]
pub fn open(dev: &str, _cfg: &BeamConfig) -> Result<std::convert::Infallible, TwinError> {
    Err(TwinError::Hw(hw::HwError::Backend {
        backend: format!("comedi://{dev}"),
        message: "this beamtwin was built without the `comedi` feature: build it with \
                  `cargo build --release -p beamtwin --features comedi` (needs libcomedi-dev), which \
                  rebuilds the `beamtwin` binary with it"
            .into(),
    }))
}
