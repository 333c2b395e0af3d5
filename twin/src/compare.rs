//! `beamtwin compare A.mcap B.mcap`: how far two runs are apart — typically the twin (A) against
//! the rig (B), or a run against a reference for regression.
//!
//! 1. Both logs are resampled (linear interpolation) onto their common rate, the lower of the
//!    two. The offset of B against A is the peak of the cross-correlation of the accelerometer
//!    channels over the first `align_window_s` ([`crate::sysid::estimate_delay`], refined below one
//!    sample), or a marker in both (the accelerometer's onset), or given, or none.
//! 2. On the overlap (optionally from `skip_s` into it): NRMSE ‖b − a‖/‖a − ā‖ and the correlation of the accelerometer, the PZT
//!    sensor and the actuator drive (D/A + generator, the amplifier input).
//! 3. Each log is identified on its own ([`crate::log_identify`]: f, ζ, φ per mode, ERA beside
//!    the fit), its settling time (5 % of the first 0.4 s peak) and peak drive taken; the
//!    differences B − A are metrics too.
//! 4. Every metric can carry a `--fail-above METRIC=VALUE` threshold on its magnitude;
//!    [`Comparison::passed`] says whether all held.
//!
//! [`write_report`] draws the pictures (overlaid time series, spectra, Lissajous figures, error
//! over time, H1 when both logs have a drive) and writes one self-contained HTML report (PNGs
//! inlined) and a Markdown summary beside them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use plotters::style::RGBColor;
use serde::{Deserialize, Serialize};

use hw::log::RunLog;

use crate::demo::opt;
use crate::error::TwinError;
use crate::log_identify::{combine, drive_frf, drive_v, identify_log, ModeIdentification};
use crate::metrics::{summarise, SummaryInputs};
use crate::plots::{panels, Line, Panel};
use crate::sysid::{estimate_delay, welch};

/// How B is placed on A's time axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Align {
    /// Cross-correlation of the accelerometer channels.
    CrossCorrelation,
    /// A marker in both records: the first time the accelerometer's magnitude reaches half its
    /// peak (a tap, a release, a drive switched on), interpolated between samples.
    Onset,
    /// No shift.
    None,
    /// A given offset (s): b(t + offset) ≈ a(t).
    Fixed(f64),
}

impl Align {
    /// Parse `xcorr`, `onset`, `none` or a number of seconds.
    pub fn parse(s: &str) -> Result<Self, TwinError> {
        match s {
            "xcorr" => Ok(Align::CrossCorrelation),
            "onset" => Ok(Align::Onset),
            "none" => Ok(Align::None),
            v => v
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .map(Align::Fixed)
                .ok_or_else(|| TwinError::Config {
                    key: "--align".into(),
                    message: format!("`{v}`: xcorr, onset, none or an offset in seconds"),
                }),
        }
    }
}

/// The metrics a threshold can name, with what they measure.
pub const METRICS: &[(&str, &str)] = &[
    ("accel_nrmse", "NRMSE of the accelerometer channel"),
    ("pzt_nrmse", "NRMSE of the PZT-sensor channel"),
    ("drive_nrmse", "NRMSE of the actuator drive"),
    (
        "accel_correlation_deficit",
        "1 − correlation of the accelerometer channels",
    ),
    ("offset_s", "time offset of B against A"),
    ("f1_diff_pct", "f1 of B − A, % of A"),
    ("f2_diff_pct", "f2 of B − A, % of A"),
    ("zeta1_diff_pct", "ζ1 of B − A, % of A"),
    ("zeta2_diff_pct", "ζ2 of B − A, % of A"),
    ("phi1_diff_deg", "φ1 of B − A"),
    ("phi2_diff_deg", "φ2 of B − A"),
    ("settling_diff_s", "settling time of B − A"),
    ("peak_drive_diff_v", "peak drive of B − A"),
];

/// A `--fail-above METRIC=VALUE` threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Threshold {
    /// One of [`METRICS`].
    pub metric: String,
    /// The largest magnitude that passes.
    pub limit: f64,
}

impl Threshold {
    /// Parse `METRIC=VALUE`.
    pub fn parse(spec: &str) -> Result<Self, TwinError> {
        let bad = |m: String| TwinError::Config {
            key: "--fail-above".into(),
            message: m,
        };
        let (m, v) = spec
            .split_once('=')
            .ok_or_else(|| bad(format!("`{spec}`: expected METRIC=VALUE")))?;
        if !METRICS.iter().any(|(n, _)| *n == m) {
            let names: Vec<&str> = METRICS.iter().map(|(n, _)| *n).collect();
            return Err(bad(format!(
                "unknown metric `{m}` (metrics: {})",
                names.join(", ")
            )));
        }
        let limit = v
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| bad(format!("`{m}`: `{v}` is not a limit >= 0")))?;
        Ok(Threshold {
            metric: m.into(),
            limit,
        })
    }
}

/// Comparison settings.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareOptions {
    /// Alignment.
    pub align: Align,
    /// Largest offset the cross-correlation searches (s).
    pub max_offset_s: f64,
    /// Length of the records' beginnings the cross-correlation uses (s).
    pub align_window_s: f64,
    /// Frequency between modes 1 and 2 for identification (Hz).
    pub split_hz: f64,
    /// Channel metrics start this long after the overlap begins (s): e.g. 0.5 s to leave out a
    /// tap's first spike, which depends on the sample rate and the hammer more than on the beam.
    pub skip_s: f64,
    /// Thresholds.
    pub thresholds: Vec<Threshold>,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions {
            align: Align::CrossCorrelation,
            max_offset_s: 5.0,
            align_window_s: 120.0,
            split_hz: 8.0,
            skip_s: 0.0,
            thresholds: Vec::new(),
        }
    }
}

/// One log's own numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogSummary {
    /// Where it came from.
    pub path: String,
    /// Backend recorded in the log (`twin`, `udp://…`, `import:…`).
    pub backend: String,
    /// Control law recorded.
    pub law: String,
    /// Excitation recorded.
    pub excitation: String,
    /// Sample rate.
    pub sample_rate_hz: f64,
    /// Samples in the log.
    pub samples: usize,
    /// Identified modes (empty if identification failed).
    pub modes: Vec<ModeIdentification>,
    /// Why identification failed, if it did.
    pub identification_error: Option<String>,
    /// Settling to 5 % of the first 0.4 s peak, on the overlap.
    pub settling_time_s: Option<f64>,
    /// Largest |drive| (amplifier input) on the overlap.
    pub peak_drive_v: f64,
    /// Largest |actuator voltage| where the log has it.
    pub peak_amp_v: Option<f64>,
    /// RMS of the accelerometer channel on the overlap.
    pub rms_accel_v: f64,
}

impl LogSummary {
    fn mode(&self, i: usize) -> Option<&ModeIdentification> {
        self.modes.iter().find(|m| m.mode == i)
    }
}

/// Agreement of one channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelMetrics {
    /// `accel`, `pzt` or `drive`.
    pub channel: String,
    /// ‖b − a‖/‖a − ā‖ (None when A is constant).
    pub nrmse: Option<f64>,
    /// Pearson correlation (None when either is constant).
    pub correlation: Option<f64>,
    /// RMS of A.
    pub rms_a: f64,
    /// RMS of B.
    pub rms_b: f64,
}

/// How the logs were put on one time axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alignment {
    /// `xcorr`, `none` or `fixed`.
    pub method: String,
    /// b(t + offset) ≈ a(t).
    pub offset_s: f64,
    /// Normalised cross-correlation at the offset (xcorr only).
    pub correlation: Option<f64>,
    /// The common sample rate.
    pub common_rate_hz: f64,
    /// Length of the overlap.
    pub overlap_s: f64,
    /// Channel metrics start this long into the overlap.
    pub skip_s: f64,
}

/// A threshold and its outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThresholdResult {
    /// Metric name.
    pub metric: String,
    /// Limit on its magnitude.
    pub limit: f64,
    /// Its value (None: not available for these logs, which fails the threshold).
    pub value: Option<f64>,
    /// Whether it failed.
    pub exceeded: bool,
}

/// Everything `compare` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Log A.
    pub a: LogSummary,
    /// Log B.
    pub b: LogSummary,
    /// Alignment.
    pub alignment: Alignment,
    /// Per-channel agreement.
    pub channels: Vec<ChannelMetrics>,
    /// Every metric of [`METRICS`] that is available.
    pub metrics: BTreeMap<String, f64>,
    /// Threshold outcomes.
    pub thresholds: Vec<ThresholdResult>,
    /// No threshold exceeded.
    pub passed: bool,
}

/// The two logs on the common grid (for pictures).
#[derive(Debug, Clone, Default)]
pub struct Aligned {
    /// Time on A's axis.
    pub t_s: Vec<f64>,
    /// A: accel, pzt, drive.
    pub a: [Vec<f64>; 3],
    /// B: accel, pzt, drive, shifted by the offset.
    pub b: [Vec<f64>; 3],
    /// Sample period of the grid.
    pub dt_s: f64,
}

/// Read two logs at once, each on its own thread (the JSON decoding dominates on long logs).
pub fn read_pair(a: &Path, b: &Path) -> Result<(RunLog, RunLog), TwinError> {
    let (ra, rb) = std::thread::scope(|s| {
        let ha = s.spawn(|| hw::log::read_log(a));
        let rb = hw::log::read_log(b);
        (ha.join(), rb)
    });
    let ra = ra.map_err(|_| TwinError::Numerical {
        what: "compare",
        message: format!("reading {} panicked", a.display()),
    })?;
    Ok((ra?, rb?))
}

/// A log's channels as uniform series.
struct Series {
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
                message: "--align onset: the accelerometer channel is all zero".into(),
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

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

fn channel_metrics(name: &str, a: &[f64], b: &[f64]) -> ChannelMetrics {
    let n = a.len().min(b.len()) as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut saa, mut sbb, mut sab, mut see) = (0.0, 0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        let (da, db) = (x - ma, y - mb);
        saa += da * da;
        sbb += db * db;
        sab += da * db;
        see += (y - x) * (y - x);
    }
    let tiny = 1e-24 * n;
    ChannelMetrics {
        channel: name.into(),
        nrmse: (saa > tiny).then(|| (see / saa).sqrt()),
        correlation: (saa > tiny && sbb > tiny).then(|| sab / (saa * sbb).sqrt()),
        rms_a: rms(a),
        rms_b: rms(b),
    }
}

fn summary(log: &RunLog, path: &str, split_hz: f64, t: &[f64], ch: &[Vec<f64>; 3]) -> LogSummary {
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
        Ok(m) => (combine(m).modes, None),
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
    let ks = (o.skip_s.max(0.0) / dt).round() as usize;
    if ks + 10 >= n {
        return Err(TwinError::Config {
            key: "--skip-s".into(),
            message: format!(
                "{} s leaves nothing of the {:.3} s overlap",
                o.skip_s,
                t1 - t0
            ),
        });
    }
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
    for i in 1..=2 {
        if let (Some(x), Some(y)) = (la.mode(i), lb.mode(i)) {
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

impl Comparison {
    /// The per-log identification and summary rows: (label, A, B, B − A).
    fn log_rows(&self) -> Vec<[String; 4]> {
        let mut rows = Vec::new();
        let diff = |x: Option<f64>, y: Option<f64>, d: usize| opt(x.zip(y).map(|(x, y)| y - x), d);
        for i in 1..=2 {
            let (x, y) = (self.a.mode(i), self.b.mode(i));
            let f = |m: Option<&ModeIdentification>| m.map(|m| m.frequency_hz);
            let z = |m: Option<&ModeIdentification>| m.and_then(|m| m.best_damping_ratio());
            let p = |m: Option<&ModeIdentification>| m.map(|m| m.phase_lag_deg);
            rows.push([
                format!("f{i} (Hz)"),
                opt(f(x), 4),
                opt(f(y), 4),
                diff(f(x), f(y), 4),
            ]);
            rows.push([
                format!("ζ{i}"),
                opt(z(x), 5),
                opt(z(y), 5),
                diff(z(x), z(y), 5),
            ]);
            rows.push([
                format!("φ{i} (deg)"),
                opt(p(x), 2),
                opt(p(y), 2),
                opt(self.metrics.get(&format!("phi{i}_diff_deg")).copied(), 2),
            ]);
        }
        rows.push([
            "settling (s)".into(),
            opt(self.a.settling_time_s, 2),
            opt(self.b.settling_time_s, 2),
            diff(self.a.settling_time_s, self.b.settling_time_s, 2),
        ]);
        rows.push([
            "peak drive (V)".into(),
            format!("{:.3}", self.a.peak_drive_v),
            format!("{:.3}", self.b.peak_drive_v),
            format!("{:.3}", self.b.peak_drive_v - self.a.peak_drive_v),
        ]);
        rows
    }

    /// The two logs and the alignment, one line each.
    fn header(&self) -> [String; 3] {
        let al = &self.alignment;
        let who = |l: &LogSummary| {
            format!(
                "{} ({}, {}, {}, {:.0} Hz)",
                l.path, l.backend, l.law, l.excitation, l.sample_rate_hz
            )
        };
        let mut align = format!(
            "alignment: {} offset {:+.4} s (B later), correlation {}, common rate {:.0} Hz, overlap {:.2} s",
            al.method,
            al.offset_s,
            opt(al.correlation, 3),
            al.common_rate_hz,
            al.overlap_s
        );
        if al.skip_s > 0.0 {
            align += &format!("; channel metrics from {:.3} s into it", al.skip_s);
        }
        [
            format!("A: {}", who(&self.a)),
            format!("B: {}", who(&self.b)),
            align,
        ]
    }

    /// The three tables (heading row, then rows) every format shows.
    fn tables(&self) -> Vec<Vec<Vec<String>>> {
        let head = |h: &[&str]| h.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let mut channels = vec![head(&["channel", "NRMSE", "correlation", "RMS A", "RMS B"])];
        for c in &self.channels {
            channels.push(vec![
                c.channel.clone(),
                opt(c.nrmse, 4),
                opt(c.correlation, 4),
                format!("{:.4}", c.rms_a),
                format!("{:.4}", c.rms_b),
            ]);
        }
        let mut logs = vec![head(&["", "A", "B", "B − A"])];
        logs.extend(self.log_rows().into_iter().map(Vec::from));
        let mut out = vec![channels, logs];
        if !self.thresholds.is_empty() {
            let mut th = vec![head(&["threshold", "limit", "value", "result"])];
            for t in &self.thresholds {
                th.push(vec![
                    t.metric.clone(),
                    t.limit.to_string(),
                    opt(t.value, 5),
                    if t.exceeded { "EXCEEDED" } else { "ok" }.into(),
                ]);
            }
            out.push(th);
        }
        out
    }

    fn failures(&self) -> Vec<String> {
        [("A", &self.a), ("B", &self.b)]
            .iter()
            .filter_map(|(n, l)| {
                l.identification_error
                    .as_ref()
                    .map(|e| format!("identification of {n} failed: {e}"))
            })
            .collect()
    }

    fn verdict(&self) -> Option<&'static str> {
        (!self.thresholds.is_empty()).then_some(if self.passed { "PASSED" } else { "FAILED" })
    }

    /// A plain-text table for the terminal.
    pub fn table(&self) -> String {
        let mut s = self.header().join("\n") + "\n";
        for t in self.tables() {
            s += "\n";
            for (i, row) in t.iter().enumerate() {
                let cells: Vec<String> = row
                    .iter()
                    .enumerate()
                    .map(|(j, c)| {
                        if j == 0 {
                            format!("{c:<26}")
                        } else {
                            format!("{c:>12}")
                        }
                    })
                    .collect();
                s += cells.join(" ").trim_end();
                s += "\n";
                if i == 0 {
                    s += &"-".repeat(26 + 13 * (row.len() - 1));
                    s += "\n";
                }
            }
        }
        for f in self.failures() {
            s += &format!("{f}\n");
        }
        if let Some(v) = self.verdict() {
            s += &format!("{v}\n");
        }
        s
    }

    /// The Markdown summary (pictures linked by file name).
    pub fn markdown(&self, pictures: &[(String, String)]) -> String {
        let mut s = String::from("# beamtwin compare\n\n");
        for h in self.header() {
            s += &format!("- {h}\n");
        }
        if let Some(v) = self.verdict() {
            s += &format!("- thresholds: **{v}**\n");
        }
        for f in self.failures() {
            s += &format!("- {f}\n");
        }
        for t in self.tables() {
            s += "\n";
            for (i, row) in t.iter().enumerate() {
                s += &format!("| {} |\n", row.join(" | "));
                if i == 0 {
                    s += &format!("|---|{}\n", "---:|".repeat(row.len() - 1));
                }
            }
        }
        s += "\n";
        for (file, caption) in pictures {
            s += &format!("![{caption}]({file})\n\n");
        }
        s
    }

    /// The self-contained HTML report: `pictures` are (PNG bytes, caption).
    pub fn html(&self, pictures: &[(Vec<u8>, String)]) -> String {
        let esc = |t: &str| {
            t.replace('&', "&amp;")
                .replace('<', "&lt;")
                .replace('>', "&gt;")
        };
        let mut s = String::from(
            "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>beamtwin compare</title>\
             <style>body{font-family:sans-serif;max-width:1250px;margin:auto}\
             table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}\
             td:first-child,th:first-child{text-align:left}.fail{color:#b00;font-weight:bold}.ok{color:#070}\
             img{max-width:100%}</style></head><body>\n<h1>beamtwin compare</h1>\n<p>",
        );
        let lines: Vec<String> = self
            .header()
            .iter()
            .chain(&self.failures())
            .map(|h| esc(h))
            .collect();
        s += &lines.join("<br>");
        s += "</p>\n";
        for t in self.tables() {
            s += "<table>\n";
            for (i, row) in t.iter().enumerate() {
                let tag = if i == 0 { "th" } else { "td" };
                s += "<tr>";
                for c in row {
                    let class = match c.as_str() {
                        "EXCEEDED" => " class=\"fail\"",
                        "ok" => " class=\"ok\"",
                        _ => "",
                    };
                    s += &format!("<{tag}{class}>{}</{tag}>", esc(c));
                }
                s += "</tr>\n";
            }
            s += "</table>\n";
        }
        if let Some(v) = self.verdict() {
            s += &format!(
                "<p class=\"{}\">{v}</p>\n",
                if self.passed { "ok" } else { "fail" }
            );
        }
        for (png, caption) in pictures {
            s += &format!(
                "<figure><img alt=\"{0}\" src=\"data:image/png;base64,{1}\"><figcaption>{0}</figcaption></figure>\n",
                esc(caption),
                base64::engine::general_purpose::STANDARD.encode(png)
            );
        }
        s += "</body></html>\n";
        s
    }
}

/// Files written by [`write_report`].
#[derive(Debug, Clone, PartialEq)]
pub struct ReportFiles {
    /// The self-contained HTML report.
    pub html: PathBuf,
    /// The Markdown summary.
    pub markdown: PathBuf,
    /// `comparison.json`.
    pub json: PathBuf,
    /// The PNG pictures.
    pub pictures: Vec<PathBuf>,
}

const BLUE_A: RGBColor = RGBColor(30, 90, 200);
const RED_B: RGBColor = RGBColor(210, 50, 40);

/// Draw the pictures and write `report.html`, `report.md` and `comparison.json` into `dir`.
pub fn write_report(
    dir: &Path,
    cmp: &Comparison,
    al: &Aligned,
    a: &RunLog,
    b: &RunLog,
) -> Result<ReportFiles, TwinError> {
    let io = |p: &Path, e: std::io::Error| TwinError::Io {
        path: p.display().to_string(),
        source: e,
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let names = ["accelerometer (V)", "PZT sensor (V)", "drive (V)"];
    let mut pics: Vec<(PathBuf, String)> = Vec::new();

    let p = dir.join("time.png");
    let time_panels: Vec<Panel> = (0..3)
        .map(|c| Panel {
            x_label: "time on A's axis (s)".into(),
            y_label: names[c].into(),
            lines: vec![
                Line::new("A", &al.t_s, &al.a[c], BLUE_A),
                Line::new("B", &al.t_s, &al.b[c], RED_B),
            ],
            log_y: false,
            square: false,
        })
        .collect();
    panels(
        &p,
        "time series, B aligned on A",
        (1400, 1000),
        1,
        &time_panels,
    )?;
    pics.push((p, "Overlaid time series (B shifted by the offset)".into()));

    let p = dir.join("spectra.png");
    let seg = ((4.0 / al.dt_s) as usize).next_power_of_two();
    let spec = |y: &[f64]| -> Result<(Vec<f64>, Vec<f64>), TwinError> {
        let w = welch(y, y, al.dt_s, seg)?;
        let keep = w.frequency_hz.iter().take_while(|f| **f <= 50.0).count();
        Ok((
            w.frequency_hz[..keep].to_vec(),
            w.gxx[..keep].iter().map(|g| g.sqrt()).collect(),
        ))
    };
    let spec_panels: Vec<Panel> = (0..2)
        .map(|c| -> Result<Panel, TwinError> {
            let (fa, sa) = spec(&al.a[c])?;
            let (fb, sb) = spec(&al.b[c])?;
            Ok(Panel {
                x_label: "frequency (Hz)".into(),
                y_label: format!("{} ASD (V/√Hz)", &names[c][..names[c].len() - 4]),
                lines: vec![
                    Line::new("A", &fa, &sa, BLUE_A),
                    Line::new("B", &fb, &sb, RED_B),
                ],
                log_y: true,
                square: false,
            })
        })
        .collect::<Result<_, _>>()?;
    panels(
        &p,
        "spectra (Welch, Hann, 4 s segments)",
        (1400, 900),
        1,
        &spec_panels,
    )?;
    pics.push((p, "Amplitude spectral densities".into()));

    let p = dir.join("lissajous.png");
    let nl = al.t_s.len().min((4.0 / al.dt_s) as usize);
    let liss = |name: &str, ch: &[Vec<f64>; 3], colour| Panel {
        x_label: "PZT sensor (V)".into(),
        y_label: "accelerometer (V)".into(),
        lines: vec![Line {
            label: name.into(),
            points: ch[1][..nl]
                .iter()
                .zip(&ch[0][..nl])
                .map(|(x, y)| (*x, *y))
                .collect(),
            colour,
        }],
        log_y: false,
        square: true,
    };
    panels(
        &p,
        "Lissajous figures, first 4 s of the overlap",
        (1400, 720),
        2,
        &[liss("A", &al.a, BLUE_A), liss("B", &al.b, RED_B)],
    )?;
    pics.push((p, "PZT sensor against accelerometer (Figs. 10, 12)".into()));

    let p = dir.join("error.png");
    let err: Vec<f64> = al.b[0].iter().zip(&al.a[0]).map(|(y, x)| y - x).collect();
    let w = ((1.0 / al.dt_s) as usize).max(1);
    let (mut acc, mut run) = (0.0, Vec::with_capacity(err.len()));
    for (k, e) in err.iter().enumerate() {
        acc += e * e;
        if k >= w {
            acc -= err[k - w] * err[k - w];
        }
        run.push((acc.max(0.0) / (k + 1).min(w) as f64).sqrt());
    }
    panels(
        &p,
        "accelerometer error B − A",
        (1400, 800),
        1,
        &[
            Panel {
                x_label: "time on A's axis (s)".into(),
                y_label: "B − A (V)".into(),
                lines: vec![Line::new("B − A", &al.t_s, &err, RED_B)],
                log_y: false,
                square: false,
            },
            Panel {
                x_label: "time on A's axis (s)".into(),
                y_label: "RMS over 1 s (V)".into(),
                lines: vec![Line::new("running RMS", &al.t_s, &run, RGBColor(0, 0, 0))],
                log_y: false,
                square: false,
            },
        ],
    )?;
    pics.push((p, "Error over time".into()));

    if let (Some(fa), Some(fb)) = (drive_frf(a), drive_frf(b)) {
        let p = dir.join("frf.png");
        let cut = |f: &crate::sysid::Frf| f.frequency_hz.iter().take_while(|x| **x <= 50.0).count();
        let (ka, kb) = (cut(&fa), cut(&fb));
        let mag = |f: &crate::sysid::Frf, k: usize| -> Vec<f64> {
            f.h[..k].iter().map(|h| h.norm()).collect()
        };
        let ph = |f: &crate::sysid::Frf, k: usize| -> Vec<f64> {
            f.h[..k].iter().map(|h| h.arg().to_degrees()).collect()
        };
        panels(
            &p,
            "H1: drive → accelerometer",
            (1400, 900),
            1,
            &[
                Panel {
                    x_label: "frequency (Hz)".into(),
                    y_label: "|H1| (V/V)".into(),
                    lines: vec![
                        Line::new("A", &fa.frequency_hz[..ka], &mag(&fa, ka), BLUE_A),
                        Line::new("B", &fb.frequency_hz[..kb], &mag(&fb, kb), RED_B),
                    ],
                    log_y: true,
                    square: false,
                },
                Panel {
                    x_label: "frequency (Hz)".into(),
                    y_label: "phase (deg)".into(),
                    lines: vec![
                        Line::new("A", &fa.frequency_hz[..ka], &ph(&fa, ka), BLUE_A),
                        Line::new("B", &fb.frequency_hz[..kb], &ph(&fb, kb), RED_B),
                    ],
                    log_y: false,
                    square: false,
                },
            ],
        )?;
        pics.push((p, "Frequency response H1 from the actuator drive".into()));
    }

    let mut inlined = Vec::new();
    for (p, c) in &pics {
        inlined.push((std::fs::read(p).map_err(|e| io(p, e))?, c.clone()));
    }
    let html = dir.join("report.html");
    std::fs::write(&html, cmp.html(&inlined)).map_err(|e| io(&html, e))?;
    let md = dir.join("report.md");
    let linked: Vec<(String, String)> = pics
        .iter()
        .map(|(p, c)| {
            (
                p.file_name()
                    .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
                c.clone(),
            )
        })
        .collect();
    std::fs::write(&md, cmp.markdown(&linked)).map_err(|e| io(&md, e))?;
    let json = dir.join("comparison.json");
    let text =
        serde_json::to_string_pretty(cmp).map_err(|e| TwinError::Serialize(e.to_string()))?;
    std::fs::write(&json, text).map_err(|e| io(&json, e))?;
    Ok(ReportFiles {
        html,
        markdown: md,
        json,
        pictures: pics.into_iter().map(|(p, _)| p).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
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
}
