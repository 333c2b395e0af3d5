//! What a finished sweep writes: `sweep.parquet` and `sweep.csv` (the table), `summary.json`, PNG maps over two grid
//! axes (median settling time, fraction stable, fraction settled in time) and a self-contained
//! `report.html`; and `merge`, which joins the shards of one plan into the same outputs as an
//! unsharded run (the same rows, byte for byte).

use std::path::{Path, PathBuf};

use base64::Engine as _;
use serde::{Deserialize, Serialize};

use crate::error::TwinError;
use crate::sweep::lock::FolderLock;
use crate::sweep::plan::{Axis, Plan, Shard};
use crate::sweep::table::{read_rows, write_parquet, write_table, Row, METRICS};

/// What a sweep folder holds (`sweep.json`): the plan's identity and what the report needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepInfo {
    /// The plan's name.
    pub name: String,
    /// Fingerprint of plan, controller and rig ([`Plan::fingerprint`]).
    pub fingerprint: String,
    /// Runs of the whole plan.
    pub runs: usize,
    /// This folder's shard: [K, N].
    pub shard: [usize; 2],
    /// The axis columns.
    pub columns: Vec<String>,
    /// Per axis: its grid values (empty for a Monte-Carlo axis).
    pub grid: Vec<Vec<f64>>,
    /// Columns of the map axes.
    pub map: Option<[usize; 2]>,
    /// The report's "settled in time" limit.
    pub settle_within_s: f64,
    /// The model, the controller, the excitation, run length, seed, draws per grid point.
    pub model: String,
    /// The controller as the plan names it.
    pub controller: String,
    /// The excitation.
    pub excitation: String,
    /// Run length (s).
    pub duration_s: f64,
    /// The plan's seed.
    pub seed: u64,
    /// Monte-Carlo draws per grid point.
    pub draws: usize,
    /// The plan's text.
    pub plan_toml: String,
}

/// The files a sweep folder holds besides `sweep.json`.
const OUTPUTS: [&str; 8] = [
    "journal.csv",
    "sweep.csv",
    "sweep.parquet",
    "summary.json",
    "report.html",
    "map_settling_time.png",
    "map_stable_fraction.png",
    "map_settled_fraction.png",
];

fn io(path: &Path, e: impl std::fmt::Display) -> TwinError {
    TwinError::Io {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    }
}

fn output_err(message: String) -> TwinError {
    TwinError::Argument {
        name: "output",
        message,
    }
}

impl SweepInfo {
    /// The info of `plan`'s `shard`.
    pub fn of(plan: &Plan, shard: Shard) -> Result<SweepInfo, TwinError> {
        Ok(SweepInfo {
            name: plan.name.clone(),
            fingerprint: plan.fingerprint()?,
            runs: plan.runs(),
            shard: [shard.number, shard.count],
            columns: plan.columns(),
            grid: plan
                .axes
                .iter()
                .map(|a| match &a.axis {
                    Axis::Values(v) => v.clone(),
                    _ => Vec::new(),
                })
                .collect(),
            map: plan.map_axes().map(|(x, y)| [x, y]),
            settle_within_s: plan.settle_within_s,
            model: plan.model.label(),
            controller: plan.controller_name.clone(),
            excitation: plan.excitation.label(),
            duration_s: plan.duration_s,
            seed: plan.seed,
            draws: plan.draws,
            plan_toml: plan.text.clone(),
        })
    }

    /// Read a folder's `sweep.json`.
    pub fn read(dir: &Path) -> Result<SweepInfo, TwinError> {
        let p = dir.join("sweep.json");
        let text = std::fs::read_to_string(&p).map_err(|e| TwinError::Io {
            path: p.display().to_string(),
            source: e,
        })?;
        serde_json::from_str(&text).map_err(|e| io(&p, e))
    }

    /// Whether `there` (a folder's `sweep.json`) is another sweep than this one, and if so how
    /// it differs. The one comparison of sweeps (resume, shards, merge): by the fingerprint
    /// (a hash of the plan's text, the controller file, the rig and the version: everything
    /// the rows depend on) and the shard, which a JSON round trip keeps exactly (the grid's
    /// floats it need not).
    pub fn differs_from(&self, there: &SweepInfo) -> Option<String> {
        if self.fingerprint == there.fingerprint && self.shard == there.shard {
            return None;
        }
        let mut what = Vec::new();
        if self.plan_toml != there.plan_toml {
            let (a, b): (Vec<&str>, Vec<&str>) = (
                self.plan_toml.lines().collect(),
                there.plan_toml.lines().collect(),
            );
            let k = (0..a.len().max(b.len()))
                .find(|&k| a.get(k) != b.get(k))
                .unwrap_or(0);
            let line = |l: Option<&&str>| match l {
                None => "(no line)".to_string(),
                Some(l) => {
                    let l: String = l.chars().take(80).collect();
                    format!("`{}`", l.escape_debug())
                }
            };
            what.push(format!(
                "the plan's line {} is {} here, {} there",
                k + 1,
                line(a.get(k)),
                line(b.get(k))
            ));
        } else if self.fingerprint != there.fingerprint {
            what.push(format!(
                "the plan's text is the same, but the controller file, the rig (--beam or sweep.beam) or the beamtwin version is not (fingerprint {} here, {} there)",
                self.fingerprint, there.fingerprint
            ));
        }
        if self.shard != there.shard {
            what.push(format!(
                "shard {}/{} here, {}/{} there",
                self.shard[0], self.shard[1], there.shard[0], there.shard[1]
            ));
        }
        Some(what.join("; "))
    }

    /// Make `dir` this sweep's and hold it (the lock is held until the returned guard drops):
    /// write `sweep.json`, or check that the one there is ours. A folder whose rows are another
    /// sweep's is refused with what differs and left as it is; a folder another sweep left
    /// without a single row is taken over. Rows are never deleted.
    pub fn claim(&self, dir: &Path) -> Result<FolderLock, TwinError> {
        // The user's own files: refused before anything (the lock file) is written beside them,
        // and again under the lock.
        refuse_foreign(dir)?;
        let lock = FolderLock::exclusive(dir)?;
        refuse_foreign(dir)?;
        let p = dir.join("sweep.json");
        if p.exists() {
            let there = SweepInfo::read(dir)?;
            let Some(what) = self.differs_from(&there) else {
                return Ok(lock);
            };
            if let Some(f) = holds_rows(dir)? {
                return Err(output_err(format!(
                    "{} holds the rows (in {f}) of another sweep: {what} (it is plan {}, fingerprint {}, shard {}/{}; this is {}, {}, shard {}/{}); nothing was changed: give another folder, or run that sweep",
                    dir.display(),
                    there.name.escape_debug(),
                    there.fingerprint,
                    there.shard[0],
                    there.shard[1],
                    self.name.escape_debug(),
                    self.fingerprint,
                    self.shard[0],
                    self.shard[1]
                )));
            }
            // Another sweep's leftovers without a row (it failed before its first run, or was
            // an empty shard): they go, and the folder is this sweep's.
            for f in OUTPUTS {
                match std::fs::remove_file(dir.join(f)) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                        return Err(io(&dir.join(f), e))
                    }
                    _ => {}
                }
            }
        }
        let text = serde_json::to_string_pretty(self).map_err(|e| io(&p, e))?;
        // Written whole or not at all: a sweep killed here leaves no torn `sweep.json`.
        let tmp = dir.join("sweep.json.part");
        std::fs::write(&tmp, text).map_err(|e| io(&tmp, e))?;
        std::fs::rename(&tmp, &p).map_err(|e| io(&p, e))?;
        Ok(lock)
    }
}

/// Refuse a folder that is not a sweep's (no `sweep.json`) yet holds a file a sweep writes: the
/// user's, not ours.
fn refuse_foreign(dir: &Path) -> Result<(), TwinError> {
    if dir.join("sweep.json").exists() {
        return Ok(());
    }
    match OUTPUTS.iter().find(|f| dir.join(f).exists()) {
        Some(f) => Err(output_err(format!(
            "{} holds a {f} that no sweep of this program wrote: give an empty folder or a new one",
            dir.display()
        ))),
        None => Ok(()),
    }
}

/// The file of `dir` that holds rows (a line after the header: the journal, or the table of
/// a finished or merged sweep), if one does; one that cannot be read is an error (so nothing
/// is removed).
fn holds_rows(dir: &Path) -> Result<Option<&'static str>, TwinError> {
    use std::io::{BufRead, Read};
    for f in ["journal.csv", "sweep.csv"] {
        let p = dir.join(f);
        let file = match std::fs::File::open(&p) {
            Ok(file) => file,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(io(&p, e)),
        };
        // The header, then what follows it: a table can be gigabytes, a row is enough.
        let mut r = std::io::BufReader::new(file);
        let mut header = Vec::new();
        (&mut r)
            .take(1 << 20)
            .read_until(b'\n', &mut header)
            .map_err(|e| io(&p, e))?;
        let mut next = Vec::new();
        r.take(4096).read_to_end(&mut next).map_err(|e| io(&p, e))?;
        if next.iter().any(|b| !b.is_ascii_whitespace()) {
            return Ok(Some(f));
        }
    }
    Ok(None)
}

/// Median, 5th and 95th percentile and mean of the finite values.
#[derive(Debug, Clone, Serialize)]
pub struct Stats {
    /// Values that were finite.
    pub count: usize,
    /// Mean.
    pub mean: Option<f64>,
    /// Median.
    pub median: Option<f64>,
    /// 5th percentile.
    pub p5: Option<f64>,
    /// 95th percentile.
    pub p95: Option<f64>,
}

fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let x = q * (sorted.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x.fract());
    let (a, b) = (sorted[i], sorted[(i + 1).min(sorted.len() - 1)]);
    // Exact on a sample (no 0 × ∞ when the next value is a never-settling run's ∞).
    Some(if f == 0.0 || a == b {
        a
    } else {
        a + f * (b - a)
    })
}

fn stats(v: impl Iterator<Item = f64>) -> Stats {
    let mut s: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    Stats {
        count: s.len(),
        mean: (!s.is_empty()).then(|| s.iter().sum::<f64>() / s.len() as f64),
        median: quantile(&s, 0.5),
        p5: quantile(&s, 0.05),
        p95: quantile(&s, 0.95),
    }
}

/// One cell of a map.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    /// The x axis value.
    pub x: f64,
    /// The y axis value.
    pub y: f64,
    /// Runs in the cell.
    pub runs: usize,
    /// Fraction stable (`None`: no runs in the cell).
    pub stable_fraction: Option<f64>,
    /// Fraction settled within the report's limit (`None`: no runs in the cell).
    pub settled_fraction: Option<f64>,
    /// Median settling time (never-settling runs count as infinitely slow; `None` when more
    /// than half never settle).
    pub median_settling_time_s: Option<f64>,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The sweep.
    pub sweep: SweepInfo,
    /// Rows in the table.
    pub rows: usize,
    /// Fraction of runs stable (`None`: no runs, an empty shard).
    pub stable_fraction: Option<f64>,
    /// Fraction settled within `settle_within_s` (`None`: no runs).
    pub settled_fraction: Option<f64>,
    /// Per metric, over every run.
    pub metrics: Vec<(String, Stats)>,
    /// The map's axes and cells, if the plan has two grid axes.
    pub map: Option<MapSummary>,
}

/// The map over two grid axes.
#[derive(Debug, Clone, Serialize)]
pub struct MapSummary {
    /// x axis column.
    pub x: String,
    /// y axis column.
    pub y: String,
    /// Cells, y outer, x inner.
    pub cells: Vec<Cell>,
}

fn metric(name: &str) -> usize {
    METRICS.iter().position(|(m, _)| *m == name).unwrap_or(0)
}

fn settled(r: &Row, limit: f64) -> bool {
    let t = r.metrics[metric("settling_time_s")];
    t.is_finite() && t <= limit && r.metrics[metric("stable")] == 1.0
}

/// `k` of `n` as a fraction; `None` over no runs (not 0 %).
pub fn fraction(k: usize, n: usize) -> Option<f64> {
    (n > 0).then(|| k as f64 / n as f64)
}

/// A fraction as the report prints it: `12.5 %`, or `— (no runs)`.
pub fn percent(f: Option<f64>) -> String {
    f.map_or("— (no runs)".into(), |f| format!("{:.1} %", 100.0 * f))
}

fn summary(info: &SweepInfo, rows: &[Row]) -> Summary {
    let stable = fraction(
        rows.iter()
            .filter(|r| r.metrics[metric("stable")] == 1.0)
            .count(),
        rows.len(),
    );
    let set = fraction(
        rows.iter()
            .filter(|r| settled(r, info.settle_within_s))
            .count(),
        rows.len(),
    );
    let metrics = METRICS
        .iter()
        .enumerate()
        .map(|(k, (m, _))| (m.to_string(), stats(rows.iter().map(|r| r.metrics[k]))))
        .collect();
    let map = info.map.map(|[ix, iy]| {
        let mut cells = Vec::new();
        for &y in &info.grid[iy] {
            for &x in &info.grid[ix] {
                let inside: Vec<&Row> = rows
                    .iter()
                    .filter(|r| r.values[ix] == x && r.values[iy] == y)
                    .collect();
                let mut t: Vec<f64> = inside
                    .iter()
                    .map(|r| {
                        let v = r.metrics[metric("settling_time_s")];
                        if v.is_finite() && r.metrics[metric("stable")] == 1.0 {
                            v
                        } else {
                            f64::INFINITY
                        }
                    })
                    .collect();
                t.sort_by(f64::total_cmp);
                cells.push(Cell {
                    x,
                    y,
                    runs: inside.len(),
                    stable_fraction: fraction(
                        inside
                            .iter()
                            .filter(|r| r.metrics[metric("stable")] == 1.0)
                            .count(),
                        inside.len(),
                    ),
                    settled_fraction: fraction(
                        inside
                            .iter()
                            .filter(|r| settled(r, info.settle_within_s))
                            .count(),
                        inside.len(),
                    ),
                    median_settling_time_s: quantile(&t, 0.5).filter(|v| v.is_finite()),
                });
            }
        }
        MapSummary {
            x: info.columns[ix].clone(),
            y: info.columns[iy].clone(),
            cells,
        }
    });
    Summary {
        sweep: info.clone(),
        rows: rows.len(),
        stable_fraction: stable,
        settled_fraction: set,
        metrics,
        map,
    }
}

/// A map to draw: file name, title, cells (y outer), colour range.
type Picture = (&'static str, String, Vec<Vec<f64>>, (f64, f64));

/// The map pictures: (file name, caption).
fn maps(info: &SweepInfo, s: &Summary, dir: &Path) -> Result<Vec<(String, String)>, TwinError> {
    let (Some(m), Some([ix, iy])) = (&s.map, info.map) else {
        return Ok(Vec::new());
    };
    let (xs, ys) = (&info.grid[ix], &info.grid[iy]);
    let grid = |f: &dyn Fn(&Cell) -> f64| -> Vec<Vec<f64>> {
        m.cells
            .chunks(xs.len())
            .map(|row| row.iter().map(f).collect())
            .collect()
    };
    let t_max = s.sweep.duration_s;
    let pictures: [Picture; 3] = [
        (
            "map_settling_time.png",
            format!("median settling time (s) — {}", info.name),
            grid(&|c| c.median_settling_time_s.unwrap_or(f64::NAN)),
            (0.0, t_max),
        ),
        (
            "map_stable_fraction.png",
            format!("fraction of runs stable — {}", info.name),
            grid(&|c| c.stable_fraction.unwrap_or(f64::NAN)),
            (0.0, 1.0),
        ),
        (
            "map_settled_fraction.png",
            format!(
                "fraction settled within {} s — {}",
                info.settle_within_s, info.name
            ),
            grid(&|c| c.settled_fraction.unwrap_or(f64::NAN)),
            (0.0, 1.0),
        ),
    ];
    let mut out = Vec::new();
    for (file, title, values, range) in pictures {
        crate::plots::heatmap(&dir.join(file), &title, &m.x, xs, &m.y, ys, &values, range)?;
        out.push((file.to_string(), title));
    }
    Ok(out)
}

fn html(s: &Summary, pictures: &[(String, String)], dir: &Path) -> Result<String, TwinError> {
    let esc = |t: &str| {
        t.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
    let mut h = format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>sweep {0}</title><style>body{{font-family:sans-serif;max-width:1150px;margin:2em auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #bbb;padding:3px 8px;text-align:right}}img{{max-width:100%}}pre{{background:#f4f4f4;padding:1em}}</style></head><body><h1>Sweep: {0}</h1>\n",
        esc(&s.sweep.name)
    );
    h += &format!(
        "<p>{} runs ({} model, controller <code>{}</code>, excitation <code>{}</code>, {} s each, seed {}, {} draw(s) per grid point). Stable: <b>{}</b>; settled within {} s: <b>{}</b>.</p>\n",
        s.rows,
        esc(&s.sweep.model),
        esc(&s.sweep.controller),
        esc(&s.sweep.excitation),
        s.sweep.duration_s,
        s.sweep.seed,
        s.sweep.draws,
        percent(s.stable_fraction),
        s.sweep.settle_within_s,
        percent(s.settled_fraction)
    );
    h += "<table><tr><th>metric</th><th>runs</th><th>p5</th><th>median</th><th>p95</th><th>mean</th></tr>\n";
    let f = |v: Option<f64>| v.map_or("—".into(), |x| format!("{x:.4}"));
    for (m, st) in &s.metrics {
        h += &format!(
            "<tr><td style=\"text-align:left\">{m}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            st.count,
            f(st.p5),
            f(st.median),
            f(st.p95),
            f(st.mean)
        );
    }
    h += "</table>\n";
    for (file, title) in pictures {
        let p = dir.join(file);
        let png = std::fs::read(&p).map_err(|e| io(&p, e))?;
        h += &format!(
            "<figure><img alt=\"{0}\" src=\"data:image/png;base64,{1}\"><figcaption>{0}</figcaption></figure>\n",
            esc(title),
            base64::engine::general_purpose::STANDARD.encode(png)
        );
    }
    h += &format!(
        "<h2>Plan</h2><pre>{}</pre><p>The table: <code>sweep.parquet</code> and <code>sweep.csv</code> (one row per run: the axes, then the metrics).</p></body></html>\n",
        esc(&s.sweep.plan_toml)
    );
    Ok(h)
}

/// Write the table, `summary.json`, the maps and `report.html` of a complete set of rows.
pub fn write_outputs(info: &SweepInfo, dir: &Path, rows: &[Row]) -> Result<Summary, TwinError> {
    write_table(&dir.join("sweep.csv"), &info.columns, rows)?;
    write_parquet(&dir.join("sweep.parquet"), &info.columns, rows)?;
    let s = summary(info, rows);
    // Written whole and renamed into place (a link planted in the folder is replaced, never
    // written through), never over an input of this command.
    let p = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&s).map_err(|e| io(&p, e))?;
    hw::files::write_output(&p, json.as_bytes())?;
    let pictures = maps(info, &s, dir)?;
    let p = dir.join("report.html");
    hw::files::write_output(&p, html(&s, &pictures, dir)?.as_bytes())?;
    Ok(s)
}

/// Join the shard folders `dirs` of one plan into `out`: every shard of 1..N once, the same
/// sweep ([`SweepInfo::differs_from`]), every run once; then the same outputs as an unsharded
/// run. Each shard is held (shared) while it is read, so a shard a sweep is still writing is
/// refused, and `out` is held while it is written.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Summary, TwinError> {
    let mut first: Option<SweepInfo> = None;
    let mut seen_shards = std::collections::BTreeSet::new();
    let mut rows: Vec<Row> = Vec::new();
    let mut held = Vec::with_capacity(dirs.len());
    let out_id = std::fs::canonicalize(out).ok();
    for d in dirs {
        if out_id.is_some() && std::fs::canonicalize(d).ok() == out_id {
            return Err(output_err(format!(
                "{} is one of the shards: merge into another folder",
                out.display()
            )));
        }
        let info = SweepInfo::read(d)?;
        held.push(FolderLock::shared(d)?);
        if let Some(f) = &first {
            // The same sweep, shard numbers aside.
            let mut probe = info.clone();
            probe.shard[0] = f.shard[0];
            if let Some(what) = f.differs_from(&probe) {
                return Err(output_err(format!(
                    "{} is from another sweep or sharding than {}: {what}",
                    d.display(),
                    dirs[0].display()
                )));
            }
        }
        if !seen_shards.insert(info.shard[0]) {
            return Err(output_err(format!(
                "shard {} given twice ({})",
                info.shard[0],
                d.display()
            )));
        }
        let shard = Shard {
            number: info.shard[0],
            count: info.shard[1].max(1),
        };
        for r in read_rows(&d.join("journal.csv"), &info.columns)? {
            if !shard.holds(r.index) || r.index >= info.runs {
                return Err(output_err(format!(
                    "{}: run {} is not in shard {}/{}",
                    d.display(),
                    r.index,
                    shard.number,
                    shard.count
                )));
            }
            rows.push(r);
        }
        first.get_or_insert(info);
    }
    let Some(mut info) = first else {
        return Err(output_err("no shard folders given".into()));
    };
    let missing: Vec<usize> = (1..=info.shard[1])
        .filter(|k| !seen_shards.contains(k))
        .collect();
    if !missing.is_empty() {
        return Err(output_err(format!(
            "shards {missing:?} of {} are missing",
            info.shard[1]
        )));
    }
    let rows = unique_rows(rows)?;
    if rows.len() != info.runs {
        return Err(output_err(format!(
            "{} of the plan's {} runs are in the shards: run the unfinished shards again (they resume)",
            rows.len(),
            info.runs
        )));
    }
    std::fs::create_dir_all(out).map_err(|e| TwinError::Io {
        path: out.display().to_string(),
        source: e,
    })?;
    info.shard = [1, 1];
    let _out = info.claim(out)?;
    write_outputs(&info, out, &rows)
}

/// Rows sorted by index, each run once: a run found twice with the same values (a journal two
/// sweeps appended to at once, before folders were locked) is kept once; twice with different
/// values is an error.
pub fn unique_rows(mut rows: Vec<Row>) -> Result<Vec<Row>, TwinError> {
    rows.sort_by_key(|r| r.index);
    if let Some(w) = rows
        .windows(2)
        .find(|w| w[0].index == w[1].index && w[0].csv() != w[1].csv())
    {
        return Err(output_err(format!(
            "run {} appears twice with different values: the rows are not one plan's",
            w[0].index
        )));
    }
    rows.dedup_by_key(|r| r.index);
    Ok(rows)
}
