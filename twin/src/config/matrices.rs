//! A state-space law's matrix file (`[state_space] matrices = "FILE"`, #25 item 1), read for
//! the controller resolver: JSON as MATLAB's `jsonencode(struct('A',A,'B',B,'C',C,'D',D,'Ts',T))`
//! and Python's `json.dump` write it, or NumPy's `np.savez(f, A=…, B=…, C=…, D=…, Ts=…)`
//! (npyz reads each member; the zip crate opens the archive). Keys `A`, `B`, `C`, `D` (rows),
//! `Ts` (s) and an optional `inputs` (names). MATLAB writes a vector as a flat array and a 1×1
//! as a bare number, NumPy may hold 1-D vectors and 0-d scalars: each is shaped from n (A's
//! order) and m (the number of inputs). Only a regular file of at most
//! [`MAX_MATRIX_FILE_BYTES`] is read; every error names its key.

use std::io::Read;
use std::path::Path;

use controller::state_space::parse_inputs;

use crate::error::TwinError;

/// The largest matrix file read (bytes): an order-200 law is 0.3 MiB as `.npz`, ~1 MiB as JSON.
pub const MAX_MATRIX_FILE_BYTES: u64 = 8 * 1024 * 1024;

fn err(key: &str, message: impl Into<String>) -> TwinError {
    TwinError::Config {
        key: key.into(),
        message: message.into(),
    }
}

const FILE_KEY: &str = "state_space.matrices";

/// A matrix as read: its dimensions (0, 1 or 2 of them) and its entries, row-major.
#[derive(Debug, Clone, PartialEq)]
struct Raw {
    dims: Vec<usize>,
    data: Vec<f64>,
}

/// What a matrix file holds.
#[derive(Debug, Default)]
struct MatrixFile {
    a: Option<Raw>,
    b: Option<Raw>,
    c: Option<Raw>,
    d: Option<Raw>,
    ts_s: Option<f64>,
    inputs: Option<Vec<String>>,
}

/// `text` with a `[state_space] matrices = "FILE"` (relative to `dir`) read and replaced by the
/// inline `a`, `b`, `c`, `d` (and `ts_s`, `inputs` from the file where the TOML has none);
/// `text` unchanged when it names no matrix file, or when it does not parse (the controller
/// crate then reports the located error).
pub fn inline_matrices(text: &str, dir: &Path) -> Result<String, TwinError> {
    let Ok(mut table) = text.parse::<toml::Table>() else {
        return Ok(text.to_string());
    };
    let Some(toml::Value::Table(ss)) = table.get_mut("state_space") else {
        return Ok(text.to_string());
    };
    let Some(toml::Value::String(name)) = ss.get("matrices").cloned() else {
        return Ok(text.to_string());
    };
    if ["a", "b", "c", "d"].iter().any(|k| ss.contains_key(*k)) {
        // Both: the law refuses it, naming `state_space.matrices`.
        return Ok(text.to_string());
    }
    let path = dir.join(&name);
    let bytes = read_capped(&path, &name)?;
    let lower = name.to_ascii_lowercase();
    let file = if lower.ends_with(".json") {
        from_json(&bytes, &name)?
    } else if lower.ends_with(".npz") {
        from_npz(&bytes, &name)?
    } else {
        return Err(err(
            FILE_KEY,
            format!("`{name}`: a matrix file is .json or .npz"),
        ));
    };
    // Inputs and period: the TOML's and the file's must agree where both are given.
    let toml_inputs: Option<Vec<String>> = match ss.get("inputs") {
        None => None,
        Some(v) => Some(
            v.clone()
                .try_into()
                .map_err(|_| err("state_space.inputs", "expected a list of names"))?,
        ),
    };
    let inputs = match (toml_inputs, file.inputs) {
        (Some(t), Some(f)) if t != f => {
            return Err(err(
                "state_space.inputs",
                format!("{t:?} here, {f:?} in `{name}`: they must agree"),
            ))
        }
        (Some(t), _) => t,
        (None, Some(f)) => f,
        (None, None) => {
            return Err(err(
                "state_space.inputs",
                "missing: name the law's inputs (accel_v, pzt_sensor_v, or both) here or in \
                 the matrix file",
            ))
        }
    };
    let m = parse_inputs(&inputs)
        .map_err(|e| err("state_space.inputs", e.to_string()))?
        .len();
    let toml_ts = match ss.get("ts_s") {
        None => None,
        Some(toml::Value::Float(f)) => Some(*f),
        Some(toml::Value::Integer(i)) => Some(*i as f64),
        Some(v) => {
            return Err(err(
                "state_space.ts_s",
                format!("expected seconds, got {v}"),
            ))
        }
    };
    let ts = match (toml_ts, file.ts_s) {
        (Some(t), Some(f)) if (t - f).abs() > 1e-12 * t.abs().max(f.abs()) => {
            return Err(err(
                "state_space.ts_s",
                format!("{t} s here, Ts = {f} s in `{name}`: they must agree"),
            ))
        }
        (Some(t), _) => t,
        (None, Some(f)) => f,
        (None, None) => {
            return Err(err(
                "state_space.ts_s",
                format!("missing: give ts_s here or Ts in `{name}`"),
            ))
        }
    };
    let a = file.a.ok_or_else(|| missing("A", &name))?;
    let n = order_of(&a, &name)?;
    if n > controller::MAX_STATE_SPACE_ORDER {
        return Err(err(
            "state_space.a",
            format!(
                "A in `{name}`: order {n} exceeds the largest accepted, {}",
                controller::MAX_STATE_SPACE_ORDER
            ),
        ));
    }
    let shaped = [
        ("a", "A", a, n, n),
        ("b", "B", file.b.ok_or_else(|| missing("B", &name))?, n, m),
        ("c", "C", file.c.ok_or_else(|| missing("C", &name))?, 1, n),
        ("d", "D", file.d.ok_or_else(|| missing("D", &name))?, 1, m),
    ];
    let mut rows_of = Vec::new();
    for (key, big, raw, r, c) in shaped {
        rows_of.push((key, shape(&raw, r, c, key, big, &name, n, m)?));
    }
    ss.remove("matrices");
    ss.insert(
        "inputs".into(),
        toml::Value::try_from(&inputs).map_err(ser)?,
    );
    ss.insert("ts_s".into(), toml::Value::Float(ts));
    for (key, rows) in rows_of {
        ss.insert(key.into(), toml::Value::try_from(&rows).map_err(ser)?);
    }
    toml::to_string(&table).map_err(ser)
}

fn ser(e: impl std::fmt::Display) -> TwinError {
    TwinError::Serialize(e.to_string())
}

fn missing(big: &str, name: &str) -> TwinError {
    err(
        &format!("state_space.{}", big.to_ascii_lowercase()),
        format!("`{name}` has no {big}"),
    )
}

/// Read at most [`MAX_MATRIX_FILE_BYTES`] of a regular file.
fn read_capped(path: &Path, name: &str) -> Result<Vec<u8>, TwinError> {
    let meta = std::fs::metadata(path)
        .map_err(|e| err(FILE_KEY, format!("`{name}` ({}): {e}", path.display())))?;
    if !meta.is_file() {
        return Err(err(FILE_KEY, format!("`{name}` is not a regular file")));
    }
    let too_big = || {
        err(
            FILE_KEY,
            format!(
                "`{name}` is larger than {} MiB: not a controller's matrices",
                MAX_MATRIX_FILE_BYTES / (1024 * 1024)
            ),
        )
    };
    if meta.len() > MAX_MATRIX_FILE_BYTES {
        return Err(too_big());
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_MATRIX_FILE_BYTES + 1).read_to_end(&mut bytes))
        .map_err(|e| err(FILE_KEY, format!("`{name}`: {e}")))?;
    if bytes.len() as u64 > MAX_MATRIX_FILE_BYTES {
        return Err(too_big());
    }
    Ok(bytes)
}

/// n from A: a bare number is 1×1, `[]` is 0×0, rows are n×n.
fn order_of(a: &Raw, name: &str) -> Result<usize, TwinError> {
    match a.dims.as_slice() {
        [] => Ok(1),
        [0] => Ok(0),
        [1] => Ok(1),
        [r, c] if r == c => Ok(*r),
        dims => Err(err(
            "state_space.a",
            format!("A in `{name}` is {}: it must be square (n×n)", shown(dims)),
        )),
    }
}

fn shown(dims: &[usize]) -> String {
    match dims {
        [] => "a scalar".into(),
        [k] => format!("a vector of {k}"),
        d => d
            .iter()
            .map(|k| k.to_string())
            .collect::<Vec<_>>()
            .join("×"),
    }
}

/// `raw` as `rows`×`cols` rows: a 2-D matrix of exactly that shape, or (as MATLAB and NumPy
/// write them) a vector of rows·cols entries where rows or cols is 1, or a scalar for 1×1.
#[allow(clippy::too_many_arguments)]
fn shape(
    raw: &Raw,
    rows: usize,
    cols: usize,
    key: &str,
    big: &str,
    name: &str,
    n: usize,
    m: usize,
) -> Result<Vec<Vec<f64>>, TwinError> {
    let key = format!("state_space.{key}");
    let fits = match raw.dims.as_slice() {
        [] => rows * cols == 1,
        [k] => *k == rows * cols && (rows <= 1 || cols <= 1),
        [r, c] => (*r, *c) == (rows, cols) || (rows * cols == 0 && r * c == 0),
        _ => false,
    };
    if !fits {
        let why = match big {
            "A" => format!("A must be {n}×{n}"),
            "B" => format!("A is {n}×{n} and there are {m} inputs: B must be {n}×{m}"),
            "C" => format!("C must be 1×{n} (one output, dac_v; A is {n}×{n})"),
            _ => format!("D must be 1×{m} (one output; {m} inputs)"),
        };
        let has = match raw.dims.as_slice() {
            [r, _] if *r != rows => format!("has {r} rows"),
            dims => format!("is {}", shown(dims)),
        };
        return Err(err(&key, format!("{big} in `{name}` {has}, {why}")));
    }
    if let Some(i) = raw.data.iter().position(|v| !v.is_finite()) {
        // A non-empty matrix has cols > 0.
        let (r, c) = (
            i.checked_div(cols).unwrap_or(0),
            i.checked_rem(cols).unwrap_or(0),
        );
        return Err(err(
            &key,
            format!(
                "{big} in `{name}`: entry ({r}, {c}) is {} (null in JSON is MATLAB's NaN): \
                 every entry must be finite",
                raw.data[i]
            ),
        ));
    }
    Ok((0..rows)
        .map(|i| raw.data[i * cols..(i + 1) * cols].to_vec())
        .collect())
}

fn from_json(bytes: &[u8], name: &str) -> Result<MatrixFile, TwinError> {
    let v: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| {
        err(
            FILE_KEY,
            format!("`{name}` is not JSON ({e}; NaN or Infinity are not JSON: every entry must be finite)"),
        )
    })?;
    let obj = v.as_object().ok_or_else(|| {
        err(
            FILE_KEY,
            format!("`{name}`: expected an object with A, B, C, D, Ts"),
        )
    })?;
    let mut f = MatrixFile::default();
    for (k, slot) in [
        ("A", &mut f.a),
        ("B", &mut f.b),
        ("C", &mut f.c),
        ("D", &mut f.d),
    ] {
        if let Some(m) = obj.get(k) {
            *slot = Some(json_matrix(m, k, name)?);
        }
    }
    f.ts_s = match obj.get("Ts") {
        None => None,
        Some(t) => Some(t.as_f64().ok_or_else(|| {
            err(
                "state_space.ts_s",
                format!("Ts in `{name}` is {t}, expected seconds"),
            )
        })?),
    };
    f.inputs = match obj.get("inputs") {
        None => None,
        // MATLAB writes a one-name cell array's char as a bare string.
        Some(serde_json::Value::String(s)) => Some(vec![s.clone()]),
        Some(serde_json::Value::Array(a)) => Some(
            a.iter()
                .map(|x| x.as_str().map(str::to_string))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| {
                    err(
                        "state_space.inputs",
                        format!("inputs in `{name}`: expected names"),
                    )
                })?,
        ),
        Some(v) => {
            return Err(err(
                "state_space.inputs",
                format!("inputs in `{name}` is {v}, expected a list of names"),
            ))
        }
    };
    Ok(f)
}

/// A JSON number (null: MATLAB's NaN).
fn json_number(v: &serde_json::Value) -> Option<f64> {
    match v {
        serde_json::Value::Null => Some(f64::NAN),
        v => v.as_f64(),
    }
}

fn json_matrix(v: &serde_json::Value, big: &str, name: &str) -> Result<Raw, TwinError> {
    let key = format!("state_space.{}", big.to_ascii_lowercase());
    let bad = || {
        err(
            &key,
            format!("{big} in `{name}`: expected a number, a vector or rows of numbers"),
        )
    };
    if let Some(x) = json_number(v) {
        return Ok(Raw {
            dims: vec![],
            data: vec![x],
        });
    }
    let arr = v.as_array().ok_or_else(bad)?;
    if arr.iter().all(|x| !x.is_array()) {
        let data = arr
            .iter()
            .map(json_number)
            .collect::<Option<Vec<_>>>()
            .ok_or_else(bad)?;
        return Ok(Raw {
            dims: vec![data.len()],
            data,
        });
    }
    let mut data = Vec::new();
    let cols = arr[0].as_array().map_or(0, |r| r.len());
    for (i, row) in arr.iter().enumerate() {
        let row = row.as_array().ok_or_else(bad)?;
        if row.len() != cols {
            return Err(err(
                &key,
                format!(
                    "{big} in `{name}`: row {i} has {} entries, row 0 has {cols}",
                    row.len()
                ),
            ));
        }
        for x in row {
            data.push(json_number(x).ok_or_else(bad)?);
        }
    }
    Ok(Raw {
        dims: vec![arr.len(), cols],
        data,
    })
}

fn from_npz(bytes: &[u8], name: &str) -> Result<MatrixFile, TwinError> {
    let bad = |e: &dyn std::fmt::Display| {
        err(
            FILE_KEY,
            format!("`{name}` is not a NumPy .npz archive ({e})"),
        )
    };
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(|e| bad(&e))?;
    let mut member =
        |k: &str| -> Result<Option<npyz::NpyFile<std::io::Cursor<Vec<u8>>>>, TwinError> {
            let mut entry = match zip.by_name(&format!("{k}.npy")) {
                Ok(e) => e,
                Err(zip::result::ZipError::FileNotFound) => return Ok(None),
                Err(e) => return Err(bad(&e)),
            };
            // A compressed member may claim any size: read no more than the file cap.
            let mut buf = Vec::new();
            (&mut entry)
                .take(MAX_MATRIX_FILE_BYTES + 1)
                .read_to_end(&mut buf)
                .map_err(|e| bad(&e))?;
            if buf.len() as u64 > MAX_MATRIX_FILE_BYTES {
                return Err(err(
                    FILE_KEY,
                    format!("`{name}`: {k} unpacks to more than 8 MiB"),
                ));
            }
            npyz::NpyFile::new(std::io::Cursor::new(buf))
                .map(Some)
                .map_err(|e| err(FILE_KEY, format!("`{name}`: {k} is not a .npy array ({e})")))
        };
    let mut f = MatrixFile::default();
    for (k, slot) in [
        ("A", &mut f.a),
        ("B", &mut f.b),
        ("C", &mut f.c),
        ("D", &mut f.d),
    ] {
        if let Some(npy) = member(k)? {
            *slot = Some(npy_matrix(npy, k, name)?);
        }
    }
    if let Some(npy) = member("Ts")? {
        let t = npy_matrix(npy, "Ts", name)?;
        if t.data.len() != 1 {
            return Err(err(
                "state_space.ts_s",
                format!(
                    "Ts in `{name}` has {} entries, expected one (s)",
                    t.data.len()
                ),
            ));
        }
        f.ts_s = Some(t.data[0]);
    }
    if let Some(npy) = member("inputs")? {
        f.inputs = Some(npy.into_vec::<String>().map_err(|e| {
            err(
                "state_space.inputs",
                format!("inputs in `{name}`: expected an array of names ({e})"),
            )
        })?);
    }
    Ok(f)
}

fn npy_matrix(
    npy: npyz::NpyFile<std::io::Cursor<Vec<u8>>>,
    big: &str,
    name: &str,
) -> Result<Raw, TwinError> {
    let key = match big {
        "Ts" => "state_space.ts_s".to_string(),
        b => format!("state_space.{}", b.to_ascii_lowercase()),
    };
    let dims: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
    if dims.len() > 2 {
        return Err(err(
            &key,
            format!("{big} in `{name}` has {} dimensions, at most 2", dims.len()),
        ));
    }
    let fortran = npy.order() == npyz::Order::Fortran;
    let dtype = npy.dtype();
    // float64, as the format has it (np.savez of float arrays).
    let data: Vec<f64> = match npy.into_vec::<f64>() {
        Ok(v) => v,
        Err(_) => {
            return Err(err(
                &key,
                format!(
                    "{big} in `{name}` has dtype {}, expected float64",
                    dtype.descr()
                ),
            ))
        }
    };
    let data = match (fortran, dims.as_slice()) {
        (true, [r, c]) => (0..r * c).map(|k| data[(k % c) * r + k / c]).collect(),
        _ => data,
    };
    Ok(Raw { dims, data })
}
