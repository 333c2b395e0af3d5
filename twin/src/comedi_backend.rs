//! `comedi:///dev/comediN`: the paper's PCL-818HD / PCL-727 cards through libcomedi. The
//! raw ↔ volts conversion lives in `hw::comedi_ranges` (tested without a card); the device
//! backend needs the `comedi` cargo feature and a card.

use crate::error::TwinError;

/// The error a run gets when the comedi device cannot be used here.
pub fn open_error(dev: &str) -> TwinError {
    let exists = std::path::Path::new(dev).exists();
    TwinError::Hw(hw::HwError::Backend {
        backend: format!("comedi://{dev}"),
        message: if !exists {
            format!(
                "{dev} does not exist: load the drivers (modprobe pcl818 pcl726) and attach the \
                 cards with comedi_config (pcl818hd, pcl727)"
            )
        } else {
            format!(
                "{dev} exists, but this build has no libcomedi backend yet: the card's \
                 conversions are in hw::comedi_ranges; the FFI device backend is still to come"
            )
        },
    })
}
