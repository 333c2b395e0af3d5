//! `read_log`: every channel of a run log (MCAP) as NumPy columns, read by `hw::log::read_log`.
//!
//! Each message is the JSON object its channel's schema describes; a column is a field's value
//! across the channel's messages, keyed `<topic>/<field>` (`/daq/sample/accel_v`). A number is a
//! float64 array (NaN where a message leaves the field out or holds `null`), a boolean a bool
//! array, a list of numbers a 2-D array (one row per message), a list of objects one 2-D array
//! per key (`/twin/shape/poses/x_m`), a string a list of str; anything nested deeper is its JSON
//! text. Time is each channel's `t_s` column (s).

use std::collections::BTreeMap;
use std::path::PathBuf;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde_json::Value;

/// A column being gathered.
enum Column {
    Num(Vec<f64>),
    Bool(Vec<bool>),
    /// Rows of numbers (NaN-padded to the longest row).
    Rows(Vec<Vec<f64>>),
    Text(Vec<String>),
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::Null => Some(f64::NAN),
        _ => None,
    }
}

/// The columns of one channel's messages (each a JSON object).
#[derive(Default)]
struct Channel {
    n: usize,
    cols: BTreeMap<String, Column>,
}

impl Channel {
    fn put(&mut self, key: String, v: &Value, row: usize) {
        let n = self.n;
        // Which kind of column the value makes, and the value.
        enum Leaf {
            Num(f64),
            Bool(bool),
            Row(Vec<f64>),
            Text(String),
        }
        let leaf = match v {
            Value::Bool(b) => Leaf::Bool(*b),
            Value::String(s) => Leaf::Text(s.clone()),
            Value::Array(a) if a.iter().all(|x| number(x).is_some()) => {
                Leaf::Row(a.iter().filter_map(number).collect())
            }
            v => match number(v) {
                Some(x) => Leaf::Num(x),
                None => Leaf::Text(v.to_string()),
            },
        };
        let col = self.cols.entry(key).or_insert_with(|| match &leaf {
            Leaf::Num(_) => Column::Num(vec![f64::NAN; n]),
            Leaf::Bool(_) => Column::Bool(vec![false; n]),
            Leaf::Row(_) => Column::Rows(vec![Vec::new(); n]),
            Leaf::Text(_) => Column::Text(vec![String::new(); n]),
        });
        match (col, leaf) {
            (Column::Num(c), Leaf::Num(x)) => set(c, row, x, f64::NAN),
            (Column::Bool(c), Leaf::Bool(b)) => set(c, row, b, false),
            (Column::Rows(c), Leaf::Row(r)) => set(c, row, r, Vec::new()),
            (Column::Text(c), Leaf::Text(s)) => set(c, row, s, String::new()),
            // A field whose kind changes between messages: kept as text.
            (c, leaf) => {
                let text = match leaf {
                    Leaf::Num(x) => x.to_string(),
                    Leaf::Bool(b) => b.to_string(),
                    Leaf::Row(r) => format!("{r:?}"),
                    Leaf::Text(s) => s,
                };
                let mut t = as_text(c);
                set(&mut t, row, text, String::new());
                *c = Column::Text(t);
            }
        }
    }

    fn push(&mut self, msg: &Value) {
        let row = self.n;
        if let Value::Object(m) = msg {
            for (k, v) in m {
                match v {
                    Value::Array(a) if !a.is_empty() && a.iter().all(Value::is_object) => {
                        // A list of objects: one row per key.
                        let mut keys: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
                        for (i, o) in a.iter().enumerate() {
                            if let Value::Object(o) = o {
                                for (kk, vv) in o {
                                    let r = keys.entry(kk).or_insert_with(|| vec![f64::NAN; i]);
                                    r.resize(i, f64::NAN);
                                    r.push(number(vv).unwrap_or(f64::NAN));
                                }
                            }
                        }
                        for (kk, mut r) in keys {
                            r.resize(a.len(), f64::NAN);
                            self.put(format!("{k}/{kk}"), &Value::from(r), row);
                        }
                    }
                    v => self.put(k.clone(), v, row),
                }
            }
        }
        self.n += 1;
    }
}

fn set<T: Clone>(c: &mut Vec<T>, row: usize, v: T, fill: T) {
    c.resize(row, fill);
    c.push(v);
}

fn as_text(c: &Column) -> Vec<String> {
    match c {
        Column::Num(v) => v.iter().map(|x| x.to_string()).collect(),
        Column::Bool(v) => v.iter().map(|x| x.to_string()).collect(),
        Column::Rows(v) => v.iter().map(|x| format!("{x:?}")).collect(),
        Column::Text(v) => v.clone(),
    }
}

fn values<T: serde::Serialize>(items: &[T]) -> Result<Vec<Value>, serde_json::Error> {
    items.iter().map(serde_json::to_value).collect()
}

/// Every channel's messages as JSON values, by topic.
fn channels(log: &hw::log::RunLog) -> Result<BTreeMap<String, Vec<Value>>, serde_json::Error> {
    use hw::log::topic;
    let mut out = BTreeMap::new();
    out.insert(topic::SAMPLE.to_string(), values(&log.samples)?);
    out.insert(topic::COMMAND.to_string(), values(&log.commands)?);
    out.insert(topic::CONTROLLER.to_string(), values(&log.controller)?);
    out.insert(topic::SHAPE.to_string(), values(&log.shapes)?);
    out.insert(topic::TIMING.to_string(), values(&log.timing)?);
    if let Some(m) = &log.meta {
        out.insert(topic::META.to_string(), vec![serde_json::to_value(m)?]);
    }
    for (t, raw) in &log.other {
        let v = raw
            .iter()
            .map(|d| serde_json::from_slice(d))
            .collect::<Result<Vec<Value>, _>>()?;
        out.insert(t.clone(), v);
    }
    out.retain(|_, v| !v.is_empty());
    Ok(out)
}

/// Read a run log (MCAP) as a dict of columns, `<topic>/<field>` → NumPy array (time is each
/// channel's `<topic>/t_s`, s). A truncated or damaged log raises, saying how much was readable.
#[pyfunction]
pub fn read_log<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let chans = py
        .detach(|| -> Result<_, String> {
            let log = hw::log::read_log(&path).map_err(|e| crate::errors::chain(&e))?;
            let chans = channels(&log).map_err(|e| e.to_string())?;
            Ok(chans
                .into_iter()
                .map(|(t, msgs)| {
                    let mut c = Channel::default();
                    for m in &msgs {
                        c.push(m);
                    }
                    (t, c)
                })
                .collect::<Vec<_>>())
        })
        .map_err(crate::errors::BeamtwinError::new_err)?;
    let d = PyDict::new(py);
    for (topic, ch) in chans {
        let n = ch.n;
        for (k, col) in ch.cols {
            let key = format!("{topic}/{k}");
            match col {
                Column::Num(mut v) => {
                    v.resize(n, f64::NAN);
                    d.set_item(key, PyArray1::from_vec(py, v))?;
                }
                Column::Bool(mut v) => {
                    v.resize(n, false);
                    d.set_item(key, PyArray1::from_vec(py, v))?;
                }
                Column::Rows(mut rows) => {
                    rows.resize(n, Vec::new());
                    let w = rows.iter().map(Vec::len).max().unwrap_or(0);
                    let flat: Vec<f64> = rows
                        .iter()
                        .flat_map(|r| r.iter().copied().chain(std::iter::repeat(f64::NAN)).take(w))
                        .collect();
                    let a = PyArray1::from_vec(py, flat).reshape([n, w])?;
                    d.set_item(key, a)?;
                }
                Column::Text(mut v) => {
                    v.resize(n, String::new());
                    d.set_item(key, v)?;
                }
            }
        }
    }
    Ok(d)
}
