//! #13: the physical model (FE with clamp spring, rotary inertia, patches), its calibration to
//! `[targets]`, and the twin reproducing it in every mode below the sampling Nyquist frequency,
//! for the paper beam and for beams nobody tuned for.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

#[macro_use]
mod common;

use twin::analysis::modes::band;
use twin::config::BeamConfig;
use twin::model::{twin_params, Beam};
use twin::reference::fe::{FeBeam, FeOptions};
use twin::reference::PhysicalModel;

/// Natural frequencies (Hz) of a uniform Euler–Bernoulli cantilever with a rotational spring
/// `k` at the clamp and a tip body (mass `m`, rotary inertia `j`) at x = L, from the closed-form
/// frequency equation: w = B sin βx + C (cosh βx − cos βx) + D sinh βx (w(0) = 0), with
/// EI w''(0) = k w'(0), EI w''(L) = J ω² w'(L), EI w'''(L) = −m ω² w(L). Independent of the FE.
fn analytic_hz(ei: f64, mu: f64, l: f64, k: f64, m: f64, j: f64, count: usize) -> Vec<f64> {
    let det = |beta: f64| {
        let w2 = ei * beta.powi(4) / mu;
        let (s, c, sh, ch) = (
            (beta * l).sin(),
            (beta * l).cos(),
            (beta * l).sinh(),
            (beta * l).cosh(),
        );
        // Rows: clamp moment, tip moment, tip shear; columns B, C, D. Scaled by cosh βL so the
        // determinant stays finite.
        let r0 = [-k, 2.0 * ei * beta, -k];
        let wl = [s, ch - c, sh];
        let dwl = [beta * c, beta * (sh + s), beta * ch];
        let d2 = [-beta * beta * s, beta * beta * (ch + c), beta * beta * sh];
        let d3 = [
            -beta.powi(3) * c,
            beta.powi(3) * (sh - s),
            beta.powi(3) * ch,
        ];
        let r1: Vec<f64> = (0..3)
            .map(|i| (ei * d2[i] - j * w2 * dwl[i]) / ch)
            .collect();
        let r2: Vec<f64> = (0..3).map(|i| (ei * d3[i] + m * w2 * wl[i]) / ch).collect();
        r0[0] * (r1[1] * r2[2] - r1[2] * r2[1]) - r0[1] * (r1[0] * r2[2] - r1[2] * r2[0])
            + r0[2] * (r1[0] * r2[1] - r1[1] * r2[0])
    };
    let mut out = Vec::new();
    let step = 0.002 / l;
    let mut b = step;
    let mut prev = det(b);
    while out.len() < count {
        let next_b = b + step;
        let next = det(next_b);
        if prev.signum() != next.signum() {
            let (mut lo, mut hi, mut flo) = (b, next_b, prev);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                let fm = det(mid);
                if fm.signum() == flo.signum() {
                    lo = mid;
                    flo = fm;
                } else {
                    hi = mid;
                }
            }
            let beta = 0.5 * (lo + hi);
            out.push((ei * beta.powi(4) / mu).sqrt() / (2.0 * std::f64::consts::PI));
        }
        b = next_b;
        prev = next;
    }
    out
}

#[test]
fn the_fe_model_with_clamp_spring_and_tip_rotary_inertia_matches_the_closed_form_solution() {
    let mut cfg = BeamConfig::qiu2009();
    cfg.targets = None;
    cfg.model.patch_mass = false;
    cfg.model.patch_stiffness = false;
    cfg.accelerometer.position_m = cfg.beam.length_m;
    cfg.accelerometer.rotary_inertia_kgm2 = 2e-5;
    let sec = cfg.section();
    for k in [None, Some(500.0), Some(30.0)] {
        cfg.beam.clamp_rotational_stiffness_nm_per_rad = k;
        let fe = FeBeam::new(&cfg, FeOptions::physical(&cfg))
            .unwrap()
            .modes(4)
            .unwrap();
        let an = analytic_hz(
            sec.ei_nm2,
            sec.mass_per_length_kg_m,
            cfg.beam.length_m,
            k.unwrap_or(1e15),
            cfg.accelerometer.mass_kg,
            cfg.accelerometer.rotary_inertia_kgm2,
            4,
        );
        for i in 0..4 {
            // 60 Hermite elements: well inside 1e-4 for four modes.
            assert_near!(
                fe[i].frequency_hz / an[i],
                1.0,
                1e-4,
                "clamp {k:?}, mode {}",
                i + 1
            );
        }
    }
}

/// The band of `cfg`'s twin: (twin Hz, model Hz, twin ζ, model ζ, MAC) per mode.
fn band_of(cfg: &BeamConfig) -> Vec<(f64, f64, f64, f64, f64)> {
    let model = PhysicalModel::of(cfg).unwrap();
    let params = twin_params(&model).unwrap();
    let mut beam = Beam::with_params(cfg, cfg.twin.segments, params).unwrap();
    band(&mut beam, &model)
        .unwrap()
        .modes
        .iter()
        .map(|m| {
            (
                m.twin_hz,
                m.model_hz,
                m.twin_damping_ratio,
                m.model_damping_ratio,
                m.mac,
            )
        })
        .collect()
}

fn assert_band(cfg: &BeamConfig, what: &str) {
    let band = band_of(cfg);
    let nyquist = 0.5 / cfg.twin.tick_s;
    let model = PhysicalModel::of(cfg).unwrap();
    let expected = model.modes_below(nyquist).count();
    assert_eq!(
        band.len(),
        expected,
        "{what}: one entry per model mode below Nyquist"
    );
    assert!(expected >= 3, "{what}: a band worth the name");
    for (i, (f, fm, z, zm, mac)) in band.iter().enumerate() {
        assert_near!(f / fm, 1.0, 0.003, "{what}: mode {} frequency", i + 1);
        assert_near!(z / zm, 1.0, 0.1, "{what}: mode {} damping", i + 1);
        if i < 4 {
            assert!(*mac >= 0.99, "{what}: mode {} MAC {mac}", i + 1);
        }
    }
}

#[test]
fn the_paper_twin_reproduces_its_model_in_every_band_mode() {
    assert_band(&BeamConfig::qiu2009(), "paper beam");
}

#[test]
fn untuned_beams_get_their_models_modes_too() {
    let base = {
        let mut c = BeamConfig::qiu2009();
        c.targets = None;
        c
    };
    // The stiffer, shorter beam: L 0.45 m, h 2.5 mm, 20 g at 0.40 m.
    let mut stiff = base.clone();
    stiff.beam.length_m = 0.45;
    stiff.beam.thickness_m = 2.5e-3;
    stiff.accelerometer.mass_kg = 0.020;
    stiff.accelerometer.position_m = 0.40;
    assert_band(&stiff, "stiff short beam");
    // The mass near mid-span, a compliant clamp and a heavy accelerometer head.
    let mut mid = base.clone();
    mid.accelerometer.position_m = 0.30;
    mid.beam.clamp_rotational_stiffness_nm_per_rad = Some(300.0);
    mid.accelerometer.rotary_inertia_kgm2 = 2e-5;
    assert_band(&mid, "mass at 0.30 m, elastic clamp");
    // A longer beam with more modes in the band, on more segments.
    let mut long = base.clone();
    long.beam.length_m = 0.80;
    long.accelerometer.position_m = 0.78;
    long.twin.segments = 30;
    assert_band(&long, "0.80 m beam");
}

#[test]
fn calibration_hits_the_targets_through_either_ratio_parameter() {
    // The paper's f2/f1 lies above the bonded model's at matched f1: the bond is fitted.
    let paper = BeamConfig::qiu2009();
    let m = PhysicalModel::of(&paper).unwrap();
    let cal = m.calibration.clone().unwrap();
    assert!(cal
        .fitted
        .contains(&"model.patch_stiffness_factor".to_string()));
    // What `modes` and `tune` print names the parameter fitted, before and after.
    let said = cal.summary();
    let bond = format!(
        "patch bond factor {:.3} -> {:.3}",
        cal.before.patch_stiffness_factor, cal.after.patch_stiffness_factor
    );
    assert!(
        said.starts_with("fitted E ") && said.contains(&bond),
        "{said}"
    );
    assert!(cal.after.patch_stiffness_factor < 0.95, "{said}");
    assert!(said.contains("held accelerometer rotary inertia"), "{said}");
    let f = m.first_two_hz();
    assert_near!(f[0] / 2.50, 1.0, 0.002);
    assert_near!(f[1] / 16.41, 1.0, 0.002);
    assert_near!(m.damping_ratio(1) / 0.0052, 1.0, 0.05);
    assert_near!(m.damping_ratio(2) / 0.0050, 1.0, 0.05);
    // A lower ratio needs rotary inertia at the accelerometer.
    let mut low = paper.clone();
    low.targets.as_mut().unwrap().frequencies_hz = [2.50, 15.9];
    let m = PhysicalModel::of(&low).unwrap();
    let cal = m.calibration.clone().unwrap();
    assert!(
        cal.fitted
            .contains(&"accelerometer.rotary_inertia_kgm2".to_string()),
        "{cal:?}"
    );
    assert!(cal.after.tip_rotary_inertia_kgm2 > 0.0);
    let said = cal.summary();
    assert!(
        said.contains("accelerometer rotary inertia 0.000e0 -> ")
            && said.contains("held patch bond factor"),
        "{said}"
    );
    let f = m.first_two_hz();
    assert_near!(f[0] / 2.50, 1.0, 0.002);
    assert_near!(f[1] / 15.9, 1.0, 0.002);
    // The twin of the calibrated model sits on it.
    assert_band(&low, "rotary-inertia calibration");
    // A ratio no physical parameter here reaches is an error naming the key.
    let mut far = paper.clone();
    far.targets.as_mut().unwrap().frequencies_hz = [2.50, 40.0];
    let e = PhysicalModel::of(&far).unwrap_err().to_string();
    assert!(e.contains("targets.frequencies_hz"), "{e}");
}

#[test]
fn the_band_does_not_move_with_the_substep() {
    let mut cfg = BeamConfig::qiu2009();
    let mut bands = Vec::new();
    for substeps in [1, 2, 8] {
        cfg.twin.substeps = substeps;
        bands.push(band_of(&cfg));
    }
    for b in &bands[1..] {
        for (i, (m, r)) in b.iter().zip(&bands[0]).enumerate() {
            assert_near!(m.0 / r.0, 1.0, 1e-4, "mode {} frequency", i + 1);
            assert_near!(m.2 / r.2, 1.0, 0.02, "mode {} damping", i + 1);
        }
    }
}
