//! The rapier3d multibody chain: N rigid segments joined by revolute joints with implicit
//! joint springs. PZT moments act as joint torques; the accelerometer is a point mass.
//!
//! Frame: x along the beam from the clamp, z the bending (deflection) direction, joints rotate
//! about −y so that a positive joint angle lifts the tip (+z).

use rapier3d_f64::prelude::*;

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::tuning::TuningParams;

/// Revolute joints' free angular axis in rapier's 6-DoF spatial layout (AngX of the joint frame).
const FREE_AXIS: usize = 3;

/// Geometry and lumped parameters of the chain, derived from a config (pure numbers, no rapier).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainLayout {
    /// Segment length Δx.
    pub dx_m: f64,
    /// Joint positions x_j (joint j carries segment j).
    pub joint_x_m: Vec<f64>,
    /// Untuned joint stiffness k_j = 1 / ∫_{domain j} dx/EI (N·m/rad).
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
        // Joint j's compliance domain: the half segments either side; the clamp joint's domain
        // is Δx / clamp_stiffness_factor long (factor 2 = the half segment at the root).
        let domain = |j: usize| -> (f64, f64) {
            if j == 0 {
                (0.0, dx / cfg.twin.clamp_stiffness_factor)
            } else {
                (joint_x[j] - 0.5 * dx, (joint_x[j] + 0.5 * dx).min(l))
            }
        };
        let geometric_domain = |j: usize| -> (f64, f64) {
            if j == 0 {
                (0.0, 0.5 * dx)
            } else {
                (joint_x[j] - 0.5 * dx, (joint_x[j] + 0.5 * dx).min(l))
            }
        };
        let base_k: Vec<f64> = (0..n)
            .map(|j| {
                let (a, b) = domain(j);
                1.0 / flexibility(cfg, a, b)
            })
            .collect();
        let overlap_weight = |j: usize, p0: f64, p1: f64| -> f64 {
            let (a, b) = geometric_domain(j);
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
                ic += m * (c - c_new).powi(2) + ma * (xa - c_new).powi(2);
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
}

/// Joint stiffness and damping actually given to rapier.
#[derive(Debug, Clone, PartialEq)]
pub struct JointParams {
    /// Spring stiffness per joint (N·m/rad).
    pub stiffness_nm_per_rad: Vec<f64>,
    /// Viscous damping per joint DoF (N·m·s/rad), given to rapier (implicit).
    pub damping_nms_per_rad: Vec<f64>,
    /// Explicit modal damping corrections: (g = M·φ_i, c_i) adds the joint torque
    /// τ = −c_i·g·(gᵀθ̇), which changes mode i's damping only (φ_j ⟂_M φ_i).
    pub modal_corrections: Vec<ModalCorrection>,
}

/// One rank-one modal damping term.
#[derive(Debug, Clone, PartialEq)]
pub struct ModalCorrection {
    /// M·φ_i for the mass-normalised mode φ_i (joint coordinates).
    pub mass_times_shape: Vec<f64>,
    /// Added modal damping c_i = 2·Δζ_i·ω_i (1/s); negative removes damping.
    pub modal_damping_per_s: f64,
}

impl JointParams {
    /// Untuned: k_j from EI, no damping at all (rapier's default 0.1 removed).
    pub fn untuned(layout: &ChainLayout) -> Self {
        JointParams {
            stiffness_nm_per_rad: layout.base_stiffness_nm_per_rad.clone(),
            damping_nms_per_rad: vec![0.0; layout.segments()],
            modal_corrections: Vec::new(),
        }
    }

    /// Apply a tuning law to the layout's base stiffness.
    pub fn tuned(layout: &ChainLayout, t: &TuningParams, length_m: f64) -> Result<Self, TwinError> {
        let k: Vec<f64> = layout
            .base_stiffness_nm_per_rad
            .iter()
            .zip(&layout.joint_x_m)
            .map(|(k0, x)| k0 * t.stiffness_scale * (1.0 + t.stiffness_tilt * (x / length_m - 0.5)))
            .collect();
        let lin = crate::modal::LinearChain::new(layout, &k);
        let (_, shapes) = lin.modes()?;
        let modal_corrections = t
            .modal_damping_per_s
            .iter()
            .enumerate()
            .map(|(i, c)| ModalCorrection {
                mass_times_shape: (&lin.m * shapes.column(i)).iter().copied().collect(),
                modal_damping_per_s: *c,
            })
            .collect();
        Ok(JointParams {
            damping_nms_per_rad: vec![0.0; k.len()],
            stiffness_nm_per_rad: k,
            modal_corrections,
        })
    }
}

/// Complete state of the chain in joint coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainState {
    /// Joint angles θ_j (rad).
    pub angle_rad: Vec<f64>,
    /// Joint rates θ̇_j (rad/s).
    pub rate_rad_s: Vec<f64>,
}

/// Sensor outputs of the beam at the end of a tick (before any signal chain).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BeamOutputs {
    /// Simulated time at the end of the tick.
    pub time_s: f64,
    /// Acceleration of the accelerometer point along z (Eq. 7).
    pub tip_accel_mps2: f64,
    /// Deflection of the accelerometer point along z.
    pub tip_deflection_m: f64,
    /// PZT-sensor charge (Eq. 6).
    pub pzt_charge_c: f64,
}

/// Pose of one segment for rendering and logging: centre position and rotation about −y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentPose {
    /// Centre x (m).
    pub x_m: f64,
    /// Centre z (m).
    pub z_m: f64,
    /// Absolute rotation angle (rad), positive lifting the tip.
    pub angle_rad: f64,
}

/// The beam twin: a rapier3d-f64 multibody chain stepping one control tick at a time.
pub struct Beam {
    world: PhysicsWorld,
    segments: Vec<RigidBodyHandle>,
    joints: Vec<MultibodyJointHandle>,
    /// Per joint: (multibody link id, generalized-coordinate index), fixed once the root DoFs
    /// have collapsed after the first step.
    dof_index: Vec<(usize, usize)>,
    layout: ChainLayout,
    params: JointParams,
    cfg: BeamConfig,
    moment_per_volt: f64,
    sensor_factor: f64,
    substep_s: f64,
    substeps: usize,
    time_s: f64,
    actuator_v: f64,
    tip_force_n: f64,
    outputs: BeamOutputs,
}

/// Local axis the revolute joints turn about.
fn joint_axis() -> Vector {
    Vector::new(0.0, -1.0, 0.0)
}

impl Beam {
    /// Build the chain for `cfg` with explicit joint parameters.
    pub fn with_params(
        cfg: &BeamConfig,
        segments: usize,
        params: JointParams,
    ) -> Result<Self, TwinError> {
        let layout = ChainLayout::new(cfg, segments);
        if params.stiffness_nm_per_rad.len() != segments
            || params.damping_nms_per_rad.len() != segments
        {
            return Err(TwinError::Build(format!(
                "joint parameter vectors must have {segments} entries"
            )));
        }
        let h = cfg.substep_s();
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        world.integration_parameters.dt = h;
        world.integration_parameters.num_solver_iterations = 1;

        let clamp = world.insert_body(RigidBodyBuilder::fixed().translation(Vector::ZERO));
        let mut bodies = Vec::with_capacity(segments);
        let mut joints = Vec::with_capacity(segments);
        let dx = layout.dx_m;
        let b = cfg.beam.width_m;
        for i in 0..segments {
            let centre = (i as f64 + 0.5) * dx;
            let m = layout.segment_mass_kg[i];
            let local_com = Vector::new(layout.segment_com_x_m[i] - centre, 0.0, 0.0);
            let iy = layout.segment_inertia_kgm2[i];
            // Rotary inertia about x (twist) and z (in-plane) for completeness; those axes are locked.
            let ix = m * (b * b + cfg.beam.thickness_m.powi(2)) / 12.0;
            let iz = iy + m * b * b / 12.0;
            let mp = MassProperties::new(local_com, m, Vector::new(ix, iy, iz));
            let rb = RigidBodyBuilder::dynamic()
                .translation(Vector::new(centre, 0.0, 0.0))
                .additional_mass_properties(mp)
                .can_sleep(false);
            let handle = world.insert_body(rb);
            let (parent, anchor1) = if i == 0 {
                (clamp, Vector::ZERO)
            } else {
                (bodies[i - 1], Vector::new(0.5 * dx, 0.0, 0.0))
            };
            let joint = RevoluteJointBuilder::new(joint_axis())
                .local_anchor1(anchor1)
                .local_anchor2(Vector::new(-0.5 * dx, 0.0, 0.0));
            let jh = world
                .insert_multibody_joint(parent, handle, joint)
                .ok_or_else(|| TwinError::Build(format!("joint {i} would close a loop")))?;
            bodies.push(handle);
            joints.push(jh);
        }
        let mut beam = Beam {
            world,
            segments: bodies,
            joints,
            dof_index: Vec::new(),
            layout,
            params,
            cfg: cfg.clone(),
            moment_per_volt: cfg.moment_per_volt(),
            sensor_factor: cfg.sensor_factor_c_per_rad(),
            substep_s: h,
            substeps: cfg.twin.substeps,
            time_s: 0.0,
            actuator_v: 0.0,
            tip_force_n: 0.0,
            outputs: BeamOutputs::default(),
        };
        // One step at rest collapses the fixed root's 6 provisional DoFs; only then is the
        // DoF layout final and the damping vector ours to set.
        beam.world.step();
        beam.apply_joint_params()?;
        let g = cfg.twin.gravity_mps2;
        beam.world.gravity = Vector::new(g[0], g[1], g[2]);
        beam.set_state(&ChainState {
            angle_rad: vec![0.0; segments],
            rate_rad_s: vec![0.0; segments],
        })?;
        beam.time_s = 0.0;
        beam.outputs = beam.measure(0.0);
        Ok(beam)
    }

    /// Build the chain with tuned parameters: the config's `[twin.tuning]`, or tune now.
    pub fn new(cfg: &BeamConfig) -> Result<Self, TwinError> {
        let tuning = match &cfg.twin.tuning {
            Some(t) => t.clone(),
            None => crate::tuning::tune(cfg)?.params,
        };
        let layout = ChainLayout::new(cfg, cfg.twin.segments);
        let params = JointParams::tuned(&layout, &tuning, cfg.beam.length_m)?;
        Self::with_params(cfg, cfg.twin.segments, params)
    }

    /// Build the chain with untuned springs (k = EI/Δx) and zero joint damping.
    pub fn untuned(cfg: &BeamConfig, segments: usize) -> Result<Self, TwinError> {
        let layout = ChainLayout::new(cfg, segments);
        let params = JointParams::untuned(&layout);
        Self::with_params(cfg, segments, params)
    }

    fn apply_joint_params(&mut self) -> Result<(), TwinError> {
        self.dof_index.clear();
        for (j, jh) in self.joints.iter().enumerate() {
            let (mb, link_id) = self
                .world
                .multibody_joints
                .get_mut(*jh)
                .ok_or_else(|| TwinError::Build(format!("joint {j} vanished")))?;
            let k = self.params.stiffness_nm_per_rad[j];
            let d = self.params.damping_nms_per_rad[j];
            let link = mb
                .link_mut(link_id)
                .ok_or_else(|| TwinError::Build(format!("link {link_id} missing")))?;
            link.joint.set_spring(FREE_AXIS, k, 0.0);
            let idx = link.assembly_id();
            let ndofs = mb.ndofs();
            if idx >= ndofs {
                return Err(TwinError::Build(format!(
                    "joint {j}: DoF index {idx} outside the {ndofs} DoFs of the chain"
                )));
            }
            mb.damping_mut()[idx] = d;
            self.dof_index.push((link_id, idx));
        }
        let ndofs = self.multibody().ndofs();
        if ndofs != self.segments.len() {
            return Err(TwinError::Build(format!(
                "chain has {ndofs} DoFs, expected one per segment ({})",
                self.segments.len()
            )));
        }
        Ok(())
    }

    fn multibody(&self) -> &Multibody {
        // Every joint belongs to the one multibody rooted at the clamp.
        let (mb, _) = self
            .world
            .multibody_joints
            .get(self.joints[0])
            .expect("chain joints exist for the beam's lifetime");
        mb
    }

    fn multibody_mut(&mut self) -> &mut Multibody {
        let (mb, _) = self
            .world
            .multibody_joints
            .get_mut(self.joints[0])
            .expect("chain joints exist for the beam's lifetime");
        mb
    }

    /// Joint angles and rates.
    pub fn state(&self) -> ChainState {
        let mb = self.multibody();
        let v = mb.generalized_velocity();
        let mut angle = Vec::with_capacity(self.dof_index.len());
        let mut rate = Vec::with_capacity(self.dof_index.len());
        for &(link_id, idx) in &self.dof_index {
            let link = mb.link(link_id).expect("link of a live joint");
            angle.push(link.joint().coords()[FREE_AXIS]);
            rate.push(v[idx]);
        }
        ChainState {
            angle_rad: angle,
            rate_rad_s: rate,
        }
    }

    /// Overwrite the joint angles and rates (e.g. an initial deflection, or a linearisation probe).
    pub fn set_state(&mut self, s: &ChainState) -> Result<(), TwinError> {
        let n = self.joints.len();
        if s.angle_rad.len() != n || s.rate_rad_s.len() != n {
            return Err(TwinError::Build(format!(
                "state vectors must have {n} entries"
            )));
        }
        let current = self.state();
        let ids: Vec<usize> = self.dof_index.iter().map(|&(_, idx)| idx).collect();
        let mut disp = vec![0.0; n];
        for j in 0..n {
            disp[ids[j]] = s.angle_rad[j] - current.angle_rad[j];
        }
        let mb = self.multibody_mut();
        mb.apply_displacements(&disp);
        {
            let mut v = mb.generalized_velocity_mut();
            for j in 0..n {
                v[ids[j]] = s.rate_rad_s[j];
            }
        }
        let (mb, _) = self
            .world
            .multibody_joints
            .get_mut(self.joints[0])
            .expect("chain joints exist for the beam's lifetime");
        mb.forward_kinematics(&self.world.bodies, false);
        mb.update_rigid_bodies(&mut self.world.bodies, true);
        Ok(())
    }

    /// Command the PZT actuator voltage (held over the following ticks).
    pub fn set_actuator_voltage(&mut self, volts: f64) {
        self.actuator_v = volts;
    }

    /// Apply a z force at the accelerometer point (held until changed; set 0 to release).
    pub fn set_tip_force(&mut self, newtons: f64) {
        self.tip_force_n = newtons;
    }

    /// Advance one control tick (cfg.twin.tick_s) in `substeps` rapier steps.
    pub fn step(&mut self) -> BeamOutputs {
        let xa = self.cfg.accelerometer.position_m;
        let mut v_prev = 0.0;
        for _ in 0..self.substeps {
            self.apply_loads();
            v_prev = self.point_velocity_z(xa);
            self.world.step();
        }
        self.time_s += self.substep_s * self.substeps as f64;
        let v_now = self.point_velocity_z(xa);
        let accel = (v_now - v_prev) / self.substep_s;
        self.outputs = self.measure(accel);
        self.outputs
    }

    /// Advance one physics substep only (used by the step-map linearisation).
    pub fn substep(&mut self) {
        self.apply_loads();
        self.world.step();
        self.time_s += self.substep_s;
    }

    fn apply_loads(&mut self) {
        // Joint torques τ_j = M_int · w_j, with M_int = −c·V (Eq. 4: EI w'' = −cV over x1..x2),
        // realised as body torques T_b = τ_b − τ_{b+1}: equal and opposite pairs at the patch ends.
        let m_int = -self.moment_per_volt * self.actuator_v;
        let n = self.segments.len();
        let mut tau: Vec<f64> = self
            .layout
            .actuator_weights
            .iter()
            .map(|w| m_int * w)
            .collect();
        if !self.params.modal_corrections.is_empty() {
            let rate = self.state().rate_rad_s;
            for mc in &self.params.modal_corrections {
                let g = &mc.mass_times_shape;
                let eta_dot: f64 = g.iter().zip(&rate).map(|(a, b)| a * b).sum();
                for (t, gj) in tau.iter_mut().zip(g) {
                    *t -= mc.modal_damping_per_s * gj * eta_dot;
                }
            }
        }
        let xa = self.cfg.accelerometer.position_m;
        let tip_point = self.point_world(xa);
        for b in 0..n {
            let t = tau[b] - if b + 1 < n { tau[b + 1] } else { 0.0 };
            let rb = &mut self.world.bodies[self.segments[b]];
            rb.reset_forces(false);
            rb.reset_torques(false);
            if t != 0.0 {
                rb.add_torque(joint_axis() * t, false);
            }
            if b == self.layout.accel_segment && self.tip_force_n != 0.0 {
                rb.add_force_at_point(Vector::new(0.0, 0.0, self.tip_force_n), tip_point, false);
            }
        }
    }

    /// World position of the material point at undeformed x (on the neutral axis).
    fn point_world(&self, x_m: f64) -> Vector {
        let i = ((x_m / self.layout.dx_m).floor() as usize).min(self.segments.len() - 1);
        let centre = (i as f64 + 0.5) * self.layout.dx_m;
        let rb = &self.world.bodies[self.segments[i]];
        rb.position() * Vector::new(x_m - centre, 0.0, 0.0)
    }

    fn point_velocity_z(&self, x_m: f64) -> f64 {
        let i = ((x_m / self.layout.dx_m).floor() as usize).min(self.segments.len() - 1);
        let rb = &self.world.bodies[self.segments[i]];
        rb.velocity_at_point(self.point_world(x_m)).z
    }

    fn measure(&self, accel: f64) -> BeamOutputs {
        let s = self.state();
        let slope_diff: f64 = s
            .angle_rad
            .iter()
            .zip(&self.layout.sensor_weights)
            .map(|(a, w)| a * w)
            .sum();
        BeamOutputs {
            time_s: self.time_s,
            tip_accel_mps2: accel,
            tip_deflection_m: self.point_world(self.cfg.accelerometer.position_m).z,
            pzt_charge_c: self.sensor_factor * slope_diff,
        }
    }

    /// Outputs at the end of the last tick.
    pub fn outputs(&self) -> BeamOutputs {
        self.outputs
    }

    /// Deflection w(x) along z of the material point at undeformed x.
    pub fn deflection_at(&self, x_m: f64) -> f64 {
        self.point_world(x_m).z
    }

    /// Segment poses for rendering/logging.
    pub fn segment_poses(&self) -> Vec<SegmentPose> {
        let s = self.state();
        let mut angle = 0.0;
        self.segments
            .iter()
            .zip(&s.angle_rad)
            .map(|(h, a)| {
                angle += a;
                let p = self.world.bodies[*h].position().translation;
                SegmentPose {
                    x_m: p.x,
                    z_m: p.z,
                    angle_rad: angle,
                }
            })
            .collect()
    }

    /// Simulated time.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Lumped layout in use.
    pub fn layout(&self) -> &ChainLayout {
        &self.layout
    }

    /// Joint parameters in use.
    pub fn joint_params(&self) -> &JointParams {
        &self.params
    }

    /// The config this beam was built from.
    pub fn config(&self) -> &BeamConfig {
        &self.cfg
    }

    /// Physics substep h.
    pub fn substep_s(&self) -> f64 {
        self.substep_s
    }

    /// The actuator moment constant c (N·m/V) in use.
    pub fn moment_per_volt(&self) -> f64 {
        self.moment_per_volt
    }
}
