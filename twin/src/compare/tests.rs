//! Tests of the comparison on closed-form and synthetic logs.

use hw::log::RunLog;

use super::align::compare_logs;
use super::options::{Align, CompareOptions, Threshold};
use hw::log::{DaqCommand, DaqSample, RunMeta};

fn log(dt: f64, n: usize, delay_s: f64, f1: f64) -> RunLog {
    let tau = 2.0 * std::f64::consts::PI;
    let mut l = RunLog {
        meta: Some(RunMeta {
            beamtwin_version: "t".into(),
            backend: "synthetic".into(),
            law: "open-loop".into(),
            excitation: "tap:0.01".into(),
            sample_period_s: dt,
            seed: 0,
            rig_toml: String::new(),
            controller_toml: String::new(),
        }),
        ..RunLog::default()
    };
    for k in 0..n {
        let t = k as f64 * dt - delay_s;
        let y = if t < 0.0 {
            0.0
        } else {
            5.0 * (-0.08 * t).exp() * (tau * f1 * t).sin()
                + 2.0 * (-0.5 * t).exp() * (tau * 16.41 * t).sin()
        };
        l.samples.push(DaqSample {
            t_s: k as f64 * dt,
            accel_v: y,
            pzt_sensor_v: 0.8 * y,
            tip_accel_mps2: None,
            tip_deflection_m: None,
            dac_held_v: None,
            device_seq: None,
        });
        l.commands.push(DaqCommand {
            t_s: k as f64 * dt,
            dac_v: 0.0,
            amp_v: None,
            generator_v: None,
        });
    }
    l
}

#[test]
fn a_log_against_itself_delayed_and_at_twice_the_rate_aligns_and_agrees() {
    let a = log(0.002, 10_000, 0.0, 2.5);
    let b = log(0.001, 20_000, 0.037, 2.5);
    let (c, al) = compare_logs(&a, "a", &b, "b", &CompareOptions::default()).unwrap();
    assert!(
        (c.alignment.offset_s - 0.037).abs() < 0.001,
        "{:?}",
        c.alignment
    );
    assert_eq!(c.alignment.common_rate_hz.round(), 500.0);
    let acc = &c.channels[0];
    assert!(acc.nrmse.unwrap() < 0.02, "{acc:?}");
    assert!(acc.correlation.unwrap() > 0.999);
    assert!(c.channels[2].nrmse.is_none(), "a zero drive has no NRMSE");
    assert!(c.metrics["f1_diff_pct"].abs() < 0.05, "{:?}", c.metrics);
    assert_eq!(al.a[0].len(), al.t_s.len());
    // The onset marker finds the same offset.
    let o = CompareOptions {
        align: Align::parse("onset").unwrap(),
        ..CompareOptions::default()
    };
    let (c, _) = compare_logs(&a, "a", &b, "b", &o).unwrap();
    assert!(
        (c.alignment.offset_s - 0.037).abs() < 0.002,
        "{:?}",
        c.alignment
    );
    assert_eq!(c.alignment.method, "onset");
}

#[test]
fn a_frequency_shift_shows_in_the_metrics_and_fails_its_threshold() {
    let a = log(0.002, 10_000, 0.0, 2.5);
    let b = log(0.002, 10_000, 0.0, 2.55);
    let o = CompareOptions {
        thresholds: vec![
            Threshold::parse("f1_diff_pct=1").unwrap(),
            Threshold::parse("accel_nrmse=0.1").unwrap(),
            Threshold::parse("offset_s=0.01").unwrap(),
        ],
        ..CompareOptions::default()
    };
    let (c, _) = compare_logs(&a, "a", &b, "b", &o).unwrap();
    assert!(
        (c.metrics["f1_diff_pct"] - 2.0).abs() < 0.05,
        "{:?}",
        c.metrics
    );
    assert!(c.thresholds[0].exceeded && c.thresholds[1].exceeded);
    assert!(!c.passed);
    assert!(c.table().contains("EXCEEDED"));
    assert!(Threshold::parse("nrmse=1")
        .unwrap_err()
        .to_string()
        .contains("unknown metric `nrmse`"));
    assert!(Threshold::parse("accel_nrmse=-1").is_err());
}
