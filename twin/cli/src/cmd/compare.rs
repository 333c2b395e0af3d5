//! `beamtwin compare`: how far two runs are apart.

use std::path::PathBuf;

use anyhow::Result;
use twin::compare::{compare_logs, read_pair, write_report, Align, CompareOptions, Threshold};

use crate::args::{non_negative, positive, print_json_or};

/// How far two runs are apart (twin vs rig, or a run vs a reference): alignment, NRMSE and
/// correlation per channel, identified f, ζ, φ, settling and peak drive of each and their
/// differences; pictures, an HTML report and a Markdown summary with --out.
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  beamtwin compare twin.mcap rig.mcap --out cmp/ --fail-above accel_nrmse=0.2 --fail-above f1_diff_pct=0.5\n\nExit status: 0 when every threshold holds, 3 when one is exceeded (or its metric is not available), 1 on errors.\nMetrics: accel_nrmse, pzt_nrmse, drive_nrmse, accel_correlation_deficit, offset_s, f1_diff_pct, f2_diff_pct, zeta1_diff_pct, zeta2_diff_pct, phi1_diff_deg, phi2_diff_deg, settling_diff_s, peak_drive_diff_v."
)]
pub struct Args {
    /// Reference log A (e.g. the twin).
    a: PathBuf,
    /// Log B (e.g. the rig), placed on A's time axis.
    b: PathBuf,
    /// Folder for the pictures, report.html, report.md and comparison.json.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the comparison as JSON.
    #[arg(long)]
    json: bool,
    /// `xcorr` (cross-correlation of the accelerometers), `onset` (the first time each
    /// accelerometer reaches half its peak: a tap marks both), `none`, or an offset in seconds.
    #[arg(long, default_value = "xcorr")]
    align: String,
    /// Largest offset the cross-correlation searches (s).
    #[arg(long, default_value_t = 5.0, value_parser = positive)]
    max_offset_s: f64,
    /// Frequency between modes 1 and 2 for identification (Hz).
    #[arg(long, default_value_t = 8.0, value_parser = positive)]
    split_hz: f64,
    /// Start the channel metrics this long into the overlap (s), e.g. 0.5 after a tap.
    #[arg(long, default_value_t = 0.0, value_parser = non_negative)]
    skip_s: f64,
    /// METRIC=VALUE: fail (exit 3) when |METRIC| > VALUE (repeatable).
    #[arg(long)]
    fail_above: Vec<String>,
}

/// `compare` found a threshold exceeded (exit status 3).
#[derive(Debug)]
pub struct ThresholdsExceeded(String);

impl std::fmt::Display for ThresholdsExceeded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "thresholds exceeded: {}", self.0)
    }
}

impl std::error::Error for ThresholdsExceeded {}

/// What `compare --json` prints: the comparison, and the shadow channels of the logs that
/// have them.
#[derive(serde::Serialize)]
struct Out<'a> {
    #[serde(flatten)]
    cmp: &'a twin::compare::Comparison,
    #[serde(skip_serializing_if = "<[twin::shadow::LogShadow]>::is_empty")]
    shadow: &'a [twin::shadow::LogShadow],
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let opts = CompareOptions {
        align: Align::parse(&a.align)?,
        max_offset_s: a.max_offset_s,
        split_hz: a.split_hz,
        skip_s: a.skip_s,
        thresholds: a
            .fail_above
            .iter()
            .map(|t| Threshold::parse(t))
            .collect::<Result<_, _>>()?,
        ..CompareOptions::default()
    };
    let (la, lb, warnings) = read_pair(&a.a, &a.b)?;
    crate::args::warn_all(&warnings);
    let (an, bn) = (a.a.display().to_string(), a.b.display().to_string());
    let (cmp, aligned) = compare_logs(&la, &an, &lb, &bn, &opts)?;
    // The shadow channels of either log (a `run --shadow` beside its twin), as they are.
    let mut shadow = Vec::new();
    for (log, name) in [(&la, &an), (&lb, &bn)] {
        if let Some(s) = twin::shadow::log_summary(log)? {
            shadow.push(twin::shadow::LogShadow {
                log: name.clone(),
                shadow: s,
            });
        }
    }
    let out = Out {
        cmp: &cmp,
        shadow: &shadow,
    };
    print_json_or(a.json, &out, || {
        let mut s = cmp.table();
        for l in &shadow {
            s += &twin::shadow::summary_text(&l.log, &l.shadow);
        }
        s
    })?;
    if let Some(dir) = &a.out {
        let files = write_report(dir, &cmp, &aligned, &la, &lb)?;
        if !a.json {
            println!(
                "report: {} ({} pictures), {}, {}",
                files.html.display(),
                files.pictures.len(),
                files.markdown.display(),
                files.json.display()
            );
        }
    }
    if !cmp.passed {
        let failed: Vec<&str> = cmp
            .thresholds
            .iter()
            .filter(|t| t.exceeded)
            .map(|t| t.metric.as_str())
            .collect();
        return Err(ThresholdsExceeded(failed.join(", ")).into());
    }
    Ok(())
}
