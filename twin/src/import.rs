//! `beamtwin import`: a CSV from any DAQ logger → a run log with the same MCAP schema as twin and
//! hardware runs. Columns are mapped by name (`--map time=t_s,accel_v=ai0,pzt_v=ai1,dac_v=ao0`),
//! time units and channel scales are converted (volts, raw counts of a bipolar converter, or any
//! factor), and the samples are resampled by linear interpolation onto a uniform grid at the
//! file's mean sample period (other rates than 500 Hz and non-uniform time stamps are fine).
//! The source, the map and the resampling are recorded in the log's metadata.

use std::collections::BTreeMap;
use std::path::Path;

use hw::log::{DaqCommand, DaqSample, Recorder, RunMeta};

use crate::error::TwinError;

/// Which CSV column feeds which channel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ColumnMap {
    /// Time column.
    pub time: String,
    /// Accelerometer channel column.
    pub accel_v: String,
    /// PZT-sensor channel column.
    pub pzt_v: String,
    /// Actuator command column (optional).
    pub dac_v: Option<String>,
}

fn bad(key: &str, message: impl Into<String>) -> TwinError {
    TwinError::Config {
        key: key.into(),
        message: message.into(),
    }
}

/// An argument of the call (not a file key) is wrong.
fn arg(name: &'static str, message: impl Into<String>) -> TwinError {
    TwinError::Argument {
        name,
        message: message.into(),
    }
}

/// A key-checking helper's error, re-attributed to the call's argument `name`.
fn as_arg(name: &'static str) -> impl Fn(TwinError) -> TwinError {
    move |e| match e {
        TwinError::Config { message, .. } => arg(name, message),
        other => other,
    }
}

impl ColumnMap {
    /// Parse `time=t_s,accel_v=ai0,pzt_v=ai1[,dac_v=ao0]`.
    pub fn parse(spec: &str) -> Result<Self, TwinError> {
        let mut m = BTreeMap::new();
        for part in spec.split(',').filter(|p| !p.is_empty()) {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| arg("map", format!("`{part}`: expected channel=column")))?;
            if !["time", "accel_v", "pzt_v", "dac_v"].contains(&k) {
                return Err(arg(
                    "map",
                    format!("`{k}`: channels are time, accel_v, pzt_v, dac_v"),
                ));
            }
            if m.insert(k.to_string(), v.to_string()).is_some() {
                return Err(arg(
                    "map",
                    format!("`{k}` is mapped twice: give each channel one column"),
                ));
            }
        }
        let need = |k: &str| {
            m.get(k)
                .cloned()
                .ok_or_else(|| arg("map", format!("missing `{k}=COLUMN`")))
        };
        Ok(ColumnMap {
            time: need("time")?,
            accel_v: need("accel_v")?,
            pzt_v: need("pzt_v")?,
            dac_v: m.get("dac_v").cloned(),
        })
    }
}

/// How a column's numbers become volts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scale {
    /// value × factor.
    Factor(f64),
    /// Raw codes of a bipolar offset-binary converter: `bits`, ±`range_v`.
    Counts {
        /// Resolution.
        bits: u32,
        /// Full scale.
        range_v: f64,
    },
}

impl Scale {
    /// Parse `1.0` (a factor) or `counts:12:10` (12-bit codes over ±10 V).
    pub fn parse(key: &str, spec: &str) -> Result<Self, TwinError> {
        if let Some(rest) = spec.strip_prefix("counts:") {
            let (b, r) = rest
                .split_once(':')
                .ok_or_else(|| bad(key, format!("`{spec}`: expected counts:BITS:RANGE_V")))?;
            let bits: u32 = b
                .parse()
                .map_err(|_| bad(key, format!("`{b}` is not a bit count")))?;
            let range_v: f64 = r
                .parse()
                .map_err(|_| bad(key, format!("`{r}` is not a range")))?;
            if !((1..=32).contains(&bits) && range_v.is_finite() && range_v > 0.0) {
                return Err(bad(key, format!("`{spec}`: bits 1..=32, range > 0")));
            }
            return Ok(Scale::Counts { bits, range_v });
        }
        let f: f64 = spec
            .parse()
            .map_err(|_| bad(key, format!("`{spec}`: a factor or counts:BITS:RANGE_V")))?;
        if !f.is_finite() {
            return Err(bad(key, "the factor must be finite"));
        }
        Ok(Scale::Factor(f))
    }

    fn apply(&self, x: f64) -> f64 {
        match *self {
            Scale::Factor(f) => x * f,
            Scale::Counts { bits, range_v } => {
                let max = ((1u64 << bits) - 1) as f64;
                -range_v + x * 2.0 * range_v / max
            }
        }
    }
}

/// Import settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportSpec {
    /// Column map.
    pub map: ColumnMap,
    /// Seconds per time unit (1 for s, 1e-3 for ms, 1e-6 for µs).
    pub time_unit_s: f64,
    /// Scales of accel, pzt, dac.
    pub scales: [Scale; 3],
    /// Excitation label for the log (`tap`, `sine:16.41`, … ; identify reads it).
    pub excitation: String,
}

/// A time unit name → seconds per unit.
fn time_unit(key: &str, u: &str) -> Result<f64, TwinError> {
    match u {
        "s" => Ok(1.0),
        "ms" => Ok(1e-3),
        "us" => Ok(1e-6),
        other => Err(bad(key, format!("`{other}`: use s, ms or us"))),
    }
}

fn channel_index(key: &str, ch: &str) -> Result<usize, TwinError> {
    match ch {
        "accel_v" => Ok(0),
        "pzt_v" => Ok(1),
        "dac_v" => Ok(2),
        other => Err(bad(
            key,
            format!("`{other}`: channels are accel_v, pzt_v, dac_v"),
        )),
    }
}

/// The small TOML an import can be described by (`--map FILE.toml`).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ImportFile {
    map: MapTable,
    #[serde(default)]
    time_unit: Option<String>,
    #[serde(default)]
    scale: BTreeMap<String, String>,
    #[serde(default)]
    excitation: Option<String>,
}

#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MapTable {
    time: String,
    accel_v: String,
    pzt_v: String,
    #[serde(default)]
    dac_v: Option<String>,
}

impl ImportSpec {
    /// A spec from an import TOML:
    ///
    /// ```toml
    /// time_unit = "ms"                 # s, ms or us (default s)
    /// excitation = "tap:0.01"          # for identify (default unknown)
    /// [map]
    /// time = "t_ms"
    /// accel_v = "ai0"
    /// pzt_v = "ai1"
    /// dac_v = "ao0"                    # optional
    /// [scale]
    /// pzt_v = "counts:12:10"           # or a factor, "1.0"
    /// ```
    pub fn from_toml_str(text: &str) -> Result<Self, TwinError> {
        let f: ImportFile = toml::from_str(text)
            .map_err(|e| crate::config::parse_error(text, e.span(), e.message().to_string()))?;
        let mut scales = [Scale::Factor(1.0); 3];
        for (ch, v) in &f.scale {
            let key = format!("scale.{ch}");
            scales[channel_index(&key, ch)?] = Scale::parse(&key, v)?;
        }
        Ok(ImportSpec {
            map: ColumnMap {
                time: f.map.time,
                accel_v: f.map.accel_v,
                pzt_v: f.map.pzt_v,
                dac_v: f.map.dac_v,
            },
            time_unit_s: time_unit("time_unit", f.time_unit.as_deref().unwrap_or("s"))?,
            scales,
            excitation: match f.excitation {
                Some(e) => {
                    check_excitation(&e).map_err(|m| bad("excitation", m))?;
                    e
                }
                None => "unknown".into(),
            },
        })
    }

    /// The spec from the command line: `map` is `time=COL,…` or a path to an import TOML; the
    /// other options, where given, override the file's.
    pub fn from_args(
        map: &str,
        time_unit_name: Option<&str>,
        scale: &[String],
        excitation: Option<&str>,
    ) -> Result<Self, TwinError> {
        let mut spec = if map.ends_with(".toml") {
            let text = hw::files::read_input_text(Path::new(map), hw::files::InputKind::Toml)?;
            Self::from_toml_str(&text).map_err(|e| TwinError::Context {
                context: format!("--map {map}"),
                source: Box::new(e),
            })?
        } else {
            ImportSpec {
                map: ColumnMap::parse(map)?,
                time_unit_s: 1.0,
                scales: [Scale::Factor(1.0); 3],
                excitation: "unknown".into(),
            }
        };
        if let Some(u) = time_unit_name {
            spec.time_unit_s = time_unit("time_unit", u).map_err(as_arg("time_unit"))?;
        }
        for sc in scale {
            let (ch, v) = sc
                .split_once('=')
                .ok_or_else(|| arg("scale", format!("`{sc}`: expected CHANNEL=SCALE")))?;
            spec.scales[channel_index("scale", ch).map_err(as_arg("scale"))?] =
                Scale::parse("scale", v).map_err(as_arg("scale"))?;
        }
        if let Some(e) = excitation {
            check_excitation(e).map_err(|m| arg("import_excitation", m))?;
            spec.excitation = e.into();
        }
        Ok(spec)
    }
}

/// An imported log's excitation label: `unknown`, or what `--excite` takes, parsed and bounded
/// by the same parser (#24 item 11: `sine:99999`, `sine:-16.41`, `nan` were taken, and identify
/// reported a mode at 99 999 Hz); the Nyquist bound of the record's rate is checked on import.
fn check_excitation(label: &str) -> Result<crate::model::Excitation, String> {
    let defaults = crate::config::BeamConfig::qiu2009().excitation;
    if label == "unknown" {
        return Ok(crate::model::Excitation::None);
    }
    crate::model::Excitation::parse(label, &defaults).map_err(|e| match e {
        TwinError::Argument { message, .. } => format!("{message} (or `unknown`)"),
        other => other.to_string(),
    })
}

/// An argument error's message alone.
fn inner(e: &TwinError) -> String {
    match e {
        TwinError::Argument { message, .. } => message.clone(),
        other => other.to_string(),
    }
}

/// A CSV's error at `line` (the file is named by [`import_csv`]).
fn csv_err(line: u64, message: impl Into<String>) -> TwinError {
    TwinError::Csv {
        path: "the CSV".into(),
        line: line as usize,
        message: message.into(),
    }
}

/// A cell as an error shows it: at most 40 characters (#24 item 10: a 2 GB cell printed a
/// 2 GB error line).
fn shown(cell: &str) -> String {
    let mut out: String = cell.chars().take(40).collect();
    if out.len() < cell.len() {
        out += "…";
    }
    out
}

/// The longest CSV line read (bytes): a DAQ row is a few hundred; a longer one is not a row
/// (a file of NUL bytes, a binary file), refused before the CSV reader holds it whole.
pub const MAX_CSV_LINE_BYTES: usize = 64 << 10;

/// What the import did.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportReport {
    /// Rows read.
    pub rows: usize,
    /// Samples written (after resampling).
    pub samples: usize,
    /// The uniform sample period used (the rows' mean).
    pub sample_period_s: f64,
    /// Largest deviation of a row's time from the uniform grid (s).
    pub max_time_jitter_s: f64,
}

/// Parsed rows: time, accel, pzt, dac.
type Rows = Vec<[f64; 4]>;

/// Parse CSV text into rows of (time s, accel V, PZT V, drive V) with the spec's map and scales
/// (I/O-free; [`import_csv`] reads the file and writes the log). Errors name the line.
pub fn parse_csv(text: &str, spec: &ImportSpec) -> Result<Vec<[f64; 4]>, TwinError> {
    if let Some((k, len)) = text
        .split('\n')
        .map(str::len)
        .enumerate()
        .find(|(_, len)| *len > MAX_CSV_LINE_BYTES)
    {
        return Err(csv_err(
            k as u64 + 1,
            format!(
                "{} bytes long; a CSV line is read only up to {} (not a DAQ logger's CSV?)",
                len,
                hw::files::bytes_text(MAX_CSV_LINE_BYTES as u64)
            ),
        ));
    }
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .map_err(|e| csv_err(1, e.to_string()))?
        .clone();
    let col = |name: &str| {
        headers.iter().position(|h| h == name).ok_or_else(|| {
            let names: Vec<String> = headers.iter().take(20).map(shown).collect();
            let more = if headers.len() > 20 { ", …" } else { "" };
            csv_err(
                1,
                format!(
                    "no column `{}` (columns: {}{more})",
                    shown(name),
                    names.join(", ")
                ),
            )
        })
    };
    let ci = [
        col(&spec.map.time)?,
        col(&spec.map.accel_v)?,
        col(&spec.map.pzt_v)?,
    ];
    let cd = spec.map.dac_v.as_deref().map(col).transpose()?;
    let mut rows = Vec::new();
    let mut lines = Vec::new();
    let mut last_t = f64::NEG_INFINITY;
    let mut last_line = 1;
    for rec in rdr.records() {
        let rec = rec.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            csv_err(line, shown(&e.to_string()))
        })?;
        let line = rec.position().map_or(0, |p| p.line());
        last_line = line;
        let num = |i: usize, name: &str| -> Result<f64, TwinError> {
            let cell = rec.get(i).unwrap_or("");
            cell.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    csv_err(
                        line,
                        format!("column `{name}`: `{}` is not a number", shown(cell)),
                    )
                })
        };
        let t = num(ci[0], &spec.map.time)? * spec.time_unit_s;
        if !(t.is_finite() && t.abs() <= MAX_TIME_S) {
            return Err(csv_err(
                line,
                format!(
                    "column `{}`: the time {t:e} s is not finite or beyond ±{MAX_TIME_S:e} s (is the time column's unit right? `--time-unit`)",
                    spec.map.time
                ),
            ));
        }
        if t <= last_t {
            return Err(csv_err(
                line,
                format!("time goes backwards or repeats ({t} s after {last_t} s)"),
            ));
        }
        last_t = t;
        let a = spec.scales[0].apply(num(ci[1], &spec.map.accel_v)?);
        let p = spec.scales[1].apply(num(ci[2], &spec.map.pzt_v)?);
        let d = match (cd, &spec.map.dac_v) {
            (Some(i), Some(n)) => spec.scales[2].apply(num(i, n)?),
            _ => 0.0,
        };
        // Every channel, the drive too (#24 item 7: a `dac_v` of 1e308 became ∞, then `null`
        // in the log, which no command read).
        let mut checked = vec![(a, &spec.map.accel_v), (p, &spec.map.pzt_v)];
        if let Some(n) = &spec.map.dac_v {
            checked.push((d, n));
        }
        for (v, name) in checked {
            if v.is_nan() || v.abs() > MAX_SIGNAL_V {
                return Err(csv_err(
                    line,
                    format!(
                        "column `{name}`: {v} V is beyond ±{MAX_SIGNAL_V} V (no DAQ channel reads \
                         or drives that: a corrupt value, or a wrong --scale)"
                    ),
                ));
            }
        }
        rows.push([t, a, p, d]);
        lines.push(line);
    }
    if rows.len() < 3 {
        return Err(csv_err(
            last_line,
            format!("{} data rows; need at least 3", rows.len()),
        ));
    }
    // A gap (one time stamp jumping far ahead) would stretch the resampled grid over the whole
    // record: refuse it, naming the line.
    let mut steps: Vec<f64> = rows.windows(2).map(|w| w[1][0] - w[0][0]).collect();
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    if !(MIN_PERIOD_S..=MAX_PERIOD_S).contains(&median) {
        return Err(csv_err(
            lines[1],
            format!(
                "the time stamps step {median:e} s: a DAQ record is sampled every {MIN_PERIOD_S:e}                  to {MAX_PERIOD_S} s (is the time column's unit right? `--time-unit`)"
            ),
        ));
    }
    for (k, w) in rows.windows(2).enumerate() {
        let step = w[1][0] - w[0][0];
        if step > MAX_GAP_PERIODS * median {
            return Err(csv_err(
                lines[k + 1],
                format!(
                    "time jumps {step} s after {} s ({:.0}× the median period {median} \
                     s): a gap in the record; split the file at this line",
                    w[0][0],
                    step / median
                ),
            ));
        }
    }
    Ok(rows)
}

/// The largest |value| an input channel may hold after scaling (V): the A/D reads ±10 V, the
/// amplifier drives ±260 V; beyond a kilovolt a value is corrupt (#16 item 6: 1e308 was taken).
pub const MAX_SIGNAL_V: f64 = 1e3;
/// The largest step between time stamps, in median periods, before it is a gap (#16 item 6:
/// a jump of 1e6 s resampled a whole record at a 100 s period).
pub const MAX_GAP_PERIODS: f64 = 10.0;
/// The largest time stamp taken (s): 1e12 s is 31 700 years, beyond any clock's epoch.
const MAX_TIME_S: f64 = 1e12;
/// The shortest and longest sample period a record may have (s): 1 MHz to 1 Hz.
const MIN_PERIOD_S: f64 = 1e-6;
/// See [`MIN_PERIOD_S`].
const MAX_PERIOD_S: f64 = 1.0;

/// Linear resampling of the rows onto t0 + k·dt.
fn resample(rows: &Rows, dt: f64) -> Vec<[f64; 4]> {
    let t0 = rows[0][0];
    // dt is the rows' mean period, so the grid ends on the last row: as many samples as rows
    // (#24 item 14: `floor` of a quotient rounded below N − 1 dropped the last row).
    let n = rows.len();
    let mut out = Vec::with_capacity(n);
    let mut j = 0;
    for k in 0..n {
        let t = t0 + k as f64 * dt;
        while j + 2 < rows.len() && rows[j + 1][0] < t {
            j += 1;
        }
        let (a, b) = (rows[j], rows[(j + 1).min(rows.len() - 1)]);
        let f = if b[0] > a[0] {
            ((t - a[0]) / (b[0] - a[0])).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push([
            t - t0,
            a[1] + f * (b[1] - a[1]),
            a[2] + f * (b[2] - a[2]),
            a[3] + f * (b[3] - a[3]),
        ]);
    }
    out
}

/// Import `csv_path` into the MCAP log `out`.
pub fn import_csv(
    csv_path: &Path,
    out: &Path,
    spec: &ImportSpec,
) -> Result<ImportReport, TwinError> {
    // The one way to open an input: a regular file, at most 64 MiB.
    let text = hw::files::read_input_text(csv_path, hw::files::InputKind::Csv)?;
    let rows = parse_csv(&text, spec).map_err(|e| match e {
        TwinError::Csv { line, message, .. } => TwinError::Csv {
            path: csv_path.display().to_string(),
            line,
            message,
        },
        other => other,
    })?;
    // The mean period: time-stamp jitter of a uniform clock averages out (a median would pick
    // one side of a periodic jitter pattern).
    let dt = (rows[rows.len() - 1][0] - rows[0][0]) / (rows.len() - 1) as f64;
    let t0 = rows[0][0];
    let jitter = rows
        .iter()
        .map(|r| {
            let k = ((r[0] - t0) / dt).round();
            (r[0] - t0 - k * dt).abs()
        })
        .fold(0.0, f64::max);
    let samples = resample(&rows, dt);
    if let Ok(e) = check_excitation(&spec.excitation) {
        e.check_for_rig(f64::INFINITY, dt).map_err(|e| {
            arg(
                "import_excitation",
                format!("`{}` for this CSV: {}", spec.excitation, inner(&e)),
            )
        })?;
    }
    let meta = RunMeta {
        beamtwin_version: env!("CARGO_PKG_VERSION").into(),
        backend: format!("import:{}", csv_path.display()),
        law: "imported".into(),
        excitation: spec.excitation.clone(),
        sample_period_s: dt,
        seed: 0,
        rig_toml: String::new(),
        controller_toml: String::new(),
    };
    let mut rec = Recorder::create(out, &meta)?;
    let mut md = BTreeMap::new();
    md.insert("source".into(), csv_path.display().to_string());
    md.insert(
        "map".into(),
        format!(
            "time={},accel_v={},pzt_v={}{}",
            spec.map.time,
            spec.map.accel_v,
            spec.map.pzt_v,
            spec.map
                .dac_v
                .as_ref()
                .map_or(String::new(), |d| format!(",dac_v={d}"))
        ),
    );
    md.insert("rows".into(), rows.len().to_string());
    md.insert(
        "resampling".into(),
        format!("linear onto a uniform {dt} s grid (the rows' mean period); largest row offset {jitter:.3e} s"),
    );
    rec.metadata("beamtwin.import", md)?;
    for s in &samples {
        rec.sample(&DaqSample {
            t_s: s[0],
            accel_v: s[1],
            pzt_sensor_v: s[2],
            tip_accel_mps2: None,
            tip_deflection_m: None,
            dac_held_v: None,
            device_seq: None,
        })?;
        rec.command(&DaqCommand {
            t_s: s[0],
            dac_v: s[3],
            amp_v: None,
            generator_v: None,
        })?;
    }
    rec.finish()?;
    Ok(ImportReport {
        rows: rows.len(),
        samples: samples.len(),
        sample_period_s: dt,
        max_time_jitter_s: jitter,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> ImportSpec {
        ImportSpec {
            map: ColumnMap::parse("time=t,accel_v=ai0,pzt_v=ai1,dac_v=ao0").unwrap(),
            time_unit_s: 1e-3,
            scales: [
                Scale::Factor(1.0),
                Scale::parse("pzt", "counts:12:10").unwrap(),
                Scale::Factor(2.0),
            ],
            excitation: "tap".into(),
        }
    }

    fn err(text: &str) -> String {
        parse_csv(text, &spec()).unwrap_err().to_string()
    }

    #[test]
    fn time_stamps_no_clock_gives_are_refused_naming_the_line() {
        // A 1e290 s period (or 1e300 s stamps) was imported as a record at 1e-290 Hz.
        let rows = |t: &dyn Fn(usize) -> f64| {
            let mut s = String::from("t,ai0,ai1,ao0\n");
            for k in 0..10 {
                s += &format!("{:e},1,1,1\n", t(k));
            }
            s
        };
        let e = err(&rows(&|k| 1e300 + k as f64 * 1e290));
        assert!(e.contains("line 2") && e.contains("beyond ±1e12 s"), "{e}");
        let e = err(&rows(&|k| k as f64 * 5e6)); // 5e6 ms = 5 000 s per sample
        assert!(e.contains("line 3") && e.contains("step 5e3 s"), "{e}");
        let e = err(&rows(&|k| k as f64 * 1e-7)); // 0.1 ns per sample
        assert!(e.contains("step 1e-10 s"), "{e}");
        assert!(parse_csv(&rows(&|k| 1.7e12 + 2.0 * k as f64), &spec()).is_ok());
    }

    #[test]
    fn a_channel_mapped_twice_is_refused_naming_it() {
        let e = ColumnMap::parse("time=t,accel_v=a,pzt_v=p,accel_v=b")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`accel_v` is mapped twice") && e.contains("map"),
            "{e}"
        );
        assert!(ColumnMap::parse("time=t,accel_v=a,pzt_v=p").is_ok());
    }

    #[test]
    fn a_gap_in_the_time_stamps_and_a_corrupt_value_are_refused_naming_the_line() {
        // #16 item 6: one time stamp 1e6 s ahead resampled the whole record at a 100 s period;
        // a value of 1e308 was accepted and broke compare later.
        let e =
            err("t,ai0,ai1,ao0\n0,1,1,1\n1,1,1,1\n2,1,1,1\n1000000003,1,1,1\n1000000004,1,1,1\n");
        assert!(e.contains("line 5") && e.contains("gap"), "{e}");
        let e = err("t,ai0,ai1,ao0\n0,1,1,1\n1,1e308,1,1\n2,1,1,1\n");
        assert!(
            e.contains("line 3") && e.contains("`ai0`") && e.contains("beyond"),
            "{e}"
        );
        // Jitter and a few missing samples are not a gap.
        assert!(parse_csv(
            "t,ai0,ai1,ao0\n0,1,1,1\n1,1,1,1\n2.2,1,1,1\n3,1,1,1\n6,1,1,1\n7,1,1,1\n",
            &spec()
        )
        .is_ok());
    }

    #[test]
    fn units_counts_and_factors_convert_and_bad_rows_name_their_line() {
        let rows = parse_csv(
            "t,ai0,ai1,ao0\n0,1.5,0,1\n1,2.5,4095,2\n2,0,2047.5,3\n",
            &spec(),
        )
        .unwrap();
        assert_eq!(rows[1][0], 0.001);
        assert_eq!(rows[1][1], 2.5);
        assert!((rows[0][2] + 10.0).abs() < 1e-12 && (rows[1][2] - 10.0).abs() < 1e-12);
        assert!(rows[2][2].abs() < 1e-12);
        assert_eq!(rows[2][3], 6.0);
        assert!(err("t,ai0,ao0\n0,1,1\n").contains("no column `ai1`"));
        let e = err("t,ai0,ai1,ao0\n0,1,1,1\n1,x,1,1\n2,1,1,1\n");
        assert!(e.contains("line 3") && e.contains("`x`"), "{e}");
        let e = err("t,ai0,ai1,ao0\n0,1,1,1\n2,1,1,1\n1,1,1,1\n");
        assert!(e.contains("line 4") && e.contains("backwards"), "{e}");
        assert!(ColumnMap::parse("time=t,accel_v=a")
            .unwrap_err()
            .to_string()
            .contains("pzt_v"));
        assert!(Scale::parse("k", "counts:12").is_err());
    }

    #[test]
    fn an_import_toml_gives_the_same_spec_as_the_flags_and_bad_keys_are_named() {
        let file = ImportSpec::from_toml_str(
            "time_unit = \"ms\"\nexcitation = \"tap\"\n[map]\ntime = \"t\"\naccel_v = \"ai0\"\npzt_v = \"ai1\"\ndac_v = \"ao0\"\n[scale]\npzt_v = \"counts:12:10\"\ndac_v = \"2.0\"\n",
        )
        .unwrap();
        assert_eq!(file, spec());
        let flags = ImportSpec::from_args(
            "time=t,accel_v=ai0,pzt_v=ai1,dac_v=ao0",
            Some("ms"),
            &["pzt_v=counts:12:10".into(), "dac_v=2.0".into()],
            Some("tap"),
        )
        .unwrap();
        assert_eq!(flags, spec());
        let e = ImportSpec::from_toml_str(
            "[map]\ntime = \"t\"\naccel_v = \"a\"\npzt_v = \"p\"\n[scale]\nforce = \"1\"\n",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("scale.force"), "{e}");
        let e = ImportSpec::from_toml_str("[map]\ntime = \"t\"\naccel_v = \"a\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("pzt_v"), "{e}");
        assert!(
            ImportSpec::from_args("time=t,accel_v=a,pzt_v=p", Some("h"), &[], None)
                .unwrap_err()
                .to_string()
                .contains("time_unit")
        );
    }

    #[test]
    fn non_uniform_time_stamps_resample_onto_the_mean_grid() {
        // A 5 Hz sine sampled at 1 kHz with ±0.2 ms of time-stamp jitter.
        let rows: Rows = (0..2000)
            .map(|k| {
                let t = k as f64 * 1e-3 + 2e-4 * ((k * 7919) % 5) as f64 / 4.0 - 1e-4;
                let y = (2.0 * std::f64::consts::PI * 5.0 * t).sin();
                [t, y, 0.0, 0.0]
            })
            .collect();
        let out = resample(&rows, 1e-3);
        for s in &out[10..out.len() - 10] {
            let t = s[0] + rows[0][0];
            let want = (2.0 * std::f64::consts::PI * 5.0 * t).sin();
            assert!((s[1] - want).abs() < 2e-3, "t {t}: {} vs {want}", s[1]);
        }
    }
}
