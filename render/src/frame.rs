//! The renderer's own frame type: plain segment poses, no rapier.

/// The pose of one rigid segment: centre (x along the beam, z the deflection) and its rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentPose {
    /// Centre x.
    pub x_m: f64,
    /// Centre z.
    pub z_m: f64,
    /// Rotation, positive lifting the tip.
    pub angle_rad: f64,
}

/// Everything drawn in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Time shown in the caption.
    pub time_s: f64,
    /// Caption lines.
    pub labels: Vec<String>,
    /// Voltage on the PZT actuator (colours the patches).
    pub actuator_v: f64,
    /// Segment poses from clamp to tip.
    pub segments: Vec<SegmentPose>,
    /// Length of every segment.
    pub segment_length_m: f64,
}

impl Frame {
    /// Clamp point, then each segment's far end, with z magnified by `magnification` (x kept).
    pub fn centreline(&self, magnification: f64) -> Vec<[f64; 2]> {
        let mut pts = Vec::with_capacity(self.segments.len() + 1);
        pts.push([0.0, 0.0]);
        for s in &self.segments {
            let half = 0.5 * self.segment_length_m;
            let x = s.x_m + half * s.angle_rad.cos();
            let z = s.z_m + half * s.angle_rad.sin();
            pts.push([x, z * magnification]);
        }
        pts
    }

    /// Largest |z| of the centreline (unmagnified), for choosing a magnification.
    pub fn max_deflection_m(&self) -> f64 {
        self.centreline(1.0)
            .iter()
            .map(|p| p[1].abs())
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centreline_of_a_rigidly_rotated_beam_is_a_straight_line_through_the_clamp() {
        let n = 10;
        let l = 0.62;
        let dx = l / n as f64;
        let a: f64 = 0.01;
        let segments = (0..n)
            .map(|i| {
                let c = (i as f64 + 0.5) * dx;
                SegmentPose {
                    x_m: c * a.cos(),
                    z_m: c * a.sin(),
                    angle_rad: a,
                }
            })
            .collect();
        let f = Frame {
            time_s: 0.0,
            actuator_v: 0.0,
            segment_length_m: dx,
            segments,
            labels: vec![],
        };
        for p in f.centreline(1.0) {
            assert!((p[1] - p[0] * a.tan()).abs() < 1e-12);
        }
        assert!((f.max_deflection_m() - l * a.sin()).abs() < 1e-12);
        let big = f.centreline(50.0);
        assert!((big[n][1] - 50.0 * l * a.sin()).abs() < 1e-9);
    }
}
