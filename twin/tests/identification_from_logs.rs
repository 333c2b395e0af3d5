//! The paper's identification experiments (§4.2) on the twin, through its MCAP logs: a tap
//! for mode 1, a persistent sine at f₂ for mode 2. `identify` must give the paper's numbers.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

#[macro_use]
mod common;

use twin::config::BeamConfig;
use twin::ident::from_log::{combine, identify_log, Identification};
use twin::model::excitation::Excitation;
use twin::model::tuned_params;

#[test]
fn twin_logs_of_the_papers_identification_runs_give_its_frequencies_damping_and_phase_lags() {
    let id = identify_paper_runs(&BeamConfig::qiu2009(), "id", 20.0);
    let m1 = id.modes.iter().find(|m| m.mode == 1).unwrap();
    let m2 = id.modes.iter().find(|m| m.mode == 2).unwrap();
    // Tolerances: f to 0.01 Hz, ζ1 to 5 %, φ to 1° (the paper quotes φ to 0.01 rad = 0.6°),
    // Δt2 to 0.3 ms.
    assert_near!(m1.frequency_hz, 2.50, 0.01);
    assert_near!(m2.frequency_hz, 16.41, 0.01);
    let z1 = m1.damping_ratio.unwrap();
    assert_near!(z1 / 0.0052, 1.0, 0.05);
    assert_near!(m1.phase_lag_deg, -53.28, 1.0);
    assert_near!(m2.phase_lag_deg, -170.2, 1.0);
    assert_eq!(m2.source, "persistent");
    assert_near!(m2.phase_time_ms, -28.8, 0.3);
    assert_near!(m1.phase_time_ms, -59.2, 1.2);
    assert_near!(id.delta_phi1_deg.unwrap(), -27.36, 1.0);
}

#[test]
fn without_the_fitted_lag_the_twin_does_not_show_the_papers_phase_lags() {
    // The lags come from the documented sensor-chain model, not from the identification: with
    // lag_s = 0 the mode-1 lag collapses to about −1°.
    let mut cfg = BeamConfig::qiu2009();
    cfg.signal_chain.accelerometer.lag_s = 0.0;
    let params = tuned_params(&cfg).unwrap();
    let tap = Excitation::Tap { impulse_n_s: 0.004 };
    let log = common::open_loop_log(&cfg, &params, tap, 10.0, "nolag");
    let id = identify_log(&log, 6.4).unwrap().modes;
    let m1 = id.iter().find(|m| m.mode == 1).unwrap();
    assert!(m1.phase_lag_deg.abs() < 5.0 || (m1.phase_lag_deg + 360.0).abs() < 5.0);
}

/// The paper's two identification runs on the twin of `cfg` — a 0.004 N·s tap for `tap_s`
/// seconds, a 1 V sine at f2 for 8 s — logged to MCAP, read back (every sample there) and
/// identified together.
fn identify_paper_runs(cfg: &BeamConfig, tag: &str, tap_s: f64) -> Identification {
    let params = tuned_params(cfg).unwrap();
    let mut all = Vec::new();
    for (name, excitation, duration_s) in [
        ("tap", Excitation::Tap { impulse_n_s: 0.004 }, tap_s),
        (
            "sine",
            Excitation::Sine {
                frequency_hz: 16.41,
                amplitude_v: 1.0,
                ramp_s: 0.5,
            },
            8.0,
        ),
    ] {
        let log = common::open_loop_log(
            cfg,
            &params,
            excitation,
            duration_s,
            &format!("{tag}-{name}"),
        );
        assert_eq!(
            log.samples.len(),
            (duration_s / cfg.twin.tick_s).round() as usize
        );
        all.extend(identify_log(&log, 6.4).unwrap().modes);
    }
    combine(all)
}

/// φ1 and φ2 identified from the twin's logs of `cfg` (a 10 s tap).
fn identified_phase_lags_deg(cfg: &BeamConfig, tag: &str) -> (f64, f64) {
    let id = identify_paper_runs(cfg, tag, 10.0);
    let phi = |k| id.modes.iter().find(|m| m.mode == k).unwrap().phase_lag_deg;
    (phi(1), phi(2))
}

#[test]
fn the_phase_lags_do_not_move_when_the_substep_changes() {
    // #13: with the acceleration estimate two substeps late, substeps 8 moved φ2 by ~9°; now the
    // loop's phases are the physics' and the fitted lag's, whatever the integrator's substep.
    let base = BeamConfig::qiu2009();
    let (phi1_2, phi2_2) = identified_phase_lags_deg(&base, "s2");
    let mut fine = base.clone();
    fine.twin.substeps = 8;
    let (phi1_8, phi2_8) = identified_phase_lags_deg(&fine, "s8");
    assert_near!(phi1_2, -53.28, 1.0, "substeps 2");
    assert_near!(phi2_2, -170.2, 1.0, "substeps 2");
    assert_near!(phi1_8, phi1_2, 1.0, "substeps 8 vs 2");
    assert_near!(phi2_8, phi2_2, 1.0, "substeps 8 vs 2");
}
