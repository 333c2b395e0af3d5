//! The chain's geometry and lumped parameters, derived from a config: segment lengths, masses,
//! inertias, joint positions and the EI-derived base stiffness (pure numbers, no rapier).

use crate::config::BeamConfig;

/// Geometry and lumped parameters of the chain, derived from a config (pure numbers, no rapier).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainLayout {
    /// Segment length Δx.
    pub dx_m: f64,
    /// Joint positions x_j (joint j carries segment j).
    pub joint_x_m: Vec<f64>,
    /// Joint stiffness k_j = 1 / ∫_{domain j} dx/EI (N·m/rad), the clamp's compliance in
    /// series at joint 0.
    pub base_stiffness_nm_per_rad: Vec<f64>,
    /// Segment masses (beam, patches if enabled, accelerometer on its segment).
    pub segment_mass_kg: Vec<f64>,
    /// Segment centre of mass, absolute x.
    pub segment_com_x_m: Vec<f64>,
    /// Segment rotary inertia about its centre of mass, bending axis.
    pub segment_inertia_kgm2: Vec<f64>,
    /// Index of the segment that carries the accelerometer.
    pub accel_segment: usize,
    /// Share of the actuator moment each joint receives (0..1).
    pub actuator_weights: Vec<f64>,
    /// Share of each joint's rotation that lies under the sensor patch (0..1).
    pub sensor_weights: Vec<f64>,
}

/// [a, b] split at the patch ends that fall inside it: the properties are constant on each piece.
fn pieces(cfg: &BeamConfig, a: f64, b: f64) -> Vec<(f64, f64)> {
    let mut pts = vec![a, b];
    for p in [
        cfg.actuator.x1_m,
        cfg.actuator.x2_m,
        cfg.sensor.x3_m,
        cfg.sensor.x4_m,
    ] {
        if p > a && p < b {
            pts.push(p);
        }
    }
    pts.sort_by(f64::total_cmp);
    pts.windows(2).map(|w| (w[0], w[1])).collect()
}

/// ∫_a^b dx / EI(x), exact for the piecewise-constant EI.
fn flexibility(cfg: &BeamConfig, a: f64, b: f64) -> f64 {
    if b <= a {
        return 0.0;
    }
    pieces(cfg, a, b)
        .into_iter()
        .map(|(x0, x1)| (x1 - x0) / cfg.distributed_at(0.5 * (x0 + x1)).ei_nm2)
        .sum()
}

/// ∫_a^b ρA(x)·x^k dx (k = 0, 1, 2), exact for the piecewise-constant ρA.
fn mass_moment(cfg: &BeamConfig, a: f64, b: f64, k: i32) -> f64 {
    pieces(cfg, a, b)
        .into_iter()
        .map(|(x0, x1)| {
            let mu = cfg.distributed_at(0.5 * (x0 + x1)).mass_per_length_kg_m;
            mu * (x1.powi(k + 1) - x0.powi(k + 1)) / f64::from(k + 1)
        })
        .sum()
}

impl ChainLayout {
    /// Lump the config into N segments.
    pub fn new(cfg: &BeamConfig, segments: usize) -> Self {
        let l = cfg.beam.length_m;
        let n = segments;
        let dx = l / n as f64;
        let joint_x: Vec<f64> = (0..n).map(|j| j as f64 * dx).collect();
        // Joint j's compliance domain: the half segments either side (the clamp joint: the half
        // segment at the root), in series with the clamp's own compliance at joint 0.
        let clamp_compliance = cfg
            .beam
            .clamp_rotational_stiffness_nm_per_rad
            .map_or(0.0, |k| 1.0 / k);
        let domain = |j: usize| -> (f64, f64) {
            if j == 0 {
                (0.0, 0.5 * dx)
            } else {
                (joint_x[j] - 0.5 * dx, (joint_x[j] + 0.5 * dx).min(l))
            }
        };
        let base_k: Vec<f64> = (0..n)
            .map(|j| {
                let (a, b) = domain(j);
                let clamp = if j == 0 { clamp_compliance } else { 0.0 };
                1.0 / (flexibility(cfg, a, b) + clamp)
            })
            .collect();
        let overlap_weight = |j: usize, p0: f64, p1: f64| -> f64 {
            let (a, b) = domain(j);
            let lo = a.max(p0);
            let hi = b.min(p1);
            if hi <= lo {
                return 0.0;
            }
            (flexibility(cfg, lo, hi) / flexibility(cfg, a, b)).min(1.0)
        };
        let actuator_weights = (0..n)
            .map(|j| overlap_weight(j, cfg.actuator.x1_m, cfg.actuator.x2_m))
            .collect();
        let sensor_weights = (0..n)
            .map(|j| overlap_weight(j, cfg.sensor.x3_m, cfg.sensor.x4_m))
            .collect();

        let xa = cfg.accelerometer.position_m;
        let accel_segment = ((xa / dx).floor() as usize).min(n - 1);
        let hb = cfg.beam.thickness_m;
        let mut mass = Vec::with_capacity(n);
        let mut com = Vec::with_capacity(n);
        let mut inertia = Vec::with_capacity(n);
        for i in 0..n {
            let (a, b) = (i as f64 * dx, (i + 1) as f64 * dx);
            let m0 = mass_moment(cfg, a, b, 0);
            let m1 = mass_moment(cfg, a, b, 1);
            let m2 = mass_moment(cfg, a, b, 2);
            let mut m = m0;
            let mut c = m1 / m0;
            // Second moment about the centre, plus the section's own rotary term m·h²/12.
            let mut ic = m2 - m0 * c * c + m0 * hb * hb / 12.0;
            if i == accel_segment && cfg.accelerometer.mass_kg > 0.0 {
                let ma = cfg.accelerometer.mass_kg;
                let c_new = (m * c + ma * xa) / (m + ma);
                ic += m * (c - c_new).powi(2)
                    + ma * (xa - c_new).powi(2)
                    + cfg.accelerometer.rotary_inertia_kgm2;
                m += ma;
                c = c_new;
            }
            mass.push(m);
            com.push(c);
            inertia.push(ic);
        }
        ChainLayout {
            dx_m: dx,
            joint_x_m: joint_x,
            base_stiffness_nm_per_rad: base_k,
            segment_mass_kg: mass,
            segment_com_x_m: com,
            segment_inertia_kgm2: inertia,
            accel_segment,
            actuator_weights,
            sensor_weights,
        }
    }

    /// Number of segments.
    pub fn segments(&self) -> usize {
        self.joint_x_m.len()
    }

    /// Small-angle deflection at undeformed x of joint angles θ: Σ_{x_j < x} θ_j (x − x_j).
    pub fn small_angle_deflection(&self, theta: &[f64], x_m: f64) -> f64 {
        theta
            .iter()
            .zip(&self.joint_x_m)
            .filter(|(_, xj)| **xj < x_m)
            .map(|(t, xj)| t * (x_m - xj))
            .sum()
    }

    /// The rotation under the sensor patch, Σ w_j θ_j (the PZT-sensor charge over its factor).
    pub fn sensor_rotation(&self, theta: &[f64]) -> f64 {
        theta
            .iter()
            .zip(&self.sensor_weights)
            .map(|(a, w)| a * w)
            .sum()
    }
}
