//! What a frame looks like in 3D: the beam's segments as boxes at true width and thickness, the
//! clamp block, the PZT patches (coloured by voltage), the accelerometer block, a ground grid
//! and a scale bar; and the camera presets that look at it.
//!
//! World axes: x along the undeformed beam from the clamp, y across its width, z up (the
//! bending direction). Units are metres.

use glam::camera::rh::proj::directx::{orthographic, perspective};
use glam::camera::rh::view::look_at_mat4;
use glam::{Mat4, Vec3};

use crate::frame::Frame;

/// Fixed geometry of the rig (not per frame).
#[derive(Debug, Clone, PartialEq)]
pub struct BeamGeometry {
    /// Free length.
    pub length_m: f64,
    /// Width (y).
    pub width_m: f64,
    /// Thickness (z).
    pub thickness_m: f64,
    /// Actuator patch ends (x1, x2).
    pub actuator_x_m: (f64, f64),
    /// Actuator patch width (y) and thickness.
    pub actuator_width_m: f64,
    /// Patch thickness.
    pub patch_thickness_m: f64,
    /// Sensor patch ends (x3, x4).
    pub sensor_x_m: (f64, f64),
    /// Sensor patch width.
    pub sensor_width_m: f64,
    /// Accelerometer position along the beam.
    pub accelerometer_x_m: f64,
    /// Accelerometer block edge length.
    pub accelerometer_size_m: f64,
}

/// Colours (linear RGB, 0..1).
pub mod colour {
    /// Background.
    pub const BACKGROUND: [f32; 3] = [0.96, 0.96, 0.95];
    /// The beam (fibreglass: pale green-grey).
    pub const BEAM: [f32; 3] = [0.25, 0.42, 0.35];
    /// Clamp block.
    pub const CLAMP: [f32; 3] = [0.35, 0.35, 0.38];
    /// Accelerometer.
    pub const ACCELEROMETER: [f32; 3] = [0.85, 0.65, 0.15];
    /// Sensor patch.
    pub const SENSOR: [f32; 3] = [0.55, 0.35, 0.70];
    /// Grid lines.
    pub const GRID: [f32; 3] = [0.80, 0.80, 0.80];
    /// Scale bar.
    pub const SCALE: [f32; 3] = [0.10, 0.10, 0.10];
    /// Ghost overlay (analytic shape).
    pub const GHOST: [f32; 3] = [0.85, 0.30, 0.25];
}

/// The actuator patches' colour for a voltage: blue at −full scale, neutral grey at 0, red at
/// +full scale, linear in between (clamped).
pub fn patch_colour(voltage_v: f64, full_scale_v: f64) -> [f32; 3] {
    let grey = [0.62, 0.62, 0.62];
    let s = if full_scale_v > 0.0 {
        (voltage_v / full_scale_v).clamp(-1.0, 1.0) as f32
    } else {
        0.0
    };
    let end = if s >= 0.0 {
        [0.85, 0.10, 0.10]
    } else {
        [0.10, 0.20, 0.85]
    };
    let a = s.abs();
    [
        grey[0] + (end[0] - grey[0]) * a,
        grey[1] + (end[1] - grey[1]) * a,
        grey[2] + (end[2] - grey[2]) * a,
    ]
}

/// One box: centre, half extents along its own axes, rotation about +y... (see `angle_rad`),
/// colour, and whether it is lit (unlit boxes keep their colour exactly, for overlays).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Block {
    /// Centre (m).
    pub centre: [f64; 3],
    /// Half extents (m) along the box's own x, y, z.
    pub half: [f64; 3],
    /// Rotation in the x–z plane, positive lifting +x towards +z.
    pub angle_rad: f64,
    /// Colour.
    pub colour: [f32; 3],
    /// Shade with the light (false: flat colour).
    pub lit: bool,
}

/// Display options for a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneOptions {
    /// Deflection magnification (z scaled about the undeformed axis).
    pub magnification: f64,
    /// Full-scale actuator voltage for the patch colours.
    pub full_scale_v: f64,
    /// Draw the ground grid and scale bar.
    pub grid: bool,
    /// Exaggerate the thickness so the beam stays visible in wide shots (1 = true thickness).
    pub thickness_scale: f64,
}

impl Default for SceneOptions {
    fn default() -> Self {
        SceneOptions {
            magnification: 1.0,
            full_scale_v: 260.0,
            grid: true,
            thickness_scale: 1.0,
        }
    }
}

/// Where a material point x of the undeformed beam is in a frame (magnified), and the local
/// slope angle: interpolated along the segment that holds it.
pub fn point_on_beam(frame: &Frame, x_m: f64, magnification: f64) -> ([f64; 2], f64) {
    let l = frame.segment_length_m;
    let n = frame.segments.len();
    if n == 0 || l <= 0.0 {
        return ([x_m, 0.0], 0.0);
    }
    let i = ((x_m / l).floor().max(0.0) as usize).min(n - 1);
    let s = frame.segments[i];
    let local = x_m - (i as f64 + 0.5) * l;
    let x = s.x_m + local * s.angle_rad.cos();
    let z = s.z_m + local * s.angle_rad.sin();
    let ang = (magnification * s.angle_rad.tan()).atan();
    ([x, z * magnification], ang)
}

/// The blocks of one frame.
pub fn blocks(frame: &Frame, geo: &BeamGeometry, opt: &SceneOptions) -> Vec<Block> {
    let m = opt.magnification;
    let th = geo.thickness_m * opt.thickness_scale;
    let mut out = Vec::new();
    // Beam segments: each a box of the segment length, at the magnified pose.
    let l = frame.segment_length_m;
    for s in &frame.segments {
        let ang = (m * s.angle_rad.tan()).atan();
        // Stretch so the magnified segments still meet end to end.
        let half_len =
            0.5 * l * (s.angle_rad.cos().powi(2) + (m * s.angle_rad.sin()).powi(2)).sqrt();
        out.push(Block {
            centre: [s.x_m, 0.0, s.z_m * m],
            half: [half_len * 1.002, 0.5 * geo.width_m, 0.5 * th],
            angle_rad: ang,
            colour: colour::BEAM,
            lit: true,
        });
    }
    // Patches: actuators on both faces, the sensor beside them on the top face.
    let pt = geo.patch_thickness_m * opt.thickness_scale;
    let mut patch = |x0: f64, x1: f64, y: f64, width: f64, face: f64, c: [f32; 3]| {
        let xm = 0.5 * (x0 + x1);
        let (p, ang) = point_on_beam(frame, xm, m);
        let off = face * 0.5 * (th + pt);
        out.push(Block {
            centre: [p[0] - off * ang.sin(), y, p[1] + off * ang.cos()],
            half: [0.5 * (x1 - x0), 0.5 * width, 0.5 * pt],
            angle_rad: ang,
            colour: c,
            lit: true,
        });
    };
    let pc = patch_colour(frame.actuator_v, opt.full_scale_v);
    let (a0, a1) = geo.actuator_x_m;
    let (s0, s1) = geo.sensor_x_m;
    let yw = 0.5 * geo.width_m;
    for face in [1.0, -1.0] {
        patch(
            a0,
            a1,
            -yw + 0.5 * geo.actuator_width_m + 0.01,
            geo.actuator_width_m,
            face,
            pc,
        );
        patch(
            a0,
            a1,
            yw - 0.5 * geo.actuator_width_m - 0.01,
            geo.actuator_width_m,
            face,
            pc,
        );
    }
    patch(s0, s1, 0.0, geo.sensor_width_m, 1.0, colour::SENSOR);
    // Accelerometer block on the top face.
    let (p, ang) = point_on_beam(frame, geo.accelerometer_x_m, m);
    let a = geo.accelerometer_size_m;
    let off = 0.5 * (th + a);
    out.push(Block {
        centre: [p[0] - off * ang.sin(), 0.0, p[1] + off * ang.cos()],
        half: [0.5 * a, 0.5 * a, 0.5 * a],
        angle_rad: ang,
        colour: colour::ACCELEROMETER,
        lit: true,
    });
    // Clamp: a block holding the root, behind x = 0.
    out.push(Block {
        centre: [-0.03, 0.0, 0.0],
        half: [0.03, 0.5 * geo.width_m + 0.02, 0.035],
        angle_rad: 0.0,
        colour: colour::CLAMP,
        lit: true,
    });
    if opt.grid {
        // Ground grid 0.1 m pitch below the beam, and a 0.1 m scale bar.
        let z = -0.20;
        for k in 0..=8 {
            let x = -0.1 + 0.1 * k as f64;
            out.push(Block {
                centre: [x, 0.0, z],
                half: [0.0008, 0.25, 0.0008],
                angle_rad: 0.0,
                colour: colour::GRID,
                lit: false,
            });
        }
        for k in 0..=5 {
            let y = -0.25 + 0.1 * k as f64;
            out.push(Block {
                centre: [0.3, y, z],
                half: [0.4, 0.0008, 0.0008],
                angle_rad: 0.0,
                colour: colour::GRID,
                lit: false,
            });
        }
    }
    out
}

/// The fixed scale bar (a 0.1 m bar at x = 0.52…0.62, above the tip's reach in the side view):
/// its end points in world coordinates, for placing its label.
pub const SCALE_BAR_M: ([f64; 3], [f64; 3]) = ([0.52, 0.0, 0.18], [0.62, 0.0, 0.18]);

/// The scale bar block.
pub fn scale_bar() -> Block {
    Block {
        centre: [0.57, 0.0, 0.18],
        half: [0.05, 0.004, 0.0015],
        angle_rad: 0.0,
        colour: colour::SCALE,
        lit: false,
    }
}

/// Camera presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraPreset {
    /// Orthographic, looking along +y at the bending plane: true proportions, measurable.
    Side,
    /// Perspective from the front-left, above.
    ThreeQuarter,
    /// Orthographic from above.
    Top,
}

impl std::str::FromStr for CameraPreset {
    type Err = crate::error::RenderError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "side" => Ok(CameraPreset::Side),
            "3/4" | "three-quarter" | "threequarter" => Ok(CameraPreset::ThreeQuarter),
            "top" => Ok(CameraPreset::Top),
            other => Err(crate::error::input(
                "camera",
                format!("`{other}`: use side, 3/4 or top"),
            )),
        }
    }
}

/// The world window the side camera shows: x from −0.08 to 0.70 m, centred on z = 0.
pub const SIDE_X_RANGE_M: (f64, f64) = (-0.08, 0.70);

/// View-projection matrix (wgpu clip space, depth 0..1) for a preset at an aspect ratio.
pub fn camera(preset: CameraPreset, aspect: f64) -> Mat4 {
    let (x0, x1) = SIDE_X_RANGE_M;
    let cx = 0.5 * (x0 + x1) as f32;
    let half_w = 0.5 * (x1 - x0) as f32;
    let half_h = half_w / aspect as f32;
    match preset {
        CameraPreset::Side => {
            let view = look_at_mat4(Vec3::new(cx, -2.0, 0.0), Vec3::new(cx, 0.0, 0.0), Vec3::Z);
            let proj = orthographic(-half_w, half_w, -half_h, half_h, 0.1, 4.0);
            proj * view
        }
        CameraPreset::Top => {
            let view = look_at_mat4(Vec3::new(cx, 0.0, 2.0), Vec3::new(cx, 0.0, 0.0), Vec3::Y);
            let proj = orthographic(-half_w, half_w, -half_h, half_h, 0.1, 4.0);
            proj * view
        }
        CameraPreset::ThreeQuarter => {
            let target = Vec3::new(0.30, 0.0, 0.0);
            let eye = Vec3::new(-0.15, -0.75, 0.40);
            let view = look_at_mat4(eye, target, Vec3::Z);
            let proj = perspective(45f32.to_radians(), aspect as f32, 0.05, 5.0);
            proj * view
        }
    }
}

/// Project a world point to pixel coordinates (x right, y down) for a view-projection.
pub fn project(view_proj: &Mat4, p: [f64; 3], width: u32, height: u32) -> (f64, f64) {
    let c = *view_proj * glam::Vec4::new(p[0] as f32, p[1] as f32, p[2] as f32, 1.0);
    let (nx, ny) = ((c.x / c.w) as f64, (c.y / c.w) as f64);
    (
        (nx + 1.0) * 0.5 * width as f64,
        (1.0 - ny) * 0.5 * height as f64,
    )
}

/// A vertex: position, normal, colour (rgb + lit flag in w).
pub type Vertex = [f32; 10];

/// Triangulate blocks into a vertex list (24 vertices, 36 indices per block).
pub fn mesh(blocks: &[Block]) -> (Vec<Vertex>, Vec<u32>) {
    let mut v = Vec::with_capacity(blocks.len() * 24);
    let mut idx = Vec::with_capacity(blocks.len() * 36);
    // Faces: normal and the two in-face axes (right-handed so the quad winds CCW outside).
    let faces: [([f64; 3], [f64; 3], [f64; 3]); 6] = [
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
        ([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
        ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
        ([0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        ([0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]),
    ];
    for b in blocks {
        let (c, s) = (b.angle_rad.cos(), b.angle_rad.sin());
        // Rotation in the x–z plane: local x → (c, 0, s), local z → (−s, 0, c).
        let rot = |p: [f64; 3]| [c * p[0] - s * p[2], p[1], s * p[0] + c * p[2]];
        for (n, u, w) in faces {
            let base = v.len() as u32;
            for (su, sw) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let local = [
                    (n[0] + su * u[0] + sw * w[0]) * b.half[0],
                    (n[1] + su * u[1] + sw * w[1]) * b.half[1],
                    (n[2] + su * u[2] + sw * w[2]) * b.half[2],
                ];
                let p = rot(local);
                let nn = rot(n);
                v.push([
                    (b.centre[0] + p[0]) as f32,
                    (b.centre[1] + p[1]) as f32,
                    (b.centre[2] + p[2]) as f32,
                    nn[0] as f32,
                    nn[1] as f32,
                    nn[2] as f32,
                    b.colour[0],
                    b.colour[1],
                    b.colour[2],
                    if b.lit { 1.0 } else { 0.0 },
                ]);
            }
            idx.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
        }
    }
    (v, idx)
}

/// Centroid row of the beam's pixels in image column `x` of a side-view frame (`None` where the
/// column shows no beam): a pixel is "beam" when its colour is the beam colour under some
/// shading. For measuring geometry from rendered images.
pub fn beam_row(img: &crate::image::RgbaImage, x: u32) -> Option<f64> {
    let b = colour::BEAM.map(|c| (c * 255.0) as i32);
    let (mut sum, mut n) = (0.0, 0.0);
    for y in 0..img.height {
        let p = img.pixel(x, y);
        let shaded = p.iter().zip(b).all(|(&v, bc)| {
            let v = v as i32;
            v <= bc + 12 && v >= (bc as f64 * 0.4) as i32 - 5
        });
        if shaded && p[1] as i32 > p[0] as i32 {
            sum += y as f64;
            n += 1.0;
        }
    }
    (n > 0.0).then(|| sum / n)
}

/// How to look at a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Camera preset.
    pub camera: CameraPreset,
    /// Magnification, patch colour scale, grid.
    pub scene: SceneOptions,
}
