//! Calibration against a synthetic "rig": the twin with perturbed parameters (stiffness +3 %,
//! damping ×1.5, a different sensor lag, actuator gain −10 %, more noise, a 37 ms clock offset),
//! sampled at 1 kHz, exported to CSV as a DAQ logger would (ms time stamps, the PZT channel as
//! 12-bit codes) and imported. `calibrate` must recover the perturbation and `compare` must find
//! the offset and show the calibrated twin much closer to the rig than the base twin.
#![allow(clippy::unwrap_used)]

#[macro_use]
mod common;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use twin::calibrate::{calibrate, calibrated_toml, CalibrationOptions};
use twin::config::{BeamConfig, QIU2009_TOML};
use twin::import::import_csv;
use twin::model::excitation::Excitation;
use twin::model::tuned_params;

const OFFSET_S: f64 = 0.037;
const STIFFNESS: f64 = 1.03;
const DAMPING: f64 = 1.5;
const RIG_LAG_S: f64 = 0.050;
const GAIN: f64 = 0.9;

fn rig_config() -> BeamConfig {
    let mut c = BeamConfig::qiu2009();
    // Stiffness +3 % raises every frequency by √1.03; the tuner puts the rig's modes there.
    let s = STIFFNESS.sqrt();
    c.targets.as_mut().unwrap().frequencies_hz = [2.50 * s, 16.41 * s];
    c.targets.as_mut().unwrap().damping_ratios = [0.0052 * DAMPING, 0.0050 * DAMPING];
    c.signal_chain.accelerometer.lag_s = RIG_LAG_S;
    c.actuator.moment_scale = GAIN;
    c.signal_chain.accelerometer.noise_rms_v = 0.010;
    c.signal_chain.pzt_sensor.noise_rms_v = 0.004;
    c.signal_chain.seed = 42;
    c.twin.tick_s = 0.001; // a 1 kHz DAQ
    c.validate().unwrap();
    c
}

/// Run the rig and write what its logger would: 37 ms of quiet before the run starts.
fn rig_csv(cfg: &BeamConfig, excite: &str, duration_s: f64, path: &Path) {
    let params = tuned_params(cfg).unwrap();
    let excitation = Excitation::parse(excite, &cfg.excitation).unwrap();
    let r = common::run_law(
        cfg,
        &params,
        None,
        excitation,
        Default::default(),
        duration_s,
    );
    let tr = &r.trace;
    let code = |v: f64| ((v + 10.0) / 20.0 * 4095.0).round().clamp(0.0, 4095.0);
    let mut s = String::from("# synthetic rig, 1 kHz\nt_ms,ai0,ai1,ao0\n");
    let pre = (OFFSET_S / cfg.twin.tick_s).round() as usize;
    let mut state: u64 = 7;
    for k in 0..pre {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u = ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.03;
        writeln!(s, "{},{u:.5},{},0", k as f64, code(0.0)).unwrap();
    }
    for k in 0..tr.t_s.len() {
        writeln!(
            s,
            "{},{:.5},{},{:.5}",
            (pre + k) as f64,
            tr.accel_v[k],
            code(tr.pzt_sensor_v[k]),
            tr.dac_v[k] + tr.generator_v[k]
        )
        .unwrap();
    }
    std::fs::write(path, s).unwrap();
}

fn import(csv: &Path, excitation: &str) -> (String, hw::log::RunLog) {
    let out = csv.with_extension("mcap");
    let spec =
        common::daq_import_spec("time=t_ms,accel_v=ai0,pzt_v=ai1,dac_v=ao0", 1.0, excitation);
    let rep = import_csv(csv, &out, &spec).unwrap();
    assert_near!(rep.sample_period_s, 1e-3, 1e-9);
    (out.display().to_string(), hw::log::read_log(&out).unwrap())
}

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("beamtwin-calibration-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn calibrating_against_a_perturbed_rig_recovers_its_modes_lag_and_gain_and_cuts_the_error() {
    let d = dir();
    let rig = rig_config();
    rig_csv(&rig, "tap:0.004", 20.0, &d.join("tap.csv"));
    rig_csv(&rig, "chirp:1:40:1", 12.0, &d.join("chirp.csv"));
    let logs = vec![
        import(&d.join("tap.csv"), "tap:0.004"),
        import(&d.join("chirp.csv"), "chirp:1:40:1"),
    ];
    let base = BeamConfig::qiu2009();
    let (r, cal) = calibrate(&base, &logs, &CalibrationOptions::default()).unwrap();
    eprintln!("{}", r.table());

    // Modal targets: f to 0.5 %, ζ to 10 % of the rig's true values.
    for i in 0..2 {
        let (f, z) = (
            rig.targets.as_ref().unwrap().frequencies_hz[i],
            rig.targets.as_ref().unwrap().damping_ratios[i],
        );
        let ef = r.after.frequencies_hz[i] / f - 1.0;
        let ez = r.after.damping_ratios[i] / z - 1.0;
        assert!(
            ef.abs() < 0.005,
            "f{}: {} vs {f}",
            i + 1,
            r.after.frequencies_hz[i]
        );
        assert!(
            ez.abs() < 0.10,
            "zeta{}: {} vs {z}",
            i + 1,
            r.after.damping_ratios[i]
        );
    }
    // The model is reported before and after: the rig is 3 % stiffer, so the calibrated static
    // compliance at the accelerometer is ~3 % lower, and the couplings carry the fitted gain.
    let (mb, ma) = (&r.model_before, &r.model_after);
    assert_near!(
        ma.static_tip_compliance_m_per_n / mb.static_tip_compliance_m_per_n,
        1.0 / STIFFNESS,
        0.01
    );
    for k in 0..2 {
        let ratio = ma.modal_coupling[k].unwrap() / mb.modal_coupling[k].unwrap();
        assert!(
            ratio > 0.8 && ratio < 1.0,
            "mode {} coupling ratio {ratio}",
            k + 1
        );
    }
    // Actuator gain to 5 %.
    let eg = r.after.moment_scale / GAIN - 1.0;
    assert!(
        eg.abs() < 0.05,
        "moment_scale {} vs {GAIN}",
        r.after.moment_scale
    );

    let tap = &r.validation[0];
    assert_eq!(tap.excitation, "tap:0.004");
    // Phase lags of the calibrated twin within 3° of the rig's, both modes.
    for i in 0..2 {
        let d = tap.after.phi_diff_deg[i].unwrap();
        assert!(d.abs() < 3.0, "phi{} rig − twin = {d}°", i + 1);
    }
    // The uncalibrated twin was further off in lag at mode 2 than the tolerance.
    assert!(tap.before.phi_diff_deg[1].unwrap().abs() > 3.0);
    for v in &r.validation {
        // compare finds the 37 ms clock offset to within one rig sample (1 ms).
        assert_near!(v.after.offset_s, OFFSET_S, 1e-3, "{}", v.log);
        // The calibrated twin's accelerometer NRMSE is at least 3× lower.
        let (b, a) = (v.before.accel_nrmse.unwrap(), v.after.accel_nrmse.unwrap());
        assert!(b >= 3.0 * a, "{}: NRMSE before {b}, after {a}", v.log);
    }

    // The written file is the base file with the new values (comments kept) and loads back.
    let text = calibrated_toml(QIU2009_TOML, &r).unwrap();
    assert!(text.starts_with("# Calibrated by `beamtwin calibrate`"));
    assert!(text.contains("# The smart cantilever of Qiu"));
    let back = BeamConfig::from_toml_str(&text).unwrap();
    for i in 0..2 {
        assert_near!(
            back.targets.as_ref().unwrap().frequencies_hz[i]
                / cal.targets.as_ref().unwrap().frequencies_hz[i],
            1.0,
            1e-5
        );
        assert_near!(
            back.targets.as_ref().unwrap().damping_ratios[i]
                / cal.targets.as_ref().unwrap().damping_ratios[i],
            1.0,
            1e-5
        );
    }
    assert_near!(
        back.actuator.moment_scale / cal.actuator.moment_scale,
        1.0,
        1e-5
    );
    assert_near!(
        back.signal_chain.accelerometer.lag_s,
        cal.signal_chain.accelerometer.lag_s,
        1e-8
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn a_calibration_from_an_ambient_rig_record_finds_its_modes_and_says_how_sure_it_is() {
    // #17: a stationary rig record whose log does not say how it was excited (the import says
    // `unknown`), 90 s. Covariance SSI gives the modal targets with 95 % intervals; with no
    // replayable excitation, no lag or gain is fitted (the notes say so).
    let d = std::env::temp_dir().join(format!(
        "beamtwin-calibration-ambient-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&d).unwrap();
    let rig = rig_config();
    rig_csv(&rig, "random:1.5", 90.0, &d.join("ambient.csv"));
    let logs = vec![import(&d.join("ambient.csv"), "unknown")];
    let (r, _) = calibrate(
        &BeamConfig::qiu2009(),
        &logs,
        &CalibrationOptions::default(),
    )
    .unwrap();
    eprintln!("{}", r.table());
    let truth = rig.targets.as_ref().unwrap();
    for i in 0..2 {
        let m = r.rig.modes.iter().find(|m| m.mode == i + 1).unwrap();
        assert_eq!(m.source, "ssi-cov");
        // f to 1 % and inside its interval (90 s is 230 cycles of mode 1); ζ inside its
        // interval, and the interval says it is not exact.
        assert_near!(
            r.after.frequencies_hz[i] / truth.frequencies_hz[i],
            1.0,
            0.01
        );
        let holds = |what: &str, ci: Option<[f64; 2]>, v: f64| {
            let [lo, hi] = ci.unwrap();
            assert!(
                lo <= v && v <= hi,
                "mode {}: {what} {v} outside [{lo}, {hi}]",
                i + 1
            );
            [lo, hi]
        };
        holds("f", m.frequency_hz_ci, truth.frequencies_hz[i]);
        let z = truth.damping_ratios[i];
        let [lo, hi] = holds("ζ", m.damping_ratio_ci, z);
        assert!(
            hi - lo > 0.05 * z,
            "mode {}: [{lo}, {hi}] is too sure",
            i + 1
        );
    }
    assert!(r.table().contains("95 %"), "{}", r.table());
    assert!(
        r.notes.iter().any(|n| n.contains("cannot be replayed")),
        "{:?}",
        r.notes
    );
    std::fs::remove_dir_all(&d).ok();
}
