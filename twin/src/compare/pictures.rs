//! The report files: pictures (time series, spectra, Lissajous, error, H1), the self-contained
//! HTML report and the Markdown summary.

use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use rustfft::num_complex::Complex;

use hw::log::RunLog;

use super::result::{Aligned, Comparison};
use crate::error::TwinError;
use crate::ident::from_log::drive_frf;
use crate::ident::sysid::{welch, Frf};
use crate::plots::{panels, Line, Panel};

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

pub(super) const BLUE_A: RGBColor = RGBColor(30, 90, 200);
pub(super) const RED_B: RGBColor = RGBColor(210, 50, 40);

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
    // Every file is claimed first (#24 item 6: a user's own `report.md` in the folder is
    // refused, not replaced), drawn into its temporary file, and all are renamed at the end.
    let mut claims = std::collections::BTreeMap::new();
    for name in [
        "report.html",
        "report.md",
        "comparison.json",
        "time.png",
        "spectra.png",
        "lissajous.png",
        "error.png",
        "frf.png",
    ] {
        claims.insert(name, hw::files::claim_in_folder(dir, name, "--out")?);
    }
    let tmp = |name: &str| claims[name].tmp_path().to_path_buf();
    let names = ["accelerometer (V)", "PZT sensor (V)", "drive (V)"];
    let mut pics: Vec<(PathBuf, String)> = Vec::new();

    let p = tmp("time.png");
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

    let p = tmp("spectra.png");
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

    let p = tmp("lissajous.png");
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

    let p = tmp("error.png");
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
        let p = tmp("frf.png");
        let cut = |f: &Frf| f.frequency_hz.iter().take_while(|x| **x <= 50.0).count();
        let (ka, kb) = (cut(&fa), cut(&fb));
        // One panel of both logs' H1, `of` mapping each complex value to what is drawn.
        let frf_panel = |y_label: &str, of: fn(&Complex<f64>) -> f64, log_y| {
            let line = |name, f: &Frf, k: usize, colour| {
                let y: Vec<f64> = f.h[..k].iter().map(of).collect();
                Line::new(name, &f.frequency_hz[..k], &y, colour)
            };
            Panel {
                x_label: "frequency (Hz)".into(),
                y_label: y_label.into(),
                lines: vec![line("A", &fa, ka, BLUE_A), line("B", &fb, kb, RED_B)],
                log_y,
                square: false,
            }
        };
        panels(
            &p,
            "H1: drive → accelerometer",
            (1400, 900),
            1,
            &[
                frf_panel("|H1| (V/V)", |h| h.norm(), true),
                frf_panel("phase (deg)", |h| h.arg().to_degrees(), false),
            ],
        )?;
        pics.push((p, "Frequency response H1 from the actuator drive".into()));
    }

    let mut inlined = Vec::new();
    for (p, c) in &pics {
        inlined.push((std::fs::read(p).map_err(|e| io(p, e))?, c.clone()));
    }
    let html = tmp("report.html");
    std::fs::write(&html, cmp.html(&inlined)).map_err(|e| io(&html, e))?;
    let md = tmp("report.md");
    let linked: Vec<(String, String)> = pics
        .iter()
        .map(|(p, c)| (final_name(&claims, p), c.clone()))
        .collect();
    std::fs::write(&md, cmp.markdown(&linked)).map_err(|e| io(&md, e))?;
    let json = tmp("comparison.json");
    let text =
        serde_json::to_string_pretty(cmp).map_err(|e| TwinError::Serialize(e.to_string()))?;
    std::fs::write(&json, text).map_err(|e| io(&json, e))?;
    let pictures: Vec<PathBuf> = pics
        .iter()
        .map(|(p, _)| dir.join(final_name(&claims, p)))
        .collect();
    // Commit what was written (a claim not written, `frf.png` without a drive, is dropped).
    for (_, c) in claims {
        if c.tmp_path().exists() {
            c.commit()?;
        }
    }
    Ok(ReportFiles {
        html: dir.join("report.html"),
        markdown: dir.join("report.md"),
        json: dir.join("comparison.json"),
        pictures,
    })
}

/// The final file name of the claim whose temporary file is `tmp`.
fn final_name(claims: &std::collections::BTreeMap<&str, hw::files::Claim>, tmp: &Path) -> String {
    claims
        .iter()
        .find(|(_, c)| c.tmp_path() == tmp)
        .map_or(String::new(), |(n, _)| n.to_string())
}
