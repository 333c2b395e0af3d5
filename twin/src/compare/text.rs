//! The comparison as text: one set of header lines and tables, rendered as plain text, Markdown
//! and HTML.

use base64::Engine as _;

use super::result::{Comparison, LogSummary};
use crate::ident::from_log::ModeIdentification;
use crate::text::opt;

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
