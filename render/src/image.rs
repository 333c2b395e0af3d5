//! A plain RGBA8 image (what the GPU reads back and the encoders take) and PNG output.

use std::path::Path;

use crate::error::{io, RenderError};

/// Row-major RGBA8 pixels, top row first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbaImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// 4 bytes per pixel.
    pub data: Vec<u8>,
}

impl RgbaImage {
    /// A filled image.
    pub fn filled(width: u32, height: u32, rgba: [u8; 4]) -> Self {
        let mut data = Vec::with_capacity((width * height * 4) as usize);
        for _ in 0..width * height {
            data.extend_from_slice(&rgba);
        }
        RgbaImage {
            width,
            height,
            data,
        }
    }

    /// The pixel at (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let i = ((y * self.width + x) * 4) as usize;
        [
            self.data[i],
            self.data[i + 1],
            self.data[i + 2],
            self.data[i + 3],
        ]
    }

    /// Alpha-blend `rgba` with coverage `a` (0..1) onto (x, y); outside is ignored.
    pub fn blend(&mut self, x: i64, y: i64, rgba: [u8; 4], a: f32) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return;
        }
        let a = (a * rgba[3] as f32 / 255.0).clamp(0.0, 1.0);
        let i = ((y as u32 * self.width + x as u32) * 4) as usize;
        for (d, s) in self.data[i..i + 3].iter_mut().zip(rgba) {
            let dv = *d as f32;
            *d = (dv + (s as f32 - dv) * a).round() as u8;
        }
        self.data[i + 3] = 255;
    }

    /// Fill an axis-aligned rectangle (clipped).
    pub fn fill_rect(&mut self, x0: i64, y0: i64, w: i64, h: i64, rgba: [u8; 4], a: f32) {
        for y in y0.max(0)..(y0 + h).min(self.height as i64) {
            for x in x0.max(0)..(x0 + w).min(self.width as i64) {
                self.blend(x, y, rgba, a);
            }
        }
    }

    /// An anti-aliased line (Xiaolin Wu's algorithm).
    pub fn line(&mut self, p0: (f64, f64), p1: (f64, f64), rgba: [u8; 4]) {
        let (mut x0, mut y0, mut x1, mut y1) = (p0.0, p0.1, p1.0, p1.1);
        let steep = (y1 - y0).abs() > (x1 - x0).abs();
        if steep {
            std::mem::swap(&mut x0, &mut y0);
            std::mem::swap(&mut x1, &mut y1);
        }
        if x0 > x1 {
            std::mem::swap(&mut x0, &mut x1);
            std::mem::swap(&mut y0, &mut y1);
        }
        let dx = x1 - x0;
        let g = if dx.abs() < 1e-12 {
            0.0
        } else {
            (y1 - y0) / dx
        };
        let mut x = x0.round();
        let mut y = y0 + g * (x - x0);
        while x <= x1.round() {
            let f = y - y.floor();
            let (a, b) = (1.0 - f, f);
            let (xi, yi) = (x as i64, y.floor() as i64);
            if steep {
                self.blend(yi, xi, rgba, a as f32);
                self.blend(yi + 1, xi, rgba, b as f32);
            } else {
                self.blend(xi, yi, rgba, a as f32);
                self.blend(xi, yi + 1, rgba, b as f32);
            }
            x += 1.0;
            y += g;
        }
    }

    /// Drop alpha: RGB8 bytes.
    pub fn to_rgb(&self) -> Vec<u8> {
        self.data
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect()
    }

    /// Write as PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), RenderError> {
        let file = crate::image::fresh_file(path).map_err(|e| io(path, e))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(encode)?;
        w.write_image_data(&self.data).map_err(encode)?;
        w.finish().map_err(encode)
    }

    /// Read a PNG written by [`RgbaImage::write_png`] (RGBA8).
    pub fn read_png(path: &Path) -> Result<Self, RenderError> {
        let file = std::fs::File::open(path).map_err(|e| io(path, e))?;
        let mut dec = png::Decoder::new(std::io::BufReader::new(file));
        dec.set_transformations(png::Transformations::EXPAND);
        let mut r = dec.read_info().map_err(encode)?;
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).map_err(encode)?;
        buf.truncate(info.buffer_size());
        let data = match info.color_type {
            png::ColorType::Rgba => buf,
            png::ColorType::Rgb => buf
                .chunks_exact(3)
                .flat_map(|p| [p[0], p[1], p[2], 255])
                .collect(),
            other => {
                return Err(RenderError::Encode {
                    format: "png",
                    message: format!("unsupported colour type {other:?}"),
                })
            }
        };
        Ok(RgbaImage {
            width: info.width,
            height: info.height,
            data,
        })
    }
}

fn encode(e: impl std::fmt::Display) -> RenderError {
    RenderError::Encode {
        format: "png",
        message: e.to_string(),
    }
}

/// A new file at `path` to write: an entry already there is removed first, so a symbolic or hard
/// link planted in an output folder is replaced, never written through (#24: `render LOG -o DIR`
/// overwrote its own log through a link named like a frame).
pub(crate) fn fresh_file(path: &std::path::Path) -> std::io::Result<std::fs::File> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => {
            return Err(std::io::Error::other("is a folder, not a file"));
        }
        Ok(_) => std::fs::remove_file(path)?,
        Err(_) => {}
    }
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
}
