//! #17: every mode from any record. The records are made here, outside the identification
//! code: each mode an exactly discretised damped oscillator (its transition matrix e^{Ah} in
//! closed form, so the sampled poles are exactly e^{sh} of the stated f and ζ), two channels
//! of weighted modal responses, 2 % white measurement noise and 12-bit quantisation over
//! ±10 V. The twin's own random run is checked against the twin's step-map modes.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod common;

use hw::log::{DaqCommand, DaqSample, RunLog, RunMeta};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use twin::ident::identify_log;

const DT: f64 = 0.002;
/// (damped frequency Hz, damping ratio, accelerometer weight, PZT weight) — the paper beam's
/// first three modes as the peers saw them.
const MODES: [(f64, f64, f64, f64); 3] = [
    (2.5, 0.0052, 1.0, 1.0),
    (16.41, 0.005, 0.8, -1.6),
    (44.0, 0.008, 0.5, 1.2),
];

/// The closed-form transition matrix of q'' + 2ζω q' + ω² q = 0 over one step, for (q, q').
fn transition(f_hz: f64, z: f64) -> [[f64; 2]; 2] {
    let wd = 2.0 * std::f64::consts::PI * f_hz;
    let wn = wd / (1.0 - z * z).sqrt();
    let s = z * wn;
    let (c, sn, e) = ((wd * DT).cos(), (wd * DT).sin(), (-s * DT).exp());
    [
        [e * (c + s / wd * sn), e * sn / wd],
        [-e * wn * wn / wd * sn, e * (c - s / wd * sn)],
    ]
}

/// A record of `seconds`: `kick` sets each mode's initial velocity (a free decay), `drive` the
/// standard deviation of white velocity increments per step (ambient). Outputs are the modal
/// accelerations weighted per channel, scaled to `peak_v`, plus 2 % noise, quantised.
fn record(seconds: f64, seed: u64, decay: bool, peak_v: f64) -> RunLog {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let n = (seconds / DT) as usize;
    let phis: Vec<_> = MODES.iter().map(|m| transition(m.0, m.1)).collect();
    let mut q: Vec<[f64; 2]> = MODES
        .iter()
        .map(|m| [0.0, if decay { 1.0 / m.0 } else { 0.0 }])
        .collect();
    let mut a = Vec::with_capacity(n);
    let mut p = Vec::with_capacity(n);
    for _ in 0..n {
        let (mut ya, mut yp) = (0.0, 0.0);
        for (i, m) in MODES.iter().enumerate() {
            let [x, v] = q[i];
            let f = phis[i];
            let w = 2.0 * std::f64::consts::PI * m.0;
            let kick: f64 = if decay {
                0.0
            } else {
                rng.sample::<f64, _>(StandardNormal) / m.0
            };
            q[i] = [f[0][0] * x + f[0][1] * v, f[1][0] * x + f[1][1] * v + kick];
            // Modal acceleration −ω²q − 2ζωq' (accelerometer) and strain ∝ ω q (PZT).
            let acc = -w * w * x - 2.0 * m.1 * w * v;
            ya += m.2 * acc;
            yp += m.3 * w * x * 20.0;
        }
        a.push(ya);
        p.push(yp);
    }
    let scale = |y: &mut Vec<f64>, rng: &mut rand::rngs::StdRng| {
        let rms = (y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64).sqrt();
        let peak = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let lsb = 20.0 / 4096.0;
        for v in y.iter_mut() {
            let noisy = *v / peak * peak_v
                + 0.02 * rms / peak * peak_v * rng.sample::<f64, _>(StandardNormal);
            *v = (noisy / lsb).round() * lsb;
        }
    };
    scale(&mut a, &mut rng);
    scale(&mut p, &mut rng);
    RunLog {
        meta: Some(RunMeta {
            beamtwin_version: "test".into(),
            backend: "synthetic".into(),
            law: "open-loop".into(),
            excitation: if decay { "tap:0.004" } else { "none" }.into(),
            sample_period_s: DT,
            seed,
            rig_toml: String::new(),
            controller_toml: String::new(),
        }),
        samples: a
            .iter()
            .zip(&p)
            .enumerate()
            .map(|(k, (a, p))| DaqSample {
                t_s: k as f64 * DT,
                accel_v: *a,
                pzt_sensor_v: *p,
                tip_accel_mps2: None,
                tip_deflection_m: None,
                dac_held_v: None,
                device_seq: None,
            })
            .collect(),
        commands: (0..n)
            .map(|k| DaqCommand {
                t_s: k as f64 * DT,
                dac_v: 0.0,
                amp_v: None,
                generator_v: None,
            })
            .collect(),
        ..RunLog::default()
    }
}

#[test]
fn a_three_mode_free_decay_gives_all_three_modes() {
    // Acceptance: f within 0.05 %, ζ within 5 %.
    let log = record(20.0, 3, true, 8.0);
    let id = identify_log(&log, 6.4).unwrap();
    assert_eq!(id.detected.kind, "decay");
    assert_eq!(id.modes.len(), 3, "{:#?}", id.modes);
    for (m, t) in id.modes.iter().zip(&MODES) {
        let z = m.damping_ratio.unwrap();
        assert!(
            (m.frequency_hz / t.0 - 1.0).abs() < 5e-4,
            "{} vs {}",
            m.frequency_hz,
            t.0
        );
        assert!(
            (z / t.1 - 1.0).abs() < 0.05,
            "mode {}: ζ {z} vs {}",
            m.mode,
            t.1
        );
        let [lo, hi] = m.frequency_hz_ci.unwrap();
        assert!(lo < m.frequency_hz && m.frequency_hz < hi);
    }
    assert_eq!(id.diagram.unwrap().method, "ERA");
}

#[test]
fn a_120_s_ambient_record_gives_all_three_modes_on_every_seed_with_honest_intervals() {
    // Acceptance: all three modes on every seed, f within 0.5 % (median ≤ 0.2 %), the ζ
    // interval holding the truth on at least 4 of 5 seeds (per mode).
    let mut errors = Vec::new();
    let mut covered = [0usize; 3];
    for seed in 1..=5 {
        let log = record(120.0, seed, false, 3.0);
        let id = identify_log(&log, 6.4).unwrap();
        assert_eq!(id.detected.kind, "broadband", "seed {seed}");
        assert_eq!(id.modes.len(), 3, "seed {seed}: {:#?}", id.modes);
        for (i, (m, t)) in id.modes.iter().zip(&MODES).enumerate() {
            assert_eq!(m.source, "ssi-cov");
            let e = (m.frequency_hz / t.0 - 1.0).abs();
            assert!(
                e < 5e-3,
                "seed {seed} mode {}: {} vs {}",
                i + 1,
                m.frequency_hz,
                t.0
            );
            errors.push(e);
            let [lo, hi] = m.damping_ratio_ci.unwrap();
            if lo <= t.1 && t.1 <= hi {
                covered[i] += 1;
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    assert!(
        errors[errors.len() / 2] <= 2e-3,
        "median error {}",
        errors[errors.len() / 2]
    );
    assert!(
        covered.iter().all(|&c| c >= 4),
        "ζ intervals covering the truth: {covered:?}"
    );
}

#[test]
fn bad_records_get_a_clear_error() {
    // Too short for the lowest mode: 1.2 s of decay after the skip holds 3 cycles of 2.5 Hz.
    let e = identify_log(&record(2.2, 1, true, 8.0), 6.4)
        .unwrap_err()
        .to_string();
    assert!(e.contains("cycles of the lowest mode"), "{e}");
    // Clipped: an ambient record driven into the ±10 V rails.
    let mut clipped = record(60.0, 2, false, 3.0);
    for s in &mut clipped.samples {
        s.accel_v = s.accel_v.clamp(-1.0, 1.0);
    }
    let e = identify_log(&clipped, 6.4).unwrap_err().to_string();
    assert!(e.contains("clipped"), "{e}");
    // Constant, and one channel only.
    let mut constant = record(30.0, 3, false, 3.0);
    for s in &mut constant.samples {
        s.accel_v = 0.25;
    }
    let e = identify_log(&constant, 6.4).unwrap_err().to_string();
    assert!(e.contains("accelerometer channel is constant"), "{e}");
    let mut one = record(30.0, 4, false, 3.0);
    for s in &mut one.samples {
        s.pzt_sensor_v = 0.0;
    }
    let e = identify_log(&one, 6.4).unwrap_err().to_string();
    assert!(e.contains("PZT sensor channel is constant"), "{e}");
}

#[test]
fn the_twins_own_60_s_random_run_gives_its_modes_with_intervals() {
    // Acceptance: f1, f2 within 0.3 % of the twin's step-map modes, ζ with an interval.
    use twin::config::BeamConfig;
    use twin::model::excitation::Excitation;
    let cfg = BeamConfig::qiu2009();
    let params = twin::model::tuned_params(&cfg).unwrap();
    let random = Excitation::Random {
        rms_v: 1.0,
        seed: 5,
    };
    let log = common::open_loop_log(&cfg, &params, random, 60.0, "ssi-random");
    let id = identify_log(&log, 6.4).unwrap();
    let truth = twin::analysis::modes::ModesReport::compute(&cfg)
        .unwrap()
        .band
        .modes;
    for (k, (m, truth)) in id.modes.iter().zip(&truth).take(2).enumerate() {
        let t = truth.twin_hz;
        assert!(
            (m.frequency_hz / t - 1.0).abs() < 3e-3,
            "mode {}: {} vs {t}",
            k + 1,
            m.frequency_hz
        );
        let [lo, hi] = m.damping_ratio_ci.unwrap();
        assert!(lo < hi && m.damping_ratio.unwrap() > 0.0);
        eprintln!(
            "mode {}: f {:.4} (twin {t:.4}), ζ {:.5} [{lo:.5}, {hi:.5}] (twin {:.5})",
            k + 1,
            m.frequency_hz,
            m.damping_ratio.unwrap(),
            truth.twin_damping_ratio
        );
    }
}
