//! One frame drawn: the scene's boxes meshed, seen through the camera, rendered offscreen, and
//! the overlays painted on ([`render_frame`]).

use crate::error::RenderError;
use crate::frame::Frame;
use crate::gpu::Renderer;
use crate::image::RgbaImage;
use crate::overlay::{self, Overlay};
use crate::scene::{self, BeamGeometry, View};

/// Render one frame with its overlays.
pub fn render_frame(
    renderer: &mut Renderer,
    frame: &Frame,
    geo: &BeamGeometry,
    view: &View,
    overlay: &Overlay,
) -> Result<RgbaImage, RenderError> {
    let (w, h) = renderer.size();
    let mut blocks = scene::blocks(frame, geo, &view.scene);
    if view.scene.grid {
        blocks.push(scene::scale_bar());
    }
    let (v, i) = scene::mesh(&blocks);
    let vp = scene::camera(view.camera, w as f64 / h as f64);
    let mut img = renderer.draw(&v, &i, &vp)?;
    overlay::apply(&mut img, frame, view, &vp, overlay);
    Ok(img)
}
