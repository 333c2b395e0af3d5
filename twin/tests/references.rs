//! The analytic and FE references against the paper's printed numbers and each other.

#[macro_use]
mod common;

use twin::analysis::modes::paper;
use twin::config::BeamConfig;
use twin::reference::analytic::Cantilever;
use twin::reference::fe::{FeBeam, FeOptions};

/// Half a unit in the last printed digit, plus 1e-6 because the paper's inputs are themselves
/// rounded (β1 with tip mass computes to 1.663500, exactly on the rounding boundary).
fn printed(digits: i32) -> f64 {
    0.5 * 10f64.powi(-digits) + 1e-6
}

#[test]
fn analytic_betas_and_frequencies_match_the_papers_printed_digits() {
    let cfg = BeamConfig::qiu2009();
    let bare = Cantilever::bare(&cfg).modes(2).unwrap();
    let tip = Cantilever::with_tip_mass(&cfg).modes(2).unwrap();
    // (what, computed, printed, printed decimals): β to 3 decimals, f to 2 (paper Table 1).
    for i in 0..2 {
        for (what, got, want, digits) in [
            ("β, no tip mass", bare[i].beta, paper::BETA_NO_TIP[i], 3),
            ("β, tip mass", tip[i].beta, paper::BETA_TIP[i], 3),
            (
                "f, no tip mass",
                bare[i].frequency_hz,
                paper::HZ_NO_TIP[i],
                2,
            ),
            ("f, tip mass", tip[i].frequency_hz, paper::HZ_TIP[i], 2),
        ] {
            assert!(
                (got - want).abs() <= printed(digits),
                "mode {}: {what} {got} vs printed {want}",
                i + 1
            );
        }
    }
}

#[test]
fn bare_cantilever_betas_are_the_textbook_roots() {
    // 1 + cosh β cos β = 0: 1.87510407, 4.69409113, 7.85475744 (Blevins).
    let cfg = BeamConfig::qiu2009();
    let b = Cantilever::bare(&cfg).betas(3).unwrap();
    for (got, want) in b.iter().zip([1.875_104_07, 4.694_091_13, 7.854_757_44]) {
        assert_near!(*got, want, 1e-7);
    }
}

#[test]
fn actuator_slope_differences_match_the_paper() {
    let cfg = BeamConfig::qiu2009();
    let c = Cantilever::with_tip_mass(&cfg);
    let modes = c.modes(2).unwrap();
    for (i, (m, want)) in modes.iter().zip(paper::SLOPE_DIFF).enumerate() {
        let d = c.slope_difference(m.beta, cfg.actuator.x1_m, cfg.actuator.x2_m);
        assert!((d - want).abs() <= printed(3), "mode {}: {d}", i + 1);
    }
}

#[test]
fn fe_converges_to_the_analytic_tip_mass_case_within_0_1_percent() {
    let cfg = BeamConfig::qiu2009();
    let analytic = Cantilever::with_tip_mass(&cfg).modes(3).unwrap();
    let mut opt = FeOptions::paper(&cfg);
    opt.point_mass_at_m = Some(cfg.beam.length_m);
    let mut last_err = f64::INFINITY;
    for elements in [4, 8, 32] {
        opt.elements = elements;
        let fe = FeBeam::new(&cfg, opt).unwrap().modes(3).unwrap();
        let err = (0..3)
            .map(|i| (fe[i].frequency_hz / analytic[i].frequency_hz - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(
            err <= last_err + 1e-12,
            "FE error grew with refinement: {err} > {last_err}"
        );
        last_err = err;
    }
    assert!(
        last_err < 1e-3,
        "32-element FE is {last_err} off the analytic modes"
    );
}

#[test]
fn fe_mode_shape_matches_the_analytic_shape() {
    let cfg = BeamConfig::qiu2009();
    let c = Cantilever::with_tip_mass(&cfg);
    let beta = c.modes(2).unwrap()[1].beta;
    let mut opt = FeOptions::paper(&cfg);
    opt.point_mass_at_m = Some(cfg.beam.length_m);
    opt.elements = 60;
    let fe = &FeBeam::new(&cfg, opt).unwrap().modes(2).unwrap()[1];
    let tip_fe = *fe.w.last().unwrap();
    let tip_an = c.shape(beta, cfg.beam.length_m)[0];
    for (x, w) in fe.x_m.iter().zip(&fe.w) {
        let an = c.shape(beta, *x)[0] / tip_an;
        assert_near!(w / tip_fe, an, 1e-3, "x = {x}: FE vs EB");
    }
}

#[test]
fn patch_mass_and_stiffness_raise_the_fe_mass_and_stiffness() {
    let cfg = BeamConfig::qiu2009();
    let f1 = |opt: FeOptions| FeBeam::new(&cfg, opt).unwrap().modes(1).unwrap()[0].frequency_hz;
    let base = f1(FeOptions::paper(&cfg));
    let mut opt = FeOptions::paper(&cfg);
    opt.patch_mass = true;
    let heavy = f1(opt);
    opt.patch_mass = false;
    opt.patch_stiffness = true;
    let stiff = f1(opt);
    assert!(
        heavy < base,
        "patch mass near the clamp must lower f1 ({heavy} vs {base})"
    );
    assert!(
        stiff > base,
        "patch stiffness must raise f1 ({stiff} vs {base})"
    );
}

/// EI of a layered rectangular section about its own neutral axis, by summing thin strips
/// (an independent route to the transformed section: no parallel-axis algebra).
fn strips_ei(layers: &[(f64, f64, f64, f64)]) -> f64 {
    // (bottom y, top y, width, modulus) per layer; 20 000 strips each: (centre y, EA, height).
    let strips: Vec<(f64, f64, f64)> = layers
        .iter()
        .flat_map(|&(y0, y1, b, e)| {
            let n = 20_000;
            let h = (y1 - y0) / n as f64;
            (0..n).map(move |k| (y0 + (k as f64 + 0.5) * h, e * b * h, h))
        })
        .collect();
    let ea: f64 = strips.iter().map(|s| s.1).sum();
    let y_bar = strips.iter().map(|s| s.0 * s.1).sum::<f64>() / ea;
    // Each strip's own I (b h³/12) is EA·h²/12: kept, the sum is exact for rectangles.
    strips
        .iter()
        .map(|&(y, ea, h)| ea * ((y - y_bar).powi(2) + h * h / 12.0))
        .sum()
}

#[test]
fn the_one_face_sensor_patch_assumption_is_what_its_comment_says() {
    // `BeamConfig::sensor_ei_nm2` takes the one-face patch about the beam's mid-plane. Against
    // the transformed section summed strip by strip (bending about the composite neutral
    // axis), that is 9 % too stiff on the paper beam, as its comment says.
    let cfg = BeamConfig::qiu2009();
    let (b, s) = (&cfg.beam, &cfg.sensor);
    let hb = b.thickness_m;
    let beam = (-hb / 2.0, hb / 2.0, b.width_m, b.youngs_modulus_pa);
    let patch = (
        hb / 2.0,
        hb / 2.0 + s.thickness_m,
        s.width_m,
        s.youngs_modulus_pa,
    );
    let bare = strips_ei(&[beam]);
    let composite = strips_ei(&[beam, patch]);
    let transformed = composite - bare;
    assert_near!(cfg.section().ei_nm2 / bare, 1.0, 1e-6, "the bare section");
    assert_near!(
        cfg.sensor_ei_nm2(),
        1.905,
        0.005,
        "the mid-plane patch term"
    );
    assert_near!(
        transformed,
        1.745,
        0.005,
        "the transformed section's patch term"
    );
    assert_near!(cfg.sensor_ei_nm2() / transformed, 1.09, 0.01);
    assert_near!(bare + cfg.sensor_ei_nm2(), 4.51, 0.01);
    assert_near!(composite, 4.35, 0.01);
}
