//! A sweep's rows: one per run, the axis values then the metrics, written as CSV (f64 in
//! Rust's shortest round-trip form, so a row read back and written again is the same bytes).
//! The journal (`journal.csv`) is appended as runs finish, in any order; the table
//! (`sweep.csv`, and `sweep.parquet` beside it) is the journal sorted by run index.

use std::io::Write;
use std::path::Path;

use crate::error::TwinError;
use crate::runs::metrics::RunSummary;

/// The metric columns, in order, with what each is.
pub const METRICS: [(&str, &str); 12] = [
    (
        "settling_time_s",
        "time to 5 % of the initial amplitude (NaN: never)",
    ),
    ("residual_v", "RMS accelerometer volts over the last second"),
    ("rms_accel_v", "RMS accelerometer volts over the run"),
    ("peak_dac_v", "peak D/A command"),
    ("rms_dac_v", "RMS D/A command"),
    ("peak_amp_v", "peak actuator volts"),
    ("rms_amp_v", "RMS actuator volts"),
    (
        "chattering_index",
        "share of the D/A signal's power above 3× mode 2",
    ),
    (
        "stable",
        "1: the run decays (no growth, no limit cycle at the D/A limit), else 0",
    ),
    (
        "max_tip_deflection_m",
        "peak deflection at the accelerometer",
    ),
    (
        "cl_zeta1",
        "closed-loop ζ of mode 1, small-signal (linear model; NaN for a law without one)",
    ),
    ("cl_zeta2", "closed-loop ζ of mode 2, small-signal"),
];

/// One run's row.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The run's index in the plan.
    pub index: usize,
    /// The axis values (plan order).
    pub values: Vec<f64>,
    /// The metrics ([`METRICS`] order).
    pub metrics: Vec<f64>,
}

fn io(path: &Path, e: std::io::Error) -> TwinError {
    TwinError::Io {
        path: path.display().to_string(),
        source: e,
    }
}

impl Row {
    /// The metrics of a finished run; `cl_zeta`: the small-signal closed-loop ζ of modes 1, 2.
    pub fn metrics_of(
        s: &RunSummary,
        accel_v: &[f64],
        tick_s: f64,
        tip_m: &[f64],
        cl_zeta: [f64; 2],
    ) -> Vec<f64> {
        let last = ((1.0 / tick_s).round() as usize).min(accel_v.len());
        let tail = &accel_v[accel_v.len() - last..];
        let residual = if tail.is_empty() {
            f64::NAN
        } else {
            (tail.iter().map(|v| v * v).sum::<f64>() / tail.len() as f64).sqrt()
        };
        vec![
            s.settling_time_s.unwrap_or(f64::NAN),
            residual,
            s.rms_accel_v,
            s.peak_dac_v,
            s.rms_dac_v,
            s.peak_amp_v.unwrap_or(f64::NAN),
            s.rms_amp_v.unwrap_or(f64::NAN),
            s.chattering_index,
            if s.stable { 1.0 } else { 0.0 },
            tip_m.iter().fold(0.0_f64, |m, w| m.max(w.abs())),
            cl_zeta[0],
            cl_zeta[1],
        ]
    }

    /// The CSV line (no newline).
    pub fn csv(&self) -> String {
        let mut s = self.index.to_string();
        for v in self.values.iter().chain(&self.metrics) {
            s.push(',');
            s += &format!("{v:?}");
        }
        s
    }

    /// Parse a CSV line of `n_values` axis values and the metrics.
    pub fn parse(line: &str, n_values: usize) -> Option<Row> {
        let mut it = line.split(',');
        let index = it.next()?.parse().ok()?;
        let nums: Vec<f64> = it.map(|x| x.parse().ok()).collect::<Option<_>>()?;
        let stable = METRICS.iter().position(|(m, _)| *m == "stable")?;
        (nums.len() == n_values + METRICS.len() && matches!(nums[n_values + stable], 0.0 | 1.0))
            .then(|| Row {
                index,
                values: nums[..n_values].to_vec(),
                metrics: nums[n_values..].to_vec(),
            })
    }
}

/// The CSV header for `columns` (the axes).
pub fn header(columns: &[String]) -> String {
    std::iter::once("run".to_string())
        .chain(columns.iter().cloned())
        .chain(METRICS.iter().map(|(m, _)| m.to_string()))
        .collect::<Vec<_>>()
        .join(",")
}

/// Read a journal or table: its rows (a torn last line — a run killed mid-write — is dropped
/// and the file cut back to its last whole line, so appending can go on; a line that is not a
/// row before the last is an error, and nothing is cut).
pub fn read_rows(path: &Path, columns: &[String]) -> Result<Vec<Row>, TwinError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io(path, e)),
    };
    let mut lines = text.split_inclusive('\n');
    let want = header(columns);
    match lines.next() {
        None => return Ok(Vec::new()),
        // A header torn by a kill as the journal was made: no rows yet, the file starts again.
        Some(h) if !h.ends_with('\n') && want.starts_with(h) => {
            let f = std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(|e| io(path, e))?;
            f.set_len(0).map_err(|e| io(path, e))?;
            return Ok(Vec::new());
        }
        Some(h) if h.trim_end() == want => {}
        Some(h) => {
            return Err(TwinError::Argument {
                name: "output",
                message: format!(
                    "{}: its columns ({}) are not this plan's ({want})",
                    path.display(),
                    h.trim_end()
                ),
            })
        }
    }
    let mut rows = Vec::new();
    let mut good = want.len() + 1;
    for (k, l) in lines.enumerate() {
        match Row::parse(l.trim_end(), columns.len()) {
            Some(r) if l.ends_with('\n') => {
                rows.push(r);
                good += l.len();
            }
            _ if l.ends_with('\n') => {
                return Err(TwinError::Argument {
                    name: "output",
                    message: format!(
                        "{}: line {} is not a row (the run index, {} numbers, `stable` 0 or 1)",
                        path.display(),
                        k + 2,
                        columns.len() + METRICS.len()
                    ),
                })
            }
            _ => break,
        }
    }
    if good < text.len() {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| io(path, e))?;
        f.set_len(good as u64).map_err(|e| io(path, e))?;
    }
    Ok(rows)
}

/// Write `rows` sorted by index as a table with its header.
pub fn write_table(path: &Path, columns: &[String], rows: &[Row]) -> Result<(), TwinError> {
    let mut sorted: Vec<&Row> = rows.iter().collect();
    sorted.sort_by_key(|r| r.index);
    let mut out = header(columns);
    out.push('\n');
    for r in sorted {
        out += &r.csv();
        out.push('\n');
    }
    let tmp = path.with_extension("csv.part");
    std::fs::write(&tmp, out).map_err(|e| io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| io(path, e))
}

/// The journal: rows appended as they finish.
pub struct Journal {
    file: std::io::BufWriter<std::fs::File>,
    path: std::path::PathBuf,
}

impl Journal {
    /// Open (creating with the header when new) for appending.
    pub fn open(path: &Path, columns: &[String]) -> Result<Journal, TwinError> {
        let fresh = std::fs::metadata(path).map_or(true, |m| m.len() == 0);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| io(path, e))?;
        let mut j = Journal {
            file: std::io::BufWriter::new(file),
            path: path.to_path_buf(),
        };
        if fresh {
            writeln!(j.file, "{}", header(columns)).map_err(|e| io(path, e))?;
            j.file.flush().map_err(|e| io(path, e))?;
        }
        Ok(j)
    }

    /// Append one row and flush it (a killed sweep keeps every finished run).
    pub fn append(&mut self, row: &Row) -> Result<(), TwinError> {
        writeln!(self.file, "{}", row.csv()).map_err(|e| io(&self.path, e))?;
        self.file.flush().map_err(|e| io(&self.path, e))
    }
}

/// Write `rows` sorted by index as Parquet (one row group, zstd; `run` as INT64, every other
/// column DOUBLE, named as in the CSV): what pandas and polars read without a CSV parser.
pub fn write_parquet(path: &Path, columns: &[String], rows: &[Row]) -> Result<(), TwinError> {
    use parquet::basic::{Compression, Repetition, Type as Physical, ZstdLevel};
    use parquet::data_type::{DoubleType, Int64Type};
    use parquet::file::properties::WriterProperties;
    use parquet::file::writer::SerializedFileWriter;
    use parquet::schema::types::Type;
    use std::sync::Arc;

    let pq = |e: parquet::errors::ParquetError| io(path, std::io::Error::other(e.to_string()));
    let mut sorted: Vec<&Row> = rows.iter().collect();
    sorted.sort_by_key(|r| r.index);
    let names: Vec<String> = columns
        .iter()
        .cloned()
        .chain(METRICS.iter().map(|(m, _)| m.to_string()))
        .collect();
    let mut fields = vec![Arc::new(
        Type::primitive_type_builder("run", Physical::INT64)
            .with_repetition(Repetition::REQUIRED)
            .build()
            .map_err(pq)?,
    )];
    for n in &names {
        fields.push(Arc::new(
            Type::primitive_type_builder(n, Physical::DOUBLE)
                .with_repetition(Repetition::REQUIRED)
                .build()
                .map_err(pq)?,
        ));
    }
    let schema = Arc::new(
        Type::group_type_builder("sweep")
            .with_fields(fields)
            .build()
            .map_err(pq)?,
    );
    let props = Arc::new(
        WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::default()))
            .set_created_by(format!("beamtwin {}", env!("CARGO_PKG_VERSION")))
            .build(),
    );
    let tmp = path.with_extension("parquet.part");
    let file = std::fs::File::create(&tmp).map_err(|e| io(&tmp, e))?;
    let mut w = SerializedFileWriter::new(file, schema, props).map_err(pq)?;
    let mut rg = w.next_row_group().map_err(pq)?;
    let runs: Vec<i64> = sorted.iter().map(|r| r.index as i64).collect();
    let mut k = 0usize;
    while let Some(mut col) = rg.next_column().map_err(pq)? {
        if k == 0 {
            col.typed::<Int64Type>()
                .write_batch(&runs, None, None)
                .map_err(pq)?;
        } else {
            let j = k - 1;
            let v: Vec<f64> = sorted
                .iter()
                .map(|r| {
                    if j < r.values.len() {
                        r.values[j]
                    } else {
                        r.metrics[j - r.values.len()]
                    }
                })
                .collect();
            col.typed::<DoubleType>()
                .write_batch(&v, None, None)
                .map_err(pq)?;
        }
        col.close().map_err(pq)?;
        k += 1;
    }
    rg.close().map_err(pq)?;
    w.close().map_err(pq)?;
    std::fs::rename(&tmp, path).map_err(|e| io(path, e))
}
