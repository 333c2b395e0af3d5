//! # render — beamtwin's offscreen renderer (headless wgpu)
//!
//! The renderer consumes its own plain [`Frame`] type, so it knows nothing about rapier: per
//! frame the beam's segment poses (metres, radians), the actuator voltage, the time and caption
//! labels. [`Renderer`] draws them offscreen with wgpu (4× MSAA, no window: a real GPU when there
//! is one, Mesa's lavapipe on a CPU-only machine) as shaded boxes at true width and thickness,
//! with the clamp, the PZT patches coloured by voltage, the accelerometer, a ground grid and a
//! scale bar; [`overlay`] adds text (ab_glyph), a ghost curve and an inset strip of traces; the
//! [`video`] writers encode MP4 (H.264 via openh264, muxed by muxide), GIF and PNG.
//!
//! ```no_run
//! use render::prelude::*;
//!
//! let geo = BeamGeometry {
//!     length_m: 0.62, width_m: 0.16, thickness_m: 0.00178,
//!     actuator_x_m: (0.02, 0.07), actuator_width_m: 0.015, patch_thickness_m: 0.001,
//!     sensor_x_m: (0.05, 0.10), sensor_width_m: 0.015,
//!     accelerometer_x_m: 0.60, accelerometer_size_m: 0.015,
//! };
//! let frame = Frame {
//!     time_s: 0.0, actuator_v: 100.0, segment_length_m: 0.031,
//!     segments: (0..20).map(|i| SegmentPose { x_m: 0.031 * (i as f64 + 0.5), z_m: 0.0, angle_rad: 0.0 }).collect(),
//!     labels: vec!["t = 0.000 s".into()],
//! };
//! let mut r = Renderer::new(1280, 720, None).unwrap();
//! let view = View { camera: CameraPreset::Side, scene: SceneOptions::default() };
//! let img = render_frame(&mut r, &frame, &geo, &view, &Overlay::default()).unwrap();
//! img.write_png(std::path::Path::new("frame.png")).unwrap();
//! ```

pub mod draw;
pub mod error;
pub mod frame;
pub mod gpu;
pub mod image;
pub mod overlay;
pub mod scene;
pub mod text;
pub mod video;

pub use draw::render_frame;
pub use error::RenderError;
pub use frame::{Frame, SegmentPose};
pub use gpu::{AdapterReport, Renderer};
pub use image::RgbaImage;
pub use overlay::{Inset, Overlay, Trace};
pub use scene::{BeamGeometry, CameraPreset, SceneOptions, View};

/// The usual imports.
pub mod prelude {
    pub use crate::draw::render_frame;
    pub use crate::error::RenderError;
    pub use crate::frame::{Frame, SegmentPose};
    pub use crate::gpu::Renderer;
    pub use crate::image::RgbaImage;
    pub use crate::overlay::{Inset, Overlay, Trace};
    pub use crate::scene::{BeamGeometry, CameraPreset, SceneOptions, View};
    pub use crate::video::{open_writer, VideoOptions, VideoWriter};
}
