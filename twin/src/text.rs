//! Plain-text tables shared by several commands: run summaries, identification results, and the
//! one formatter for a missing value.

use crate::ident::Identification;
use crate::runs::RunSummary;

/// A number to `prec` decimals, or `-` when there is none (every table's missing value).
pub fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.prec$}"))
}

/// The comparison table.
pub fn table(runs: &[RunSummary]) -> String {
    let mut s = format!(
        "{:<14} {:>11} {:>13} {:>10} {:>10} {:>11} {:>7}\n",
        "run", "settle_5%_s", "resid_5s_V", "peak_V", "rms_V", "chattering", "stable"
    );
    for r in runs {
        s += &format!(
            "{:<14} {:>11} {:>13} {:>10} {:>10} {:>11.4} {:>7}\n",
            r.law,
            r.settling_time_s
                .map_or_else(|| format!(">{:.0}", r.duration_s), |t| format!("{t:.2}")),
            opt(r.residual_after_5s_v, 4),
            opt(r.peak_amp_v, 1),
            opt(r.rms_amp_v, 1),
            r.chattering_index,
            if r.stable { "yes" } else { "NO" }
        );
    }
    s
}

/// The identification table.
pub fn identification_table(id: &Identification) -> String {
    let mut s = format!(
        "{:<5} {:>10} {:>9} {:>12} {:>11} {:>11} {:>11} {:>9} {:>8}\n",
        "mode", "f_Hz", "zeta", "phi_deg", "dt_ms", "source", "ERA_f_Hz", "ERA_zeta", "ERA_q"
    );
    for m in &id.modes {
        let (ef, ez, eq) = match &m.era {
            Some(e) => (
                format!("{:.4}", e.frequency_hz),
                format!("{:.5}", e.damping_ratio),
                format!("{:.2}", e.quality),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        s += &format!(
            "{:<5} {:>10.4} {:>9} {:>12.2} {:>11.2} {:>11} {:>11} {:>9} {:>8}\n",
            m.mode,
            m.frequency_hz,
            opt(m.damping_ratio, 5),
            m.phase_lag_deg,
            m.phase_time_ms,
            m.source,
            ef,
            ez,
            eq
        );
    }
    if let Some(d) = id.delta_phi1_deg {
        s += &format!("Eq. 51: residual mode-1 lag after compensation = {d:.2} deg\n");
    }
    if let Some(c) = id.compensation_ms {
        s += &format!("phase-shift time to compensate mode 2: dt = {c:.1} ms\n");
    }
    s
}
