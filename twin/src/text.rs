//! Plain-text tables shared by several commands: run summaries, identification results, and the
//! one formatter for a missing value.

use crate::ident::Identification;
use crate::runs::RunSummary;

/// A number to `prec` decimals, or `-` when there is none (every table's missing value).
pub fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.prec$}"))
}

/// An interval `[low, high]` to `prec` decimals, or `-` when there is none.
pub fn interval(v: Option<[f64; 2]>, prec: usize) -> String {
    v.map_or_else(
        || "-".to_string(),
        |[a, b]| format!("[{a:.prec$}, {b:.prec$}]"),
    )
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
        "{:<5} {:>10} {:>9} {:>19} {:>12} {:>11} {:>11} {:>11} {:>9} {:>8}\n",
        "mode",
        "f_Hz",
        "zeta",
        "zeta_95%",
        "phi_deg",
        "dt_ms",
        "source",
        "sub_f_Hz",
        "sub_zeta",
        "sub_q"
    );
    for m in &id.modes {
        let (ef, ez, eq) = match &m.era {
            Some(e) => (
                format!("{:.4}", e.frequency_hz),
                format!("{:.5}", e.damping_ratio),
                format!("{:.2}", e.quality()),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        let zci = interval(m.damping_ratio_ci, 5);
        s += &format!(
            "{:<5} {:>10.4} {:>9} {:>19} {:>12.2} {:>11.2} {:>11} {:>11} {:>9} {:>8}\n",
            m.mode,
            m.frequency_hz,
            opt(m.damping_ratio, 5),
            zci,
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

/// The Markdown summary `identify --out` writes: the records, the modes with their 95 %
/// intervals and the pictures.
pub fn identification_markdown(
    id: &Identification,
    logs: &[std::path::PathBuf],
    pictures: &[std::path::PathBuf],
) -> String {
    let mut s = String::from("# Identification\n\n");
    for (i, l) in logs.iter().enumerate() {
        let kind = id.excitation_detected.split(", ").nth(i).unwrap_or("?");
        s += &format!("- `{}`: looks {kind}\n", l.display());
    }
    s += "\n| mode | f (Hz) | f 95 % | ζ | ζ 95 % | φ (deg) | Δt (ms) | source |\n";
    s += "|---:|---:|---|---:|---|---:|---:|---|\n";
    for m in &id.modes {
        s += &format!(
            "| {} | {:.4} | {} | {} | {} | {:.2} | {:.2} | {} |\n",
            m.mode,
            m.frequency_hz,
            interval(m.frequency_hz_ci, 4),
            opt(m.damping_ratio, 5),
            interval(m.damping_ratio_ci, 5),
            m.phase_lag_deg,
            m.phase_time_ms,
            m.source
        );
    }
    if let Some(d) = id.delta_phi1_deg {
        s += &format!("\nEq. 51: residual mode-1 lag after compensation {d:.2} deg.\n");
    }
    for d in &id.stabilisation {
        let stable = d.poles.iter().filter(|p| p.stable).count();
        s += &format!(
            "\n{}: orders {}–{}, {} block rows, {} poles ({stable} stable){}.\n",
            d.method,
            d.orders.first().copied().unwrap_or(0),
            d.orders.last().copied().unwrap_or(0),
            d.block_rows,
            d.poles.len(),
            if d.segments > 0 {
                format!(", intervals from a {}-segment jackknife", d.segments)
            } else {
                String::new()
            }
        );
    }
    for p in pictures {
        let name = p.file_name().map_or("".into(), |n| n.to_string_lossy());
        s += &format!("\n![{name}]({name})\n");
    }
    s
}
