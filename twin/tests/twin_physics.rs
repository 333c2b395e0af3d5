//! The rapier twin against the references, its tuning, actuation, and determinism.

#[macro_use]
mod common;

use twin::config::BeamConfig;
use twin::ident::experiment::{identify_free_decay, tap_free_decay};
use twin::model::modal::twin_modes;
use twin::model::{Beam, ChainLayout, JointParams};
use twin::reference::analytic::{static_moment_deflection, Cantilever};
use twin::reference::fe::{FeBeam, FeOptions};
use twin::reference::PhysicalModel;

fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

/// The untuned N = 20 twin's modes 1–2 lie within `tol` (relative) of `reference_hz`.
fn assert_untuned_within(cfg: &BeamConfig, reference_hz: &[f64], tol: f64, what: &str) {
    let mut beam = Beam::untuned(cfg, 20).expect("untuned twin builds");
    let modes = twin_modes(&mut beam, 2).expect("modal analysis runs");
    for (i, (m, r)) in modes.iter().zip(reference_hz).enumerate() {
        let f = m.frequency_hz;
        assert!(
            rel(f, *r) < tol,
            "mode {}: twin {f} vs {what} {r} Hz",
            i + 1
        );
    }
}

/// The first `n` modes of the FE reference with the chain's own content (the config's
/// patches, accelerometer, clamp), uncalibrated.
fn paper_fe_modes(cfg: &BeamConfig, n: usize) -> Vec<twin::reference::fe::FeMode> {
    FeBeam::new(cfg, FeOptions::physical(cfg))
        .and_then(|fe| fe.modes(n))
        .expect("the paper beam's FE modes")
}

#[test]
fn untuned_twin_with_tip_mass_at_the_tip_is_within_1_percent_of_euler_bernoulli() {
    let mut cfg = BeamConfig::qiu2009();
    cfg.accelerometer.position_m = cfg.beam.length_m;
    // Euler–Bernoulli's uniform beam: no patches.
    cfg.model.patch_mass = false;
    cfg.model.patch_stiffness = false;
    let analytic = Cantilever::with_tip_mass(&cfg).modes(2).unwrap();
    let reference: Vec<f64> = analytic.iter().map(|m| m.frequency_hz).collect();
    assert_untuned_within(&cfg, &reference, 0.01, "EB");
}

#[test]
fn untuned_twin_with_the_accelerometer_at_0_60_m_is_within_1_percent_of_fe() {
    // The uniform beam: the chain's own discretisation and integrator (with the stiff bonded
    // patches the bare chain's mode 2 is 1.1 % low; placement takes that up, physical_model.rs).
    let mut cfg = BeamConfig::qiu2009();
    cfg.model.patch_mass = false;
    cfg.model.patch_stiffness = false;
    let fe = paper_fe_modes(&cfg, 2);
    let reference: Vec<f64> = fe.iter().map(|m| m.frequency_hz).collect();
    assert_untuned_within(&cfg, &reference, 0.01, "FE");
}

#[test]
fn untuned_twin_damping_is_the_integrators_pi_f_h() {
    // Zero joint damping: all damping is backward-Euler's ζ = ln(1+(ωh)²)/(2ωh) ≈ π f h.
    let cfg = BeamConfig::qiu2009();
    let h = cfg.substep_s();
    let mut beam = Beam::untuned(&cfg, 20).unwrap();
    for m in twin_modes(&mut beam, 2).unwrap() {
        let expected = std::f64::consts::PI * m.frequency_hz * h;
        assert!(
            rel(m.damping_ratio, expected) < 0.02,
            "{} vs π f h = {expected}",
            m.damping_ratio
        );
    }
}

#[test]
fn twin_mode_shapes_match_the_fe_shapes() {
    let cfg = BeamConfig::qiu2009();
    let fe = paper_fe_modes(&cfg, 2);
    let mut beam = Beam::untuned(&cfg, 20).unwrap();
    let modes = twin_modes(&mut beam, 2).unwrap();
    for (tw, f) in modes.iter().zip(&fe) {
        let fe_tip = *f.w.last().unwrap();
        let tw_tip = *tw.shape.last().unwrap();
        for (x, w) in tw.shape_x_m.iter().zip(&tw.shape) {
            // Linear interpolation of the FE nodal deflection at x.
            let k = f
                .x_m
                .iter()
                .position(|xn| xn >= x)
                .unwrap_or(f.x_m.len() - 1)
                .max(1);
            let t = (x - f.x_m[k - 1]) / (f.x_m[k] - f.x_m[k - 1]);
            let wf = (f.w[k - 1] + t * (f.w[k] - f.w[k - 1])) / fe_tip;
            assert_near!(w / tw_tip, wf, 0.03, "x = {x}: twin vs FE");
        }
    }
}

#[test]
fn the_twin_hits_the_targets_by_its_own_eigen_analysis() {
    let cfg = BeamConfig::qiu2009();
    let mut beam = Beam::new(&cfg).unwrap();
    let modes = twin_modes(&mut beam, 2).unwrap();
    let t = cfg.targets.as_ref().unwrap();
    for (i, m) in modes.iter().enumerate() {
        assert!(rel(m.frequency_hz, t.frequencies_hz[i]) < 0.002, "{m:?}");
        assert!(rel(m.damping_ratio, t.damping_ratios[i]) < 0.05, "{m:?}");
    }
}

#[test]
fn tuned_twin_hits_the_targets_in_a_simulated_free_decay() {
    let cfg = BeamConfig::qiu2009();
    let mut beam = Beam::new(&cfg).unwrap();
    let out = tap_free_decay(&mut beam, 0.02, 21.0);
    let accel: Vec<f64> = out.iter().map(|o| o.tip_accel_mps2).collect();
    let id = identify_free_decay(&accel, cfg.twin.tick_s, 1.0, 8.0).unwrap();
    let t = cfg.targets.as_ref().unwrap();
    for i in 0..2 {
        let (m, mode) = (id.pencil[i], i + 1);
        assert!(
            rel(m.frequency_hz, t.frequencies_hz[i]) < 0.002,
            "mode {mode}: {m:?}"
        );
        assert!(
            rel(m.damping_ratio, t.damping_ratios[i]) < 0.05,
            "mode {mode}: {m:?}"
        );
        // The spectral peak cross-checks the frequency independently of the pencil.
        let s = id.spectral[i];
        assert!(
            rel(s.frequency_hz, t.frequencies_hz[i]) < 0.005,
            "mode {mode}: {s:?}"
        );
    }
}

#[test]
fn calibration_is_reproducible_and_the_calibrated_config_round_trips() {
    let cfg = BeamConfig::qiu2009();
    let a = PhysicalModel::of(&cfg).unwrap();
    let mut other = cfg.clone();
    other
        .name
        .push_str(" (a second config, so the memo does not answer)");
    let b = PhysicalModel::of(&other).unwrap();
    assert_eq!(
        a.calibration.as_ref().unwrap().after,
        b.calibration.as_ref().unwrap().after
    );
    let back = BeamConfig::from_toml_str(&a.cfg.to_toml_string().unwrap()).unwrap();
    let again = PhysicalModel::of(&back).unwrap();
    let cal = again.calibration.clone().unwrap();
    assert_eq!(cal.iterations, 0, "a calibrated config needs no step");
    assert!(rel(again.first_two_hz()[1], 16.41) < 1e-6);
}

#[test]
fn a_pure_pzt_moment_bends_the_twin_like_the_static_beam_solution() {
    let mut cfg = BeamConfig::qiu2009();
    // The static solution is for a uniform EI: no patch stiffness.
    cfg.model.patch_stiffness = false;
    let layout = ChainLayout::new(&cfg, 20);
    let mut params = JointParams::untuned(&layout);
    // Heavy joint damping so the response settles to the static shape within a few seconds.
    params.damping_nms_per_rad = params
        .stiffness_nm_per_rad
        .iter()
        .map(|k| 0.05 * k)
        .collect();
    let mut beam = Beam::with_params(&cfg, 20, params).unwrap();
    let volts = 200.0;
    beam.set_actuator_voltage(volts);
    for _ in 0..3000 {
        beam.step();
    }
    let c = cfg.moment_per_volt();
    assert!(c < 0.0, "the paper's c is negative for d31 < 0");
    let moment = -c * volts;
    let ei = cfg.section().ei_nm2;
    let (x1, x2) = (cfg.actuator.x1_m, cfg.actuator.x2_m);
    let tip = static_moment_deflection(ei, x1, x2, moment, cfg.beam.length_m);
    assert!(tip > 0.0);
    let got = beam.deflection_at(cfg.beam.length_m);
    assert!(rel(got, tip) < 0.01, "tip {got} vs static {tip}");
    // Curvature only between x1 and x2: joints whose domain misses the patch stay straight.
    let state = beam.state();
    let dx = layout.dx_m;
    for (j, a) in state.angle_rad.iter().enumerate() {
        let (lo, hi) = if j == 0 {
            (0.0, 0.5 * dx)
        } else {
            (
                layout.joint_x_m[j] - 0.5 * dx,
                layout.joint_x_m[j] + 0.5 * dx,
            )
        };
        if hi <= x1 || lo >= x2 {
            assert!(
                a.abs() < 1e-9 * tip.abs() / dx,
                "joint {j} at {} bent by {a}",
                layout.joint_x_m[j]
            );
        } else {
            assert!(*a > 0.0, "joint {j} under the patch must bend upwards");
        }
    }
    // Beyond x2 the beam is straight with slope κ (x2 − x1).
    let slope = moment / ei * (x2 - x1);
    let (xa, xb) = (0.3, 0.5);
    let measured = (beam.deflection_at(xb) - beam.deflection_at(xa)) / (xb - xa);
    assert!(rel(measured, slope) < 1e-3, "slope {measured} vs {slope}");
    // The PZT sensor sees the slope difference over x3..x4 (Eq. 6).
    let (x3, x4) = (cfg.sensor.x3_m, cfg.sensor.x4_m);
    let expected_q = cfg.sensor_factor_c_per_rad() * moment / ei * (x2.min(x4) - x1.max(x3));
    let q = beam.outputs().pzt_charge_c;
    assert!(rel(q, expected_q) < 0.05, "charge {q} vs {expected_q}");
}

#[test]
fn same_config_gives_a_bit_identical_trajectory() {
    let cfg = BeamConfig::qiu2009();
    let run = || {
        let mut beam = Beam::new(&cfg).unwrap();
        beam.set_actuator_voltage(50.0);
        let mut out = tap_free_decay(&mut beam, 0.01, 1.0);
        beam.set_actuator_voltage(0.0);
        out.extend(tap_free_decay(&mut beam, -0.01, 0.5));
        out.iter()
            .map(|o| {
                (
                    o.tip_accel_mps2.to_bits(),
                    o.tip_deflection_m.to_bits(),
                    o.pzt_charge_c.to_bits(),
                )
            })
            .collect::<Vec<_>>()
    };
    let a = run();
    assert!(a.iter().any(|x| x.0 != 0), "the run must move");
    assert_eq!(a, run());
}

#[test]
fn tap_response_is_upwards_and_the_accelerometer_sees_it() {
    let cfg = BeamConfig::qiu2009();
    let mut beam = Beam::new(&cfg).unwrap();
    let out = tap_free_decay(&mut beam, 0.01, 0.05);
    assert!(
        out[0].tip_accel_mps2 > 0.0,
        "an upward tap accelerates the tip upwards"
    );
    assert!(out.iter().take(10).all(|o| o.tip_deflection_m >= 0.0));
    // The tick-sampled acceleration integrates to the tick-sampled deflection (consistency).
    let dt = cfg.twin.tick_s;
    let mut v = 0.0;
    let mut w = 0.0;
    for o in out.iter().take(20) {
        v += o.tip_accel_mps2 * dt;
        w += v * dt;
    }
    assert!(
        rel(w, out[19].tip_deflection_m) < 0.1,
        "{w} vs {}",
        out[19].tip_deflection_m
    );
}

/// Lag (s) of the logged tip acceleration behind d²w/dt² of the logged tip deflection, by least
/// squares on a(t) ≈ D2(t − τ) ≈ D2(t) − τ·D2'(t), both differences central at the tick rate
/// (so they carry no lag of their own).
fn accel_lag_s(substeps: usize) -> f64 {
    let mut cfg = BeamConfig::qiu2009();
    cfg.twin.substeps = substeps;
    let tick = cfg.twin.tick_s;
    let mut beam = Beam::untuned(&cfg, 20).expect("untuned twin builds");
    beam.set_tip_force(0.004 / tick);
    beam.step();
    beam.set_tip_force(0.0);
    let (mut a, mut w) = (Vec::new(), Vec::new());
    for _ in 0..1500 {
        let o = beam.step();
        a.push(o.tip_accel_mps2);
        w.push(o.tip_deflection_m);
    }
    let d2: Vec<f64> = (1..w.len() - 1)
        .map(|k| (w[k + 1] - 2.0 * w[k] + w[k - 1]) / (tick * tick))
        .collect();
    let (mut num, mut den) = (0.0, 0.0);
    for k in 1..d2.len() - 1 {
        let d2_dot = (d2[k + 1] - d2[k - 1]) / (2.0 * tick);
        num += (d2[k] - a[k + 1]) * d2_dot;
        den += d2_dot * d2_dot;
    }
    num / den
}

#[test]
fn the_tip_acceleration_is_on_the_physics_clock_within_a_quarter_substep() {
    // #13: the acceleration used to lag d²w/dt² by two substeps (4/2/1/0.5 ms at 1/2/4/8).
    for substeps in [1, 2, 4, 8] {
        let h = BeamConfig::qiu2009().twin.tick_s / substeps as f64;
        let lag = accel_lag_s(substeps);
        eprintln!(
            "substeps {substeps}: lag {:.3} ms = {:.3} substeps",
            lag * 1e3,
            lag / h
        );
        assert!(
            lag.abs() < 0.25 * h,
            "substeps {substeps}: lag {lag} s, h {h} s"
        );
    }
}

#[test]
fn a_release_starts_exactly_at_its_deflection_and_the_first_sample_shows_it() {
    // #13: `release:0.2` started at 0.194 m (a small-angle shape scaled), and the first
    // /daq/sample of a release showed deflection 0.
    use hw::Backend;
    use twin::model::backend::TwinBackend;
    use twin::model::excitation::Excitation;
    let cfg = BeamConfig::qiu2009();
    for tip in [0.01, 0.2] {
        let beam = Beam::new(&cfg).expect("the tuned twin builds");
        let excitation = Excitation::Release {
            tip_deflection_m: tip,
        };
        let mut backend = TwinBackend::new(beam, excitation).expect("backend");
        let first = backend
            .probes()
            .tip_deflection_m
            .expect("the twin knows it");
        assert_near!(first, tip, 1e-9 * tip.max(1.0), "release:{tip}");
        let sample = backend.read_sample().expect("a sample");
        assert!(sample.accel_v.is_finite());
        backend.tick().expect("one tick");
        let after = backend.probes().tip_deflection_m.expect("deflection");
        assert!(
            after < tip && after > 0.9 * tip,
            "{after} one tick after release:{tip}"
        );
    }
}
