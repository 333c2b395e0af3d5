//! The comparison itself: both logs on one time base, the offset, the channel metrics and each
//! log's identification.

use std::collections::BTreeMap;
use std::path::Path;

use hw::log::RunLog;

use super::options::{Align, CompareOptions};
use super::result::{Aligned, Alignment, ChannelMetrics, Comparison, LogSummary, ThresholdResult};
use crate::error::TwinError;
use crate::ident::from_log::{combine, drive_v, identify_log};
use crate::ident::sysid::estimate_delay;
use crate::runs::metrics::{summarise, SummaryInputs};

/// Read two logs at once, each on its own thread (the JSON decoding dominates on long logs). A
/// truncated log gives its readable prefix and a warning (see [`hw::log::read_log_recovering`]).
pub fn read_pair(a: &Path, b: &Path) -> Result<(RunLog, RunLog, Vec<String>), TwinError> {
    let (ra, rb) = std::thread::scope(|s| {
        let ha = s.spawn(|| hw::log::read_log_recovering(a));
        let rb = hw::log::read_log_recovering(b);
        (ha.join(), rb)
    });
    let ra = ra.map_err(|_| TwinError::Numerical {
        what: "compare",
        message: format!("reading {} panicked", a.display()),
    })?;
    let ((la, wa), (lb, wb)) = (ra?, rb?);
    Ok((la, lb, wa.into_iter().chain(wb).collect()))
}

/// A log's channels as uniform series.
pub(super) struct Series {
    dt: f64,
    ch: [Vec<f64>; 3],
}

impl Series {
    fn of(log: &RunLog, name: &str) -> Result<Self, TwinError> {
        let dt = log
            .sample_period_s()
            .filter(|d| d.is_finite() && *d > 0.0)
            .ok_or_else(|| TwinError::Numerical {
                what: "compare",
                message: format!("{name}: fewer than two samples"),
            })?;
        if log.samples.len() < 16 {
            return Err(TwinError::Numerical {
                what: "compare",
                message: format!("{name}: {} samples; need at least 16", log.samples.len()),
            });
        }
        let accel = log.samples.iter().map(|s| s.accel_v).collect();
        let pzt = log.samples.iter().map(|s| s.pzt_sensor_v).collect();
        let mut drive = drive_v(log);
        drive.resize(log.samples.len(), 0.0);
        Ok(Series {
            dt,
            ch: [accel, pzt, drive],
        })
    }

    /// The first time |accel| reaches half its peak, interpolated.
    fn onset_s(&self) -> Result<f64, TwinError> {
        let y = &self.ch[0];
        let half = 0.5 * y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let k = y
            .iter()
            .position(|v| v.abs() >= half && half > 0.0)
            .ok_or_else(|| TwinError::Numerical {
                what: "compare",
                message: "align onset: the accelerometer channel is all zero".into(),
            })?;
        if k == 0 {
            return Ok(0.0);
        }
        let (a, b) = (y[k - 1].abs(), y[k].abs());
        let f = if b > a { (half - a) / (b - a) } else { 1.0 };
        Ok((k as f64 - 1.0 + f) * self.dt)
    }

    fn duration(&self) -> f64 {
        (self.ch[0].len() - 1) as f64 * self.dt
    }

    /// Channel `c` at time `t` (linear interpolation; `t` inside the record).
    fn at(&self, c: usize, t: f64) -> f64 {
        let y = &self.ch[c];
        let x = (t / self.dt).max(0.0);
        let i = (x.floor() as usize).min(y.len() - 1);
        let f = x - i as f64;
        if i + 1 < y.len() {
            y[i] + f * (y[i + 1] - y[i])
        } else {
            y[i]
        }
    }

    /// Channel `c` resampled at `dt` from `t0` for `n` samples.
    fn grid(&self, c: usize, t0: f64, dt: f64, n: usize) -> Vec<f64> {
        if (dt - self.dt).abs() < 1e-12 * dt && (t0 / dt - (t0 / dt).round()).abs() < 1e-9 {
            let k0 = (t0 / dt).round() as usize;
            return self.ch[c][k0..k0 + n].to_vec();
        }
        (0..n).map(|k| self.at(c, t0 + k as f64 * dt)).collect()
    }
}

/// The largest |value| (1 when there is none or it is not finite): sums of squares are taken
/// over values divided by it, so 1e300 V data do not overflow to ∞ (#24 item 14).
fn scale_of<'a>(v: impl IntoIterator<Item = &'a f64>) -> f64 {
    let m = v.into_iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if m.is_finite() && m > 0.0 {
        m
    } else {
        1.0
    }
}

pub(super) fn rms(v: &[f64]) -> f64 {
    let s = scale_of(v);
    s * (v.iter().map(|x| (x / s) * (x / s)).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

pub(super) fn channel_metrics(name: &str, a: &[f64], b: &[f64]) -> ChannelMetrics {
    let n = a.len().min(b.len()) as f64;
    // NRMSE and correlation do not change with a common scale; the sums are taken scaled.
    let s = scale_of(a.iter().chain(b));
    let (a_raw, b_raw) = (a, b);
    let a: Vec<f64> = a_raw.iter().map(|x| x / s).collect();
    let b: Vec<f64> = b_raw.iter().map(|x| x / s).collect();
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut saa, mut sbb, mut sab, mut see) = (0.0, 0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(&b) {
        let (da, db) = (x - ma, y - mb);
        saa += da * da;
        sbb += db * db;
        sab += da * db;
        see += (y - x) * (y - x);
    }
    // "Constant" relative to the unscaled threshold (1e-24 V² per sample).
    let tiny = 1e-24 * n / (s * s);
    ChannelMetrics {
        channel: name.into(),
        nrmse: (saa > tiny).then(|| (see / saa).sqrt()),
        correlation: (saa > tiny && sbb > tiny).then(|| sab / (saa * sbb).sqrt()),
        rms_a: rms(a_raw),
        rms_b: rms(b_raw),
    }
}

pub(super) fn summary(
    log: &RunLog,
    path: &str,
    split_hz: f64,
    t: &[f64],
    ch: &[Vec<f64>; 3],
) -> LogSummary {
    let meta = log.meta.clone().unwrap_or_else(|| hw::log::RunMeta {
        beamtwin_version: String::new(),
        backend: "unknown".into(),
        law: "unknown".into(),
        excitation: "unknown".into(),
        sample_period_s: log.sample_period_s().unwrap_or(0.0),
        seed: 0,
        rig_toml: String::new(),
        controller_toml: String::new(),
    });
    let (modes, identification_error) = match identify_log(log, split_hz) {
        Ok(m) => (combine(m.modes).modes, None),
        Err(e) => (Vec::new(), Some(e.to_string())),
    };
    let s = summarise(
        &meta.law,
        &meta.excitation,
        &SummaryInputs {
            t_s: t,
            accel_v: &ch[0],
            dac_v: &ch[2],
            amp_v: None,
            tip_accel_mps2: None,
            tip_deflection_m: None,
            window_s: 0.4,
            dac_full_scale_v: f64::INFINITY,
            adc_full_scale_v: f64::INFINITY,
        },
    );
    let peak_amp_v = log
        .commands
        .iter()
        .filter_map(|c| c.amp_v)
        .map(f64::abs)
        .reduce(f64::max);
    LogSummary {
        path: path.into(),
        backend: meta.backend,
        law: meta.law,
        excitation: meta.excitation,
        sample_rate_hz: 1.0 / meta.sample_period_s,
        samples: log.samples.len(),
        modes,
        identification_error,
        settling_time_s: s.settling_time_s,
        peak_drive_v: s.peak_dac_v,
        peak_amp_v,
        rms_accel_v: s.rms_accel_v,
    }
}

/// Compare log `b` against log `a` (names are for the report).
pub fn compare_logs(
    a: &RunLog,
    a_name: &str,
    b: &RunLog,
    b_name: &str,
    o: &CompareOptions,
) -> Result<(Comparison, Aligned), TwinError> {
    let sa = Series::of(a, a_name)?;
    let sb = Series::of(b, b_name)?;
    let dt = sa.dt.max(sb.dt);
    // Alignment on the records' beginnings at the common rate.
    let (method, offset_s, correlation) = match o.align {
        Align::None => ("none", 0.0, None),
        Align::Fixed(x) => ("fixed", x, None),
        Align::Onset => ("onset", sb.onset_s()? - sa.onset_s()?, None),
        Align::CrossCorrelation => {
            let win = |s: &Series| {
                let n = ((s.duration().min(o.align_window_s)) / dt).floor() as usize + 1;
                s.grid(0, 0.0, dt, n)
            };
            let d = estimate_delay(&win(&sa), &win(&sb), dt, o.max_offset_s)?;
            ("xcorr", d.offset_s, Some(d.correlation))
        }
    };
    // Overlap on A's axis: t ∈ [t0, t1] with t + offset inside B.
    let t0 = (-offset_s).max(0.0);
    let t1 = sa.duration().min(sb.duration() - offset_s);
    if t1 - t0 < 10.0 * dt {
        return Err(TwinError::Numerical {
            what: "compare",
            message: format!(
                "the logs overlap by {:.3} s after an offset of {offset_s:.4} s",
                (t1 - t0).max(0.0)
            ),
        });
    }
    let n = ((t1 - t0) / dt).floor() as usize + 1;
    let t: Vec<f64> = (0..n).map(|k| t0 + k as f64 * dt).collect();
    let ga: [Vec<f64>; 3] = std::array::from_fn(|c| sa.grid(c, t0, dt, n));
    let gb: [Vec<f64>; 3] = std::array::from_fn(|c| sb.grid(c, t0 + offset_s, dt, n));
    // Compared in floating point: a huge skip must not wrap an index (#24 item 8).
    let ks_f = (o.skip_s.max(0.0) / dt).round();
    if ks_f + 10.0 >= n as f64 || ks_f.is_nan() {
        return Err(TwinError::Argument {
            name: "skip_s",
            message: format!(
                "{} s leaves nothing of the {:.3} s overlap",
                o.skip_s,
                t1 - t0
            ),
        });
    }
    let ks = ks_f as usize;
    let channels: Vec<ChannelMetrics> = ["accel", "pzt", "drive"]
        .iter()
        .enumerate()
        .map(|(c, name)| channel_metrics(name, &ga[c][ks..], &gb[c][ks..]))
        .collect();
    // Each log's identification is independent: one on its own thread.
    let (la, lb) = std::thread::scope(|sc| {
        let ha = sc.spawn(|| summary(a, a_name, o.split_hz, &t, &ga));
        let lb = summary(b, b_name, o.split_hz, &t, &gb);
        (ha.join(), lb)
    });
    let la = la.map_err(|_| TwinError::Numerical {
        what: "compare",
        message: format!("identifying {a_name} panicked"),
    })?;

    let mut metrics = BTreeMap::new();
    for ch in &channels {
        if let Some(v) = ch.nrmse {
            metrics.insert(format!("{}_nrmse", ch.channel), v);
        }
    }
    if let Some(r) = channels[0].correlation {
        metrics.insert("accel_correlation_deficit".into(), 1.0 - r);
    }
    metrics.insert("offset_s".into(), offset_s);
    let modes = la.modes.len().max(lb.modes.len());
    for i in 1..=modes {
        if let (Some(x), Some(y)) = (la.mode(i), lb.mode(i)) {
            metrics.insert(
                format!("mac{i}_deficit"),
                1.0 - crate::ident::subspace::mac(&x.shape(), &y.shape()),
            );
            metrics.insert(
                format!("f{i}_diff_pct"),
                100.0 * (y.frequency_hz - x.frequency_hz) / x.frequency_hz,
            );
            if let (Some(zx), Some(zy)) = (x.best_damping_ratio(), y.best_damping_ratio()) {
                metrics.insert(format!("zeta{i}_diff_pct"), 100.0 * (zy - zx) / zx);
            }
            // Lags differ by less than half a turn.
            let d = (y.phase_lag_deg - x.phase_lag_deg + 180.0).rem_euclid(360.0) - 180.0;
            metrics.insert(format!("phi{i}_diff_deg"), d);
        }
    }
    if let (Some(x), Some(y)) = (la.settling_time_s, lb.settling_time_s) {
        metrics.insert("settling_diff_s".into(), y - x);
    }
    metrics.insert(
        "peak_drive_diff_v".into(),
        lb.peak_drive_v - la.peak_drive_v,
    );

    let thresholds: Vec<ThresholdResult> = o
        .thresholds
        .iter()
        .map(|th| {
            let value = metrics.get(&th.metric).copied();
            ThresholdResult {
                metric: th.metric.clone(),
                limit: th.limit,
                value,
                exceeded: value.is_none_or(|v| v.abs() > th.limit),
            }
        })
        .collect();
    let passed = thresholds.iter().all(|t| !t.exceeded);
    let cmp = Comparison {
        a: la,
        b: lb,
        alignment: Alignment {
            method: method.into(),
            offset_s,
            correlation,
            common_rate_hz: 1.0 / dt,
            overlap_s: t1 - t0,
            skip_s: ks as f64 * dt,
        },
        channels,
        metrics,
        thresholds,
        passed,
    };
    Ok((
        cmp,
        Aligned {
            t_s: t,
            a: ga,
            b: gb,
            dt_s: dt,
        },
    ))
}
