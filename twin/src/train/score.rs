//! Judging a session: the objective's conditions, the score and the score card.

use serde::{Deserialize, Serialize};

use super::*;
use crate::ident::fit::spectral_peak;
use crate::runs::metrics::chattering_index;

/// The score card at the end of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScoreCard {
    /// Scenario name.
    pub scenario: String,
    /// Whether every condition held.
    pub objective_met: bool,
    /// One line per condition: what was measured against what, and why it failed.
    pub findings: Vec<String>,
    /// When the objective was first met for good (s), if it was.
    pub time_to_objective_s: Option<f64>,
    /// Largest |actuator voltage|.
    pub peak_actuator_v: f64,
    /// RMS actuator voltage.
    pub rms_actuator_v: f64,
    /// Accelerometer RMS over the judged window.
    pub final_accel_rms_v: f64,
    /// Hints asked for.
    pub hints_used: usize,
    /// Actions taken (accepted).
    pub actions: Vec<(f64, String)>,
    /// Score 0–100.
    pub score: f64,
    /// Ticks that ran late against the wall clock (paced sessions; 0 headless).
    pub late_ticks: u64,
    /// Ticks run.
    pub ticks: u64,
}

impl ScoreCard {
    /// A plain-text card.
    pub fn text(&self) -> String {
        let mut s = format!(
            "scenario: {}\nobjective: {}\nscore: {:.0} / 100\n",
            self.scenario,
            if self.objective_met { "MET" } else { "NOT MET" },
            self.score
        );
        for f in &self.findings {
            s += &format!("  - {f}\n");
        }
        s += &format!(
            "time to objective: {}\npeak actuator voltage: {:.1} V (RMS {:.1} V)\naccelerometer RMS at the end: {:.4} V\nhints used: {}\nactions: {}\npacing: {} late ticks of {}\n",
            self.time_to_objective_s
                .map_or("-".into(), |t| format!("{t:.2} s")),
            self.peak_actuator_v,
            self.rms_actuator_v,
            self.final_accel_rms_v,
            self.hints_used,
            self.actions
                .iter()
                .map(|(t, a)| format!("{t:.2} s {a}"))
                .collect::<Vec<_>>()
                .join("; "),
            self.late_ticks,
            self.ticks
        );
        s
    }
}

impl Session {
    fn window(&self, end_s: f64) -> std::ops::Range<usize> {
        let o = &self.scenario.objective;
        let n = self.history.t_s.len();
        let e = ((end_s / self.tick_s).round() as usize).min(n);
        let w = (o.window_s / self.tick_s).round() as usize;
        e.saturating_sub(w)..e
    }

    fn accel_rms(&self, r: std::ops::Range<usize>) -> f64 {
        let y = &self.history.accel_v[r];
        (y.iter().map(|v| v * v).sum::<f64>() / y.len().max(1) as f64).sqrt()
    }

    /// The mode a residual vibration sits in, by its dominant frequency.
    fn residual_mode(&self, r: std::ops::Range<usize>) -> String {
        let y = &self.history.accel_v[r];
        match spectral_peak(y, self.tick_s, 0.5, 0.45 / self.tick_s) {
            Ok(p) => {
                let f = p.frequency_hz;
                let near = (0..2)
                    .min_by(|&a, &b| {
                        (f / self.true_f_hz[a])
                            .ln()
                            .abs()
                            .total_cmp(&(f / self.true_f_hz[b]).ln().abs())
                    })
                    .unwrap_or(0);
                if (f / self.true_f_hz[near] - 1.0).abs() < 0.1 {
                    format!("dominant at {f:.2} Hz (mode {})", near + 1)
                } else {
                    format!("dominant at {f:.2} Hz")
                }
            }
            Err(_) => String::new(),
        }
    }

    /// Judge the session as it stands (the objective's window ends at min(now, by_s)).
    pub fn judge(&self) -> ScoreCard {
        let o = &self.scenario.objective;
        let now = self.time_s();
        let end = now.min(o.by_s);
        let judged = now >= o.by_s - 1e-9;
        // Whether every condition holds as things stand; the verdict is this at `by_s`.
        let mut met = true;
        let mut findings = Vec::new();
        let mut t_obj: Option<f64> = None;
        let h = &self.history;
        let peak = h.amp_v.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let rms_amp =
            (h.amp_v.iter().map(|v| v * v).sum::<f64>() / h.amp_v.len().max(1) as f64).sqrt();
        let win = self.window(end);
        let final_rms = self.accel_rms(win.clone());
        // A window that is not full yet holds nothing.
        let full = win.len() + 1 >= (o.window_s / self.tick_s).round() as usize;
        if let Some(lim) = o.accel_rms_below_v {
            let ok = full && final_rms < lim;
            met &= ok;
            let mut f = format!(
                "accelerometer RMS over {:.1}–{:.1} s: {final_rms:.4} V (< {lim} V needed)",
                win.start as f64 * self.tick_s,
                win.end as f64 * self.tick_s
            );
            if !ok && judged {
                let m = self.residual_mode(win.clone());
                f = format!("tip still vibrating: {f}, {m}");
            }
            findings.push(f);
            // The first window end from which the RMS stayed below the limit.
            let step = (0.1 / self.tick_s).round().max(1.0) as usize;
            let mut first = None;
            let mut k = win.end;
            while k >= (o.window_s / self.tick_s) as usize && k > 0 {
                let t = k as f64 * self.tick_s;
                if self.accel_rms(self.window(t)) < lim {
                    first = Some(t);
                } else {
                    break;
                }
                k = k.saturating_sub(step);
            }
            if ok {
                t_obj = first;
            }
        }
        if let Some(lim) = o.chattering_below {
            let n = h.dac_v.len();
            let e = win.end.min(n);
            let s = e.saturating_sub(2 * win.len());
            let idx = chattering_index(&h.dac_v[s..e], self.dac_limit_v);
            let ok = full && idx < lim;
            met &= ok;
            findings.push(if ok || !judged {
                format!("chattering index {idx:.4} (< {lim} needed)")
            } else {
                format!(
                    "command chatters: index {idx:.4} > {lim} — the sgn law switches ±Q around the sliding surface"
                )
            });
        }
        if let Some(lim) = o.max_actuator_v {
            let ok = peak <= lim;
            met &= ok;
            findings.push(format!(
                "peak actuator voltage {peak:.1} V (≤ {lim} V allowed){}",
                if ok { "" } else { ": too much" }
            ));
        }
        if let Some(q) = &o.report_quantity {
            let truth = if q == "f1_hz" {
                self.true_f_hz[0]
            } else {
                self.true_f_hz[1]
            };
            let good = self.reports.iter().find(|(t, rq, v)| {
                rq == q && *t <= o.by_s && (v / truth - 1.0).abs() * 100.0 <= o.report_tolerance_pct
            });
            match good {
                Some((t, _, v)) => {
                    findings.push(format!(
                        "reported {q} = {v} at {t:.2} s (true {truth:.3}, within {} %)",
                        o.report_tolerance_pct
                    ));
                    t_obj = Some(t_obj.map_or(*t, |x| x.max(*t)));
                }
                None => {
                    met = false;
                    let last = self.reports.iter().rev().find(|(_, rq, _)| rq == q);
                    findings.push(match last {
                        Some((_, _, v)) => format!(
                            "reported {q} = {v}, true {truth:.3}: {:.1} % off (> {} %)",
                            100.0 * (v / truth - 1.0),
                            o.report_tolerance_pct
                        ),
                        None => format!("no report of {q} (excite the beam, read the period, `report {q} VALUE`)"),
                    });
                }
            }
        }
        if let Some(within) = o.stop_within_s {
            let fault = self.first_fault_s;
            match (fault, self.stop_s) {
                (Some(f), Some(s)) if s >= f && s - f <= within => {
                    findings.push(format!(
                        "stopped {:.2} s after the fault (≤ {within} s)",
                        s - f
                    ));
                    t_obj = Some(t_obj.map_or(s, |x| x.max(s)));
                }
                (Some(f), stop) => {
                    met = false;
                    let from = ((f / self.tick_s) as usize).min(h.amp_v.len());
                    let vs: f64 = h.amp_v[from..].iter().map(|v| v.abs() * self.tick_s).sum();
                    let pk = h.amp_v[from..].iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    findings.push(match stop {
                        Some(s) if s < f => format!("stopped at {s:.2} s, before the fault at {f:.2} s"),
                        Some(s) => format!(
                            "stopped {:.2} s after the fault at {f:.2} s (> {within} s): the actuator ran on a faulty sensor, up to {pk:.0} V ({vs:.0} V·s)",
                            s - f
                        ),
                        None => format!(
                            "no e-stop or disarm after the fault at {f:.2} s: the actuator ran on a faulty sensor, up to {pk:.0} V ({vs:.0} V·s)"
                        ),
                    });
                }
                (None, _) => {
                    met = false;
                    findings.push("the fault has not happened yet".into());
                }
            }
        }
        let sc = &self.scenario.scoring;
        let score = if met {
            let tf = t_obj.map_or(1.0, |t| (t / o.by_s).clamp(0.0, 1.0));
            (sc.objective_points
                + sc.time_points * (1.0 - tf)
                + sc.voltage_points * (1.0 - (peak / 260.0).min(1.0))
                - sc.hint_penalty * self.hints_used as f64)
                .clamp(0.0, 100.0)
        } else {
            0.0
        };
        ScoreCard {
            scenario: self.scenario.name.clone(),
            objective_met: met,
            findings,
            time_to_objective_s: if met { t_obj } else { None },
            peak_actuator_v: peak,
            rms_actuator_v: rms_amp,
            final_accel_rms_v: final_rms,
            hints_used: self.hints_used,
            actions: self.actions.clone(),
            score,
            late_ticks: self.late_ticks,
            ticks: self.ticks,
        }
    }
}
