//! Text overlays with a real font rasteriser: `ab_glyph` outlines of the embedded DejaVu Sans,
//! coverage-blended onto the frame.

use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};

use crate::image::RgbaImage;

const FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The embedded font (DejaVu Sans).
pub fn font() -> Option<FontRef<'static>> {
    FontRef::try_from_slice(FONT_BYTES).ok()
}

/// Width in pixels of `text` at `px`.
pub fn text_width(text: &str, px: f32) -> f32 {
    let Some(f) = font() else { return 0.0 };
    let sf = f.as_scaled(PxScale::from(px));
    text.chars().map(|c| sf.h_advance(sf.glyph_id(c))).sum()
}

/// Draw `text` with its baseline-left at (x, y), `px` pixels tall.
pub fn draw_text(img: &mut RgbaImage, x: f32, y: f32, px: f32, rgba: [u8; 4], text: &str) {
    let Some(f) = font() else { return };
    let scale = PxScale::from(px);
    let sf = f.as_scaled(scale);
    let mut caret = x;
    let mut last = None;
    for c in text.chars() {
        let id = sf.glyph_id(c);
        if let Some(prev) = last {
            caret += sf.kern(prev, id);
        }
        let glyph = id.with_scale_and_position(scale, point(caret, y));
        caret += sf.h_advance(id);
        last = Some(id);
        if let Some(o) = f.outline_glyph(glyph) {
            let b = o.px_bounds();
            o.draw(|gx, gy, cov| {
                img.blend(
                    b.min.x as i64 + gx as i64,
                    b.min.y as i64 + gy as i64,
                    rgba,
                    cov,
                );
            });
        }
    }
}
