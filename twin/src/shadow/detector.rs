//! The detector: windowed χ² tests on the filter bank's NIS, thresholds from a stated
//! false-alarm rate, and what a failed window is classified as.
//!
//! Over each window of N ticks (not overlapping, so windows are independent when the model
//! holds) the two-sensor filter's NIS sums to χ²(2N); an alarm is a sum above the quantile at
//! α = window / (mean time between false alarms) — one per 10 h by default. A failed window is
//! then judged by the generalised observer scheme: each one-sensor filter's sum is χ²(N); when
//! exactly one of them stays under its 10⁻⁹ level the *other* channel is at fault (the filter
//! that does not read it is still consistent). Otherwise the generalised likelihood ratio of a
//! scaled drive (the innovations regressed on what a drive error would give them, χ²(1)) is
//! tried: when it explains the window (what is left under the χ²(2N − 1) quantile, or 80 % of
//! the excess over 2N) it is an actuator fault with that gain ratio; else a model mismatch.
//!
//! A tick without a measurement update (a held sample, a tick the loop missed) is left out of
//! its window, which is judged on the ticks left with their degrees of freedom; a window of
//! which fewer than half had an update is not judged.
//!
//! An alarm is raised when its kind (and channel) first appears — a model mismatch when two
//! windows in a row say so (the first window after a drive fault is a transient the drive test
//! cannot fit yet) — and stays raised (a raised mismatch also covers later lone-channel windows) (and silent) until `clear_windows` windows in a row pass.

use crate::error::TwinError;
use crate::shadow::chi2;
use crate::shadow::messages::{AlarmKind, ShadowAlarm};

/// The one-sensor filters' consistency level (loose: a faulty channel's filter sums to many
/// times its degrees of freedom, a consistent one to about them).
const SINGLE_ALPHA: f64 = 1e-9;

/// The share of a window's excess NIS (over its degrees of freedom) the drive test must
/// explain for an actuator fault, when what is left still passes the threshold (the error the
/// filter carries over from earlier windows is not in the window's regressor).
const DRIVE_SHARE: f64 = 0.8;

/// The detector's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorSpec {
    /// Window length (s).
    pub window_s: f64,
    /// Mean time between false alarms when the model holds (h).
    pub false_alarm_interval_h: f64,
    /// Passing windows in a row that clear a raised alarm.
    pub clear_windows: u32,
}

impl Default for DetectorSpec {
    fn default() -> Self {
        DetectorSpec {
            window_s: 0.25,
            false_alarm_interval_h: 10.0,
            clear_windows: 20,
        }
    }
}

impl DetectorSpec {
    /// Refuse settings that give no test; errors name `shadow`.
    pub fn check(&self) -> Result<(), TwinError> {
        let bad = |m: String| TwinError::Argument {
            name: "shadow",
            message: m,
        };
        if !(self.window_s.is_finite() && self.window_s > 0.0 && self.window_s <= 60.0) {
            return Err(bad(format!(
                "the detector window must be in (0, 60] s, got {}",
                self.window_s
            )));
        }
        let h = self.false_alarm_interval_h;
        if !(h.is_finite() && h * 3600.0 > self.window_s && h <= 1e9) {
            return Err(bad(format!(
                "the false-alarm interval must be longer than a window and at most 1e9 h, got {h} h"
            )));
        }
        Ok(())
    }
}

/// A window is judged when at least this share of its ticks had a measurement update.
const MIN_UPDATED_SHARE: f64 = 0.5;

/// One tick's statistics, from the estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowInput {
    /// Sample time.
    pub t_s: f64,
    /// The loop missed this tick.
    pub missed: bool,
    /// NIS of the two-sensor, accelerometer-only and PZT-only filters.
    pub nis: [f64; 3],
    /// φᵀS⁻¹e: the innovation's projection on a drive error's signature.
    pub glr_num: f64,
    /// φᵀS⁻¹φ.
    pub glr_den: f64,
}

/// The detector's running state and its record.
#[derive(Debug, Clone)]
pub struct Detector {
    spec: DetectorSpec,
    n: u64,
    tick_s: f64,
    /// Alarm threshold on the two-sensor sum, χ²(2N) at α.
    pub threshold: f64,
    /// After the drive's share is removed: χ²(2N − 1) at α.
    residual_threshold: f64,
    /// The one-sensor filters' level, χ²(N) at 10⁻⁹.
    pub single_threshold: f64,
    /// The per-window false-alarm probability α.
    pub alpha: f64,
    k: u64,
    sums: [f64; 3],
    glr: (f64, f64),
    last_mean: f64,
    active: Option<(AlarmKind, Option<&'static str>)>,
    /// The last failed window's class, when it was not raised (a mismatch waits for a second
    /// window: the first after a drive fault is a transient the drive test cannot yet fit).
    pending: Option<(AlarmKind, Option<&'static str>)>,
    passing: u32,
    /// Windows completed.
    pub windows: u64,
    /// Windows over the alarm threshold.
    pub failed_windows: u64,
    /// Windows not judged (fewer than half their ticks had a measurement update).
    pub skipped_windows: u64,
    /// Ticks of the current window without a measurement update.
    excluded: u64,
    /// Sum of every complete window's mean NIS (their mean is 2 when the model holds).
    pub nis_mean_sum: f64,
    /// Windows whose two-sensor sum passed the 1 % quantile (1 % of them when the model holds).
    pub over_1pct: u64,
    one_pct: f64,
}

impl Detector {
    /// A detector for ticks of `tick_s`.
    pub fn new(spec: &DetectorSpec, tick_s: f64) -> Self {
        let n = ((spec.window_s / tick_s).round() as u64).max(1);
        let window_s = n as f64 * tick_s;
        let alpha = (window_s / (spec.false_alarm_interval_h * 3600.0)).clamp(1e-300, 0.5);
        let dof = 2.0 * n as f64;
        Detector {
            spec: *spec,
            n,
            tick_s,
            threshold: chi2::isf(alpha, dof),
            residual_threshold: chi2::isf(alpha, dof - 1.0),
            single_threshold: chi2::isf(SINGLE_ALPHA, n as f64),
            one_pct: chi2::isf(0.01, dof),
            alpha,
            k: 0,
            sums: [0.0; 3],
            glr: (0.0, 0.0),
            last_mean: 0.0,
            active: None,
            pending: None,
            passing: 0,
            windows: 0,
            failed_windows: 0,
            skipped_windows: 0,
            excluded: 0,
            nis_mean_sum: 0.0,
            over_1pct: 0,
        }
    }

    /// The window (s).
    pub fn window_s(&self) -> f64 {
        self.n as f64 * self.tick_s
    }

    /// The last complete window's mean NIS (0 before the first).
    pub fn last_window_mean_nis(&self) -> f64 {
        self.last_mean
    }

    /// The alarm raised now, if any, and a sensor fault's channel.
    pub fn active(&self) -> Option<(AlarmKind, Option<&'static str>)> {
        self.active
    }

    /// Add one tick; at a window's end, the alarm it raises (if new).
    pub fn push(&mut self, w: &WindowInput) -> Option<ShadowAlarm> {
        if w.missed {
            // No measurement update this tick (a held sample, a late tick): its NIS is no
            // innovation. The window is judged on the ticks that had one, with their degrees of
            // freedom (the filter predicts per device period, so nothing after it is the link's).
            self.excluded += 1;
        } else {
            for (s, x) in self.sums.iter_mut().zip(w.nis) {
                *s += if x.is_finite() { x } else { 1e12 };
            }
            self.glr.0 += w.glr_num;
            self.glr.1 += w.glr_den;
        }
        self.k += 1;
        if self.k < self.n {
            return None;
        }
        let sums = std::mem::take(&mut self.sums);
        let (num, den) = std::mem::take(&mut self.glr);
        self.k = 0;
        let valid = self.n - std::mem::take(&mut self.excluded);
        if (valid as f64) < MIN_UPDATED_SHARE * self.n as f64 {
            self.skipped_windows += 1;
            return None;
        }
        let (threshold, residual_threshold, single_threshold, one_pct) = if valid == self.n {
            (
                self.threshold,
                self.residual_threshold,
                self.single_threshold,
                self.one_pct,
            )
        } else {
            let dof = 2.0 * valid as f64;
            (
                chi2::isf(self.alpha, dof),
                chi2::isf(self.alpha, dof - 1.0),
                chi2::isf(SINGLE_ALPHA, valid as f64),
                chi2::isf(0.01, dof),
            )
        };
        self.windows += 1;
        self.last_mean = sums[0] / valid as f64;
        self.nis_mean_sum += self.last_mean;
        self.over_1pct += u64::from(sums[0] > one_pct);
        if sums[0] <= threshold {
            self.pending = None;
            self.passing += 1;
            if self.passing >= self.spec.clear_windows {
                self.active = None;
            }
            return None;
        }
        self.failed_windows += 1;
        self.passing = 0;
        let window_s = self.window_s();
        let single = [sums[1], sums[2]];
        let ok = |s: f64| s <= single_threshold;
        let (kind, channel, gain_ratio, detail) = if ok(single[1]) && !ok(single[0]) {
            (
                AlarmKind::SensorFault,
                Some("accel_v"),
                None,
                format!(
                    "accelerometer: the filter without it stays consistent (PZT-only sum {:.0} \
                     ≤ {:.0}), the one on it alone does not ({:.0})",
                    single[1], single_threshold, single[0]
                ),
            )
        } else if ok(single[0]) && !ok(single[1]) {
            (
                AlarmKind::SensorFault,
                Some("pzt_sensor_v"),
                None,
                format!(
                    "PZT sensor: the filter without it stays consistent (accelerometer-only sum \
                     {:.0} ≤ {:.0}), the one on it alone does not ({:.0})",
                    single[0], single_threshold, single[1]
                ),
            )
        } else {
            let glr = if den > 0.0 { num * num / den } else { 0.0 };
            let delta = if den > 0.0 { num / den } else { 0.0 };
            // The window's excess over its degrees of freedom, and the drive test's share.
            let excess = sums[0] - 2.0 * valid as f64;
            if den > 0.0 && (sums[0] - glr <= residual_threshold || glr >= DRIVE_SHARE * excess) {
                (
                    AlarmKind::ActuatorFault,
                    None,
                    Some(1.0 + delta),
                    format!(
                        "a scaled drive explains the window: gain × {:.2} (GLR {glr:.0} of the \
                         NIS sum {:.0}; what is left {:.0}, its threshold {:.0})",
                        1.0 + delta,
                        sums[0],
                        sums[0] - glr,
                        residual_threshold
                    ),
                )
            } else {
                (
                    AlarmKind::ModelMismatch,
                    None,
                    None,
                    format!(
                        "both sensors part from the model (one-sensor sums {:.0}, {:.0} > {:.0}) \
                         and a scaled drive does not explain it (GLR {glr:.0} of {:.0})",
                        single[0], single[1], single_threshold, sums[0]
                    ),
                )
            }
        };
        let key = (kind, channel);
        // A raised mismatch also explains a window where one sensor alone parts (the other's
        // signal is too weak against its noise to show the moved mode): no sensor alarm then.
        let covered = self
            .active
            .is_some_and(|a| a.0 == AlarmKind::ModelMismatch && kind == AlarmKind::SensorFault);
        if self.active == Some(key) || covered {
            return None;
        }
        let confirmed = self.pending == Some(key);
        self.pending = Some(key);
        if kind == AlarmKind::ModelMismatch && !confirmed {
            return None;
        }
        self.active = Some(key);
        Some(ShadowAlarm {
            t_s: w.t_s,
            kind: kind.name().to_string(),
            channel: channel.map(str::to_string),
            statistic: sums[0],
            threshold,
            single_sensor: single,
            single_threshold,
            gain_ratio,
            window_s,
            mode: None,
            frequency_shift: None,
            detail,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{ChiSquared, Distribution};

    /// Fed χ²(2) draws (what the NIS is when the model holds), the detector's windows fail at
    /// its α and their mean NIS is 2; fed 3× that in the accelerometer alone, it names it.
    #[test]
    fn windows_fail_at_the_stated_rate_and_a_lone_channel_is_named() {
        let spec = DetectorSpec {
            window_s: 0.02,
            false_alarm_interval_h: 1.0 / 3600.0,
            clear_windows: 5,
        };
        // α = 0.02 s / 1 s = 0.02 per window.
        let mut d = Detector::new(&spec, 0.002);
        assert!((d.alpha - 0.02).abs() < 1e-12, "{}", d.alpha);
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let (c2, c1) = (ChiSquared::new(2.0).unwrap(), ChiSquared::new(1.0).unwrap());
        let windows = 20_000;
        for k in 0..windows * 10 {
            d.push(&WindowInput {
                t_s: k as f64 * 0.002,
                missed: false,
                nis: [
                    c2.sample(&mut rng),
                    c1.sample(&mut rng),
                    c1.sample(&mut rng),
                ],
                glr_num: 0.0,
                glr_den: 0.0,
            });
        }
        let rate = d.failed_windows as f64 / d.windows as f64;
        // Binomial: 0.02 ± 3σ with σ = √(0.02·0.98/20000) ≈ 0.001.
        assert!((rate - 0.02).abs() < 0.003, "failure rate {rate}");
        assert!((d.nis_mean_sum / d.windows as f64 - 2.0).abs() < 0.02);
        let mut d = Detector::new(&DetectorSpec::default(), 0.002);
        let mut alarms = Vec::new();
        for k in 0..2000 {
            let a = 4.0 * c1.sample(&mut rng);
            let p = c1.sample(&mut rng);
            if let Some(al) = d.push(&WindowInput {
                t_s: k as f64 * 0.002,
                missed: false,
                nis: [a + p, a, p],
                glr_num: 0.0,
                glr_den: 0.0,
            }) {
                alarms.push(al);
            }
        }
        assert_eq!(alarms.len(), 1, "{alarms:?}");
        assert_eq!(alarms[0].kind, AlarmKind::SensorFault.name());
        assert_eq!(alarms[0].channel.as_deref(), Some("accel_v"));
    }

    /// Ticks without a measurement update (held samples) are left out of their window, which is
    /// judged with the degrees of freedom left: at the stated rate still, whatever their NIS.
    #[test]
    fn ticks_without_an_update_leave_their_window_judged_at_the_stated_rate() {
        let spec = DetectorSpec {
            window_s: 0.02,
            false_alarm_interval_h: 1.0 / 3600.0,
            clear_windows: 5,
        };
        let mut d = Detector::new(&spec, 0.002);
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let (c2, c1) = (ChiSquared::new(2.0).unwrap(), ChiSquared::new(1.0).unwrap());
        let windows = 20_000;
        for k in 0..windows * 10 {
            // Every third tick held: its NIS (here absurd) is no innovation.
            let missed = k % 3 == 1;
            let big = if missed { 1e6 } else { 0.0 };
            d.push(&WindowInput {
                t_s: k as f64 * 0.002,
                missed,
                nis: [
                    big + c2.sample(&mut rng),
                    big + c1.sample(&mut rng),
                    big + c1.sample(&mut rng),
                ],
                glr_num: 0.0,
                glr_den: 0.0,
            });
        }
        assert_eq!(d.skipped_windows, 0);
        let rate = d.failed_windows as f64 / d.windows as f64;
        assert!((rate - 0.02).abs() < 0.003, "failure rate {rate}");
        assert!((d.nis_mean_sum / d.windows as f64 - 2.0).abs() < 0.03);
        // A window mostly held is not judged.
        let mut d = Detector::new(&spec, 0.002);
        for k in 0..100 {
            d.push(&WindowInput {
                t_s: k as f64 * 0.002,
                missed: k % 10 != 0,
                nis: [2.0, 1.0, 1.0],
                glr_num: 0.0,
                glr_den: 0.0,
            });
        }
        assert_eq!((d.windows, d.skipped_windows), (0, 10));
    }
}
