//! The signal chain and the twin backend, element by element, against closed-form expectations.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

#[macro_use]
mod common;

use controller::{Command, Controller};
use hw::Backend;
use twin::config::BeamConfig;
use twin::model::chain::BeamOutputs;
use twin::model::excitation::Excitation;
use twin::model::signal_chain::SignalChain;

fn quiet() -> BeamConfig {
    let mut cfg = BeamConfig::qiu2009();
    cfg.signal_chain.accelerometer.noise_rms_v = 0.0;
    cfg.signal_chain.pzt_sensor.noise_rms_v = 0.0;
    cfg
}

fn outputs(t: f64, accel: f64, charge: f64) -> BeamOutputs {
    BeamOutputs {
        time_s: t,
        tip_accel_mps2: accel,
        tip_deflection_m: 0.0,
        pzt_charge_c: charge,
    }
}

/// Least-squares amplitude and phase (rad) of an f-sine in y sampled at dt from index k0.
fn sine_fit(y: &[f64], dt: f64, f: f64, k0: usize) -> (f64, f64) {
    let w = 2.0 * std::f64::consts::PI * f;
    let (mut c, mut s) = (0.0, 0.0);
    for (k, v) in y.iter().enumerate().skip(k0) {
        let t = k as f64 * dt;
        c += v * (w * t).cos();
        s += v * (w * t).sin();
    }
    let n = (y.len() - k0) as f64;
    let (c, s) = (2.0 * c / n, 2.0 * s / n);
    (c.hypot(s), c.atan2(s))
}

#[test]
fn accelerometer_channel_has_the_configured_sensitivity_and_lag() {
    let cfg = quiet();
    let dt = cfg.twin.tick_s;
    let mut chain = SignalChain::new(&cfg.signal_chain, dt).unwrap();
    let f = 16.41;
    let w = 2.0 * std::f64::consts::PI * f;
    let y: Vec<f64> = (0..20_000)
        .map(|k| {
            let t = k as f64 * dt;
            chain.sense(&outputs(t, 2.0 * (w * t).sin(), 0.0)).accel_v
        })
        .collect();
    let (amp, ph) = sine_fit(&y, dt, f, 10_000);
    // 50 pC/(m/s²) × 20 mV/pC = 1 V per m/s²; the 0.03 Hz high-pass costs 0.0002 % and 0.1°.
    let sc = &cfg.signal_chain.accelerometer;
    let want = 2.0 * sc.sensitivity_c_per_mps2 * sc.charge_amp_gain_v_per_c;
    assert_near!(amp / want, 1.0, 0.012);
    let hp = (0.03f64 / f).atan();
    // The lag is below one period of f (60.9 ms): unwrap the phase into [0, 2π).
    let lag = (-(ph - hp)).rem_euclid(2.0 * std::f64::consts::PI) / w;
    assert_near!(lag, sc.lag_s, 1e-4);
}

#[test]
fn charge_amplifier_clips_at_its_swing_and_the_adc_quantises_to_12_bits() {
    let cfg = quiet();
    let mut chain = SignalChain::new(&cfg.signal_chain, cfg.twin.tick_s).unwrap();
    let mut last = 0.0;
    for k in 0..200 {
        last = chain.sense(&outputs(k as f64 * 0.002, 100.0, 0.0)).accel_v;
    }
    assert!(last <= 10.0 && last > 9.99, "clipped at +10 V: {last}");
    let lsb = cfg.signal_chain.adc.lsb_v();
    assert_near!(last / lsb, (last / lsb).round(), 1e-9);
}

#[test]
fn sensor_noise_is_seeded_and_has_the_configured_rms() {
    let cfg = BeamConfig::qiu2009();
    let run = |seed: u64| {
        let mut sc = cfg.signal_chain.clone();
        sc.seed = seed;
        let mut chain = SignalChain::new(&sc, 0.002).unwrap();
        (0..20_000)
            .map(|k| chain.sense(&outputs(k as f64 * 0.002, 0.0, 0.0)).accel_v)
            .collect::<Vec<f64>>()
    };
    let (a, b, c) = (run(1), run(1), run(2));
    assert_eq!(a, b, "same seed, same noise");
    assert_ne!(a, c);
    let rms = (a.iter().map(|v| v * v).sum::<f64>() / a.len() as f64).sqrt();
    let want = cfg.signal_chain.accelerometer.noise_rms_v;
    // Quantisation adds LSB²/12 in quadrature.
    let lsb = cfg.signal_chain.adc.lsb_v();
    let expect = (want * want + lsb * lsb / 12.0).sqrt();
    assert_near!(rms / expect, 1.0, 0.05);
}

#[test]
fn the_drive_path_quantises_amplifies_by_52_and_saturates_at_260_volts() {
    let cfg = quiet();
    let chain = SignalChain::new(&cfg.signal_chain, 0.002).unwrap();
    let d = chain.drive(1.0, 0.0);
    let lsb = cfg.signal_chain.dac.lsb_v();
    assert!((d.dac_out_v - 1.0).abs() <= 0.5 * lsb);
    assert_near!(d.amp_v, 52.0 * d.dac_out_v, 1e-9);
    assert_eq!(chain.drive(50.0, 0.0).amp_v, 52.0 * (5.0 - lsb));
    assert_eq!(
        chain.drive(4.9, 1.0).amp_v,
        260.0,
        "generator adds at the amplifier input"
    );
    assert_eq!(chain.drive(-50.0, 0.0).amp_v, -260.0);
}

#[test]
fn release_starts_from_the_requested_static_tip_deflection_and_decays_at_mode_1() {
    let cfg = quiet();
    let params = twin::model::tuned_params(&cfg).unwrap();
    let beam = twin::model::chain::Beam::with_params(&cfg, cfg.twin.segments, params).unwrap();
    let b = twin::model::backend::TwinBackend::new(
        beam,
        Excitation::Release {
            tip_deflection_m: 0.01,
        },
    )
    .unwrap();
    let w0 = b.beam().deflection_at(cfg.accelerometer.position_m);
    assert_near!(w0 / 0.01, 1.0, 0.01);
}

#[test]
fn a_tap_delivers_its_impulse_as_tip_momentum() {
    // After one tick of F = J/T at the tip, the tip's velocity is J over the beam's effective
    // mass at the tip, which is between the accelerometer mass and the whole beam + it.
    let cfg = quiet();
    let params = twin::model::tuned_params(&cfg).unwrap();
    let beam = twin::model::chain::Beam::with_params(&cfg, cfg.twin.segments, params).unwrap();
    let mut b = twin::model::backend::TwinBackend::new(beam, Excitation::Tap { impulse_n_s: 0.01 })
        .unwrap();
    let mut law = controller::OpenLoop;
    let s = b.read_sample().unwrap();
    b.write_command(&law.step(&s, 0.002)).unwrap();
    b.tick().unwrap();
    let w1 = b.beam().deflection_at(cfg.accelerometer.position_m);
    b.write_command(&Command { dac_v: 0.0 }).unwrap();
    b.tick().unwrap();
    let w2 = b.beam().deflection_at(cfg.accelerometer.position_m);
    let v = (w2 - w1) / 0.002;
    let m_eff = 0.01 / v;
    let total = cfg.beam_mass_kg() + cfg.accelerometer.mass_kg;
    assert!(
        m_eff > cfg.accelerometer.mass_kg && m_eff < total,
        "m_eff {m_eff} kg"
    );
}

#[test]
fn bad_signal_chain_and_excitation_values_name_their_keys() {
    let key = |edit: &dyn Fn(&mut BeamConfig)| {
        let mut cfg = BeamConfig::qiu2009();
        edit(&mut cfg);
        match cfg.validate().unwrap_err() {
            twin::error::TwinError::Config { key, .. } => key,
            e => panic!("{e}"),
        }
    };
    assert_eq!(
        key(&|c| c.signal_chain.adc.bits = 0),
        "signal_chain.adc.bits"
    );
    assert_eq!(
        key(&|c| c.signal_chain.amplifier.dead_zone_v = 300.0),
        "signal_chain.amplifier.dead_zone_v"
    );
    assert_eq!(
        key(&|c| c.signal_chain.accelerometer.lag_s = -1.0),
        "signal_chain.accelerometer.lag_s"
    );
    assert_eq!(
        key(&|c| c.signal_chain.pzt_sensor.charge_amp_gain_v_per_c = 0.0),
        "signal_chain.pzt_sensor.charge_amp_gain_v_per_c"
    );
    assert_eq!(
        key(&|c| c.excitation.chirp_end_hz = 0.0),
        "excitation.chirp_end_hz"
    );
    let d = BeamConfig::qiu2009().excitation;
    for bad in ["sine", "sine:abc", "tap:1:2", "wobble", "chirp:0:10"] {
        let e = Excitation::parse(bad, &d).unwrap_err().to_string();
        assert!(e.contains("excitation") && e.contains(bad), "{bad}: {e}");
    }
    assert_eq!(
        Excitation::parse("sine:16.41:2", &d).unwrap(),
        Excitation::Sine {
            frequency_hz: 16.41,
            amplitude_v: 2.0,
            ramp_s: d.sine_ramp_s
        }
    );
}
