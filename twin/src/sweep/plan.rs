//! The sweep plan (`PLAN.toml`): what to run, over which controller parameters and rig
//! perturbations, and how to expand it into numbered runs. Every run is a pure function of the
//! plan and its index, so the rows are the same on any number of cores, shards or machines.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use crate::config::{BeamConfig, ControllerSpec};
use crate::error::TwinError;
use crate::model::choice::TwinModel;
use crate::model::excitation::Excitation;

/// The rig perturbations a plan can name under `[perturb]`, with what each does.
pub const PERTURBATIONS: [(&str, &str); 7] = [
    (
        "f1_scale",
        "mode 1's natural frequency × this (linear model)",
    ),
    (
        "f2_scale",
        "mode 2's natural frequency × this (linear model)",
    ),
    (
        "f3_scale",
        "mode 3's natural frequency × this (linear model)",
    ),
    (
        "zeta_scale",
        "every mode's damping ratio × this (linear model)",
    ),
    (
        "actuator_gain_scale",
        "the actuator's moment per volt × this",
    ),
    ("lag_delta_s", "added to the accelerometer chain's lag (s)"),
    ("noise_scale", "both sensor channels' noise RMS × this"),
];

/// How one axis takes its values.
#[derive(Debug, Clone, PartialEq)]
pub enum Axis {
    /// A grid axis: these values, each run at every one.
    Values(Vec<f64>),
    /// A Monte-Carlo axis: a normal draw per run (mean, standard deviation).
    Normal(f64, f64),
    /// A Monte-Carlo axis: a uniform draw per run in [low, high].
    Uniform(f64, f64),
}

/// One named axis: a controller key (`apf.gain_v_per_v`) or a perturbation (`f2_scale`).
#[derive(Debug, Clone, PartialEq)]
pub struct NamedAxis {
    /// The key as the plan names it.
    pub key: String,
    /// Its values.
    pub axis: Axis,
    /// A controller parameter (true) or a rig perturbation.
    pub controller: bool,
    /// The range its values lie in (checked at load; normal draws are clamped to it):
    /// unbounded for a controller parameter (the controller checks its own).
    pub range: (f64, f64),
}

/// A validated plan.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Name (the report's title).
    pub name: String,
    /// The plan file.
    pub path: PathBuf,
    /// The plan's text (the fingerprint's input; copied into the output).
    pub text: String,
    /// The rig.
    pub rig: BeamConfig,
    /// The controller file's text (grid values are written into it).
    pub controller_toml: String,
    /// A matrix-file axis (`grid."state_space.matrices" = ["a.npz", "b.json"]`): each file's
    /// name and the controller text with its matrices inlined; the axis's column holds the
    /// file's index in this list. Empty without one.
    pub controller_variants: Vec<(String, String)>,
    /// The controller's name or path as given.
    pub controller_name: String,
    /// The excitation.
    pub excitation: Excitation,
    /// Run length.
    pub duration_s: f64,
    /// The beam model.
    pub model: TwinModel,
    /// Seed of the draws and of each run's sensor noise.
    pub seed: u64,
    /// Monte-Carlo draws per grid point (1 when the plan has no distribution).
    pub draws: usize,
    /// The axes, controller keys first, each group in the plan's key order.
    pub axes: Vec<NamedAxis>,
    /// The map axes of the report (two column names) and its metric.
    pub map: Option<(String, String)>,
    /// A run "settles" in the report's fractions when its settling time is at most this.
    pub settle_within_s: f64,
}

fn key_err(key: impl Into<String>, message: impl Into<String>) -> TwinError {
    TwinError::Config {
        key: key.into(),
        message: message.into(),
    }
}

fn number(key: &str, v: &toml::Value) -> Result<f64, TwinError> {
    match v {
        toml::Value::Float(x) if x.is_finite() => Ok(*x),
        toml::Value::Integer(i) => Ok(*i as f64),
        other => Err(key_err(
            key,
            format!("expected a finite number, got {other}"),
        )),
    }
}

fn axis(key: &str, v: &toml::Value) -> Result<Axis, TwinError> {
    match v {
        toml::Value::Array(a) if !a.is_empty() => Ok(Axis::Values(
            a.iter()
                .enumerate()
                .map(|(i, x)| number(&format!("{key}[{i}]"), x))
                .collect::<Result<_, _>>()?,
        )),
        toml::Value::Array(_) => Err(key_err(key, "an empty list of values")),
        toml::Value::Table(t) => {
            let only = |name: &str| {
                if t.len() != 1 {
                    Err(key_err(
                        key,
                        format!(
                            "`{name}` stands alone (found keys {:?})",
                            t.keys().collect::<Vec<_>>()
                        ),
                    ))
                } else {
                    Ok(())
                }
            };
            let pair = |name: &str| -> Result<(f64, f64), TwinError> {
                let k = format!("{key}.{name}");
                match t.get(name) {
                    Some(toml::Value::Array(a)) if a.len() == 2 => {
                        Ok((number(&k, &a[0])?, number(&k, &a[1])?))
                    }
                    _ => Err(key_err(k, "expected [a, b]")),
                }
            };
            if t.contains_key("normal") {
                only("normal")?;
                let (m, s) = pair("normal")?;
                if s < 0.0 {
                    return Err(key_err(
                        format!("{key}.normal"),
                        "the standard deviation is < 0",
                    ));
                }
                Ok(Axis::Normal(m, s))
            } else if t.contains_key("uniform") {
                only("uniform")?;
                let (a, b) = pair("uniform")?;
                if b < a {
                    return Err(key_err(format!("{key}.uniform"), "low > high"));
                }
                Ok(Axis::Uniform(a, b))
            } else if t.contains_key("from") {
                for k in t.keys() {
                    if !["from", "to", "steps"].contains(&k.as_str()) {
                        return Err(key_err(
                            format!("{key}.{k}"),
                            "unknown key (from, to, steps)",
                        ));
                    }
                }
                let get = |n: &str| {
                    t.get(n)
                        .ok_or_else(|| key_err(format!("{key}.{n}"), "missing"))
                        .and_then(|v| number(&format!("{key}.{n}"), v))
                };
                let (a, b, s) = (get("from")?, get("to")?, get("steps")?);
                if !(b - a).is_finite() {
                    return Err(key_err(key, format!("from {a} to {b}: the span overflows")));
                }
                if s.fract() != 0.0 || !(1.0..=10_000.0).contains(&s) {
                    return Err(key_err(
                        format!("{key}.steps"),
                        "a whole number in 1..=10000",
                    ));
                }
                let s = s as usize;
                Ok(Axis::Values(
                    (0..s)
                        .map(|i| {
                            if s == 1 {
                                a
                            } else {
                                a + (b - a) * i as f64 / (s - 1) as f64
                            }
                        })
                        .collect(),
                ))
            } else {
                Err(key_err(
                    key,
                    "expected a list, {from, to, steps}, {normal = [mean, sd]} or {uniform = [low, high]}",
                ))
            }
        }
        other => Err(key_err(
            key,
            format!("expected a list or a table, got {other}"),
        )),
    }
}

/// A plan or controller file: a regular file of at most 1 MiB (a FIFO or a device would block
/// or never end).
fn read_small(path: &Path) -> Result<String, TwinError> {
    Ok(hw::files::read_input_text(
        path,
        hw::files::InputKind::Toml,
    )?)
}

/// The range each perturbation's values must lie in on any rig (a plan's lists and uniform
/// ranges are checked against it at load, normal draws clamped to it; see [`rig_range`] for the
/// rig's own limits).
pub fn perturbation_range(key: &str) -> (f64, f64) {
    match key {
        "f1_scale" | "f2_scale" | "f3_scale" => (0.2, 5.0),
        "zeta_scale" => (0.0, 50.0),
        "actuator_gain_scale" => (0.0, 10.0),
        "lag_delta_s" => (-0.5, 0.5),
        "noise_scale" => (0.0, 1000.0),
        _ => (f64::NEG_INFINITY, f64::INFINITY),
    }
}

/// The range of perturbation `key` on `rig`: [`perturbation_range`], narrowed where the rig
/// itself has a limit (the accelerometer's lag plus `lag_delta_s` is a delay line's, at most
/// [`controller::MAX_DELAY_S`]; below zero it is no lag).
pub fn rig_range(key: &str, rig: &BeamConfig) -> (f64, f64) {
    let (lo, hi) = perturbation_range(key);
    if key == "lag_delta_s" {
        let room = controller::MAX_DELAY_S - rig.signal_chain.accelerometer.lag_s;
        (lo, hi.min(room))
    } else {
        (lo, hi)
    }
}

/// Check a perturbation's values against its range at load, naming the plan's key: every value
/// of a list (or `from`/`to`/`steps`) and both ends of a uniform range must lie in it (a run
/// outside it would fail, or mean nothing, on run 7345), and a normal's mean (its draws are
/// clamped to the range).
fn check_range(key: &str, name: &str, a: &Axis, (lo, hi): (f64, f64)) -> Result<(), TwinError> {
    let what = PERTURBATIONS
        .iter()
        .find(|(n, _)| *n == name)
        .map_or("", |(_, w)| *w);
    let inside = |x: f64| (lo..=hi).contains(&x);
    let range = format!("[{lo}, {hi}], the range of `{name}` ({what}) on this rig");
    match a {
        Axis::Values(v) => match v.iter().position(|x| !inside(*x)) {
            Some(i) => Err(key_err(
                key,
                format!(
                    "value {} (number {} of {}) is outside {range}",
                    v[i],
                    i + 1,
                    v.len()
                ),
            )),
            None => Ok(()),
        },
        Axis::Uniform(a, b) if !(inside(*a) && inside(*b)) => Err(key_err(
            format!("{key}.uniform"),
            format!("[{a}, {b}] reaches outside {range}"),
        )),
        Axis::Normal(m, _) if !inside(*m) => Err(key_err(
            format!("{key}.normal"),
            format!("the mean {m} is outside {range} (draws are clamped to the range)"),
        )),
        _ => Ok(()),
    }
}

/// The grid key of a state-space law's matrix-file axis (#25: any matrix file is a plan axis).
pub const MATRICES_AXIS: &str = "state_space.matrices";

/// At most this many matrix files on one axis.
pub const MAX_MATRIX_FILES: usize = 64;

/// The controller text once per file of a matrix-file axis (`value`: a list of file names next
/// to the plan), each with that file's matrices inlined by the one resolver's rule.
fn matrix_variants(
    raw_controller: &str,
    value: &toml::Value,
    dir: &Path,
) -> Result<Vec<(String, String)>, TwinError> {
    let key = format!("grid.{MATRICES_AXIS}");
    let files: Vec<String> = match value {
        toml::Value::Array(a) if !a.is_empty() && a.len() <= MAX_MATRIX_FILES => a
            .iter()
            .map(|f| f.as_str().map(str::to_string))
            .collect::<Option<_>>()
            .ok_or_else(|| key_err(&key, "expected a list of matrix file names (strings)"))?,
        _ => {
            return Err(key_err(
                &key,
                format!("expected a list of 1 to {MAX_MATRIX_FILES} matrix file names"),
            ))
        }
    };
    let mut base: toml::Table = raw_controller
        .parse()
        .map_err(|_| key_err(&key, "the controller file is not TOML"))?;
    let Some(toml::Value::Table(ss)) = base.get_mut("state_space") else {
        return Err(key_err(
            &key,
            "a matrix-file axis needs a state_space controller (law = \"state_space\")",
        ));
    };
    for k in ["a", "b", "c", "d", "matrices"] {
        ss.remove(k);
    }
    files
        .into_iter()
        .map(|f| {
            let mut t = base.clone();
            if let Some(toml::Value::Table(ss)) = t.get_mut("state_space") {
                ss.insert("matrices".into(), toml::Value::String(f.clone()));
            }
            let text = toml::to_string(&t).map_err(|e| TwinError::Serialize(e.to_string()))?;
            let spec =
                ControllerSpec::from_toml_in(&text, Some(dir)).map_err(|e| TwinError::Context {
                    context: format!("{key}: {f}"),
                    source: Box::new(e),
                })?;
            Ok((f, spec.toml))
        })
        .collect()
}

/// Set the dotted `key` of a TOML table to `value` (the key must exist: a typo is an error).
pub(crate) fn set_key(table: &mut toml::Table, key: &str, value: f64) -> Result<(), TwinError> {
    let (path, last) = match key.rsplit_once('.') {
        Some((p, l)) => (Some(p), l),
        None => (None, key),
    };
    let mut t = table;
    for p in path.into_iter().flat_map(|p| p.split('.')) {
        match t.get_mut(p) {
            Some(toml::Value::Table(sub)) => t = sub,
            _ => {
                return Err(key_err(
                    format!("grid.{key}"),
                    "not a number in the controller file (grid keys are the controller file's dotted keys, e.g. apf.gain_v_per_v)",
                ))
            }
        }
    }
    if let Some(v @ (toml::Value::Float(_) | toml::Value::Integer(_))) = t.get_mut(last) {
        *v = toml::Value::Float(value);
        return Ok(());
    }
    Err(key_err(
        format!("grid.{key}"),
        "not a number in the controller file (grid keys are the controller file's dotted keys, e.g. apf.gain_v_per_v)",
    ))
}

impl Plan {
    /// Read and validate `path`; `rig` is the base rig (`--beam`, or the plan's `sweep.beam`).
    pub fn load(path: &Path, rig: Option<BeamConfig>) -> Result<Plan, TwinError> {
        let text = read_small(path)?;
        Self::parse(path, &text, rig)
    }

    /// Validate a plan's text (`path` locates relative files).
    pub fn parse(path: &Path, text: &str, rig: Option<BeamConfig>) -> Result<Plan, TwinError> {
        let doc: toml::Table = toml::from_str(text)
            .map_err(|e| crate::config::parse_error(text, e.span(), e.message().to_string()))?;
        for k in doc.keys() {
            if !["sweep", "grid", "perturb", "report"].contains(&k.as_str()) {
                return Err(key_err(
                    k.clone(),
                    "unknown section (sweep, grid, perturb, report)",
                ));
            }
        }
        let table = |name: &str| -> Result<toml::Table, TwinError> {
            match doc.get(name) {
                None => Ok(toml::Table::new()),
                Some(toml::Value::Table(t)) => Ok(t.clone()),
                Some(_) => Err(key_err(name, "expected a table")),
            }
        };
        let sweep = table("sweep")?;
        let known = [
            "name",
            "controller",
            "excitation",
            "duration_s",
            "model",
            "seed",
            "draws",
            "beam",
        ];
        for k in sweep.keys() {
            if !known.contains(&k.as_str()) {
                return Err(key_err(
                    format!("sweep.{k}"),
                    format!("unknown key ({})", known.join(", ")),
                ));
            }
        }
        let string = |k: &str| -> Result<Option<String>, TwinError> {
            match sweep.get(k) {
                None => Ok(None),
                Some(toml::Value::String(s)) => Ok(Some(s.clone())),
                Some(v) => Err(key_err(
                    format!("sweep.{k}"),
                    format!("expected a string, got {v}"),
                )),
            }
        };
        let dir = path.parent().unwrap_or(Path::new("."));
        let rig = match (rig, string("beam")?) {
            (Some(r), _) => r,
            (None, Some(b)) => {
                BeamConfig::from_file(&dir.join(&b)).map_err(|e| TwinError::Context {
                    context: format!("sweep.beam {b}"),
                    source: Box::new(e),
                })?
            }
            (None, None) => BeamConfig::qiu2009(),
        };
        let controller_name = string("controller")?.ok_or_else(|| {
            key_err(
                "sweep.controller",
                "missing (a preset name or a controller file)",
            )
        })?;
        let controller_toml = match crate::config::preset(&controller_name) {
            Some(t) => t.to_string(),
            None => {
                let p = dir.join(&controller_name);
                read_small(&p).map_err(|e| {
                    key_err(
                        "sweep.controller",
                        format!(
                            "`{controller_name}` is neither a preset nor a readable file ({e})"
                        ),
                    )
                })?
            }
        };
        let raw_controller = controller_toml.clone();
        // A state-space law's matrix file is read next to the plan and inlined (the one
        // resolver's rule), so every run's controller text is self-contained.
        let controller_toml = ControllerSpec::from_toml_in(&controller_toml, Some(dir))
            .map_err(|e| TwinError::Context {
                context: format!("sweep.controller {controller_name}"),
                source: Box::new(e),
            })?
            .toml;
        let excitation = Excitation::parse(
            string("excitation")?.as_deref().unwrap_or("tap"),
            &rig.excitation,
        )
        .and_then(|e| {
            e.check_for_rig(rig.beam.length_m, rig.twin.tick_s)?;
            Ok(e)
        })
        .map_err(|e| key_err("sweep.excitation", strip_argument(&e)))?;
        let duration_s = match sweep.get("duration_s") {
            Some(v) => number("sweep.duration_s", v)?,
            None => return Err(key_err("sweep.duration_s", "missing (seconds per run)")),
        };
        // At least 50 ticks: a run too short to judge would "settle" at once.
        let shortest = 50.0 * rig.twin.tick_s;
        if !(duration_s >= shortest && duration_s <= 3600.0) {
            return Err(key_err(
                "sweep.duration_s",
                format!("{duration_s} s: must be in [{shortest}, 3600] (at least 50 ticks)"),
            ));
        }
        let model = TwinModel::parse(string("model")?.as_deref().unwrap_or("linear"))
            .map_err(|e| key_err("sweep.model", strip_argument(&e)))?;
        if let TwinModel::Linear { modes: Some(k) } = model {
            if k > rig.twin.segments {
                return Err(key_err(
                    "sweep.model",
                    format!("linear:{k}: the twin has {} modes", rig.twin.segments),
                ));
            }
        }
        let int = |k: &str, default: i64| -> Result<i64, TwinError> {
            match sweep.get(k) {
                None => Ok(default),
                Some(toml::Value::Integer(i)) if *i >= 0 => Ok(*i),
                Some(v) => Err(key_err(
                    format!("sweep.{k}"),
                    format!("expected a whole number ≥ 0, got {v}"),
                )),
            }
        };
        let seed = int("seed", 1)? as u64;
        let draws = int("draws", 0)? as usize;
        let mut axes = Vec::new();
        let base: toml::Table = toml::from_str(&controller_toml).map_err(|e| {
            crate::config::parse_error(&controller_toml, e.span(), e.message().to_string())
        })?;
        let mut controller_variants = Vec::new();
        for (k, v) in table("grid")? {
            if k == MATRICES_AXIS {
                controller_variants = matrix_variants(&raw_controller, &v, dir)?;
                axes.push(NamedAxis {
                    key: k,
                    axis: Axis::Values((0..controller_variants.len()).map(|i| i as f64).collect()),
                    controller: true,
                    range: (f64::NEG_INFINITY, f64::INFINITY),
                });
                continue;
            }
            let a = axis(&format!("grid.{k}"), &v)?;
            if !matches!(a, Axis::Values(_)) {
                return Err(key_err(
                    format!("grid.{k}"),
                    "a controller parameter takes a list or {from, to, steps}; distributions belong to [perturb]",
                ));
            }
            let mut probe = base.clone();
            set_key(&mut probe, &k, 0.0)?;
            axes.push(NamedAxis {
                key: k,
                axis: a,
                controller: true,
                range: (f64::NEG_INFINITY, f64::INFINITY),
            });
        }
        for (k, v) in table("perturb")? {
            if !PERTURBATIONS.iter().any(|(n, _)| *n == k) {
                let names: Vec<&str> = PERTURBATIONS.iter().map(|(n, _)| *n).collect();
                return Err(key_err(
                    format!("perturb.{k}"),
                    format!("unknown perturbation ({})", names.join(", ")),
                ));
            }
            if model == TwinModel::Rapier && (k.starts_with('f') || k == "zeta_scale") {
                return Err(key_err(
                    format!("perturb.{k}"),
                    "needs sweep.model = \"linear\" (the rapier twin would have to be retuned for every run)",
                ));
            }
            let a = axis(&format!("perturb.{k}"), &v)?;
            let range = rig_range(&k, &rig);
            check_range(&format!("perturb.{k}"), &k, &a, range)?;
            axes.push(NamedAxis {
                key: k,
                axis: a,
                controller: false,
                range,
            });
        }
        let random = axes.iter().any(|a| !matches!(a.axis, Axis::Values(_)));
        if random && draws == 0 {
            return Err(key_err(
                "sweep.draws",
                "the plan has distributions: give the number of Monte-Carlo draws per grid point",
            ));
        }
        if !random && draws > 1 {
            return Err(key_err(
                "sweep.draws",
                "the plan has no distribution to draw from",
            ));
        }
        let report = table("report")?;
        for k in report.keys() {
            if !["map", "settle_within_s"].contains(&k.as_str()) {
                return Err(key_err(
                    format!("report.{k}"),
                    "unknown key (map, settle_within_s)",
                ));
            }
        }
        let map = match report.get("map") {
            None => None,
            Some(toml::Value::Array(a)) if a.len() == 2 => {
                let name = |v: &toml::Value| -> Result<String, TwinError> {
                    let s = v.as_str().unwrap_or_default().to_string();
                    let grid = axes
                        .iter()
                        .any(|x| x.key == s && matches!(x.axis, Axis::Values(_)));
                    if grid {
                        Ok(s)
                    } else {
                        Err(key_err(
                            "report.map",
                            format!("`{v}` is not a grid axis of the plan"),
                        ))
                    }
                };
                let (x, y) = (name(&a[0])?, name(&a[1])?);
                if x == y {
                    return Err(key_err("report.map", "the two map axes must differ"));
                }
                Some((x, y))
            }
            Some(_) => return Err(key_err("report.map", "expected two grid axis names")),
        };
        let settle_within_s = match report.get("settle_within_s") {
            Some(v) => number("report.settle_within_s", v)?,
            None => 3.0,
        };
        if settle_within_s <= 0.0 {
            return Err(key_err(
                "report.settle_within_s",
                format!("{settle_within_s} s: must be > 0"),
            ));
        }
        let name = string("name")?.unwrap_or_else(|| {
            path.file_stem()
                .map_or("sweep".into(), |s| s.to_string_lossy().into_owned())
        });
        let plan = Plan {
            name,
            path: path.to_path_buf(),
            text: text.to_string(),
            rig,
            controller_toml,
            controller_variants,
            controller_name,
            excitation,
            duration_s,
            model,
            seed,
            draws: draws.max(1),
            axes,
            map,
            settle_within_s,
        };
        if plan.runs() > 10_000_000 {
            return Err(key_err(
                "grid",
                format!("{} runs: at most 10 000 000", plan.runs()),
            ));
        }
        // Every grid value must make a valid controller: check each axis's values now, not on
        // run 7345.
        for a in plan.axes.iter().filter(|a| a.controller) {
            if let Axis::Values(v) = &a.axis {
                for x in v {
                    plan.controller_with(&[(a.key.as_str(), *x)]).map_err(|e| {
                        TwinError::Context {
                            context: format!("grid.{} = {x}", a.key),
                            source: Box::new(e),
                        }
                    })?;
                }
            }
        }
        Ok(plan)
    }

    /// Grid points (the product of the value axes).
    pub fn grid_points(&self) -> usize {
        self.checked_runs()
            .map_or(usize::MAX, |r| r / self.draws.max(1))
    }

    /// Grid points × draws, `None` on overflow.
    fn checked_runs(&self) -> Option<usize> {
        self.axes
            .iter()
            .map(|a| match &a.axis {
                Axis::Values(v) => v.len(),
                _ => 1,
            })
            .try_fold(self.draws.max(1), |acc, n| acc.checked_mul(n))
    }

    /// Runs in all: grid points × draws.
    pub fn runs(&self) -> usize {
        self.checked_runs().unwrap_or(usize::MAX)
    }

    /// The column names of the axes, in row order.
    pub fn columns(&self) -> Vec<String> {
        self.axes.iter().map(|a| a.key.clone()).collect()
    }

    /// Run `index`'s value on every axis: grid values by mixed radix of index / draws (last
    /// axis fastest), draws from an RNG seeded by (seed, index).
    pub fn point(&self, index: usize) -> Vec<f64> {
        let mut g = index / self.draws;
        let mut rng = rand::rngs::StdRng::seed_from_u64(run_seed(self.seed, index as u64));
        let mut out = vec![0.0; self.axes.len()];
        for (i, a) in self.axes.iter().enumerate().rev() {
            if let Axis::Values(v) = &a.axis {
                out[i] = v[g % v.len()];
                g /= v.len();
            }
        }
        for (i, a) in self.axes.iter().enumerate() {
            out[i] = match a.axis {
                Axis::Values(_) => out[i],
                Axis::Normal(m, s) => {
                    let (lo, hi) = a.range;
                    Normal::new(m, s)
                        .map_or(m, |d| d.sample(&mut rng))
                        .clamp(lo, hi)
                }
                Axis::Uniform(lo, hi) => {
                    if hi > lo {
                        rng.random_range(lo..=hi)
                    } else {
                        lo
                    }
                }
            };
        }
        out
    }

    /// The controller with `values` written into its keys.
    pub fn controller_with(&self, values: &[(&str, f64)]) -> Result<ControllerSpec, TwinError> {
        // A matrix-file axis picks the controller text its value indexes; the other keys are
        // written into it.
        let base = match values.iter().find(|(k, _)| *k == MATRICES_AXIS) {
            Some((_, i)) => self
                .controller_variants
                .get(*i as usize)
                .map(|(_, text)| text.as_str())
                .ok_or_else(|| key_err(format!("grid.{MATRICES_AXIS}"), format!("no file {i}")))?,
            None => self.controller_toml.as_str(),
        };
        let mut t: toml::Table = toml::from_str(base)
            .map_err(|e| crate::config::parse_error(base, e.span(), e.message().to_string()))?;
        for (k, v) in values.iter().filter(|(k, _)| *k != MATRICES_AXIS) {
            set_key(&mut t, k, *v)?;
        }
        let text = toml::to_string(&t).map_err(|e| TwinError::Serialize(e.to_string()))?;
        ControllerSpec::from_toml(&text)
    }

    /// A fingerprint of everything the rows depend on (plan, controller file, rig): shards and
    /// resumed runs must share it.
    pub fn fingerprint(&self) -> Result<String, TwinError> {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let variants: String = self
            .controller_variants
            .iter()
            .map(|(_, t)| t.as_str())
            .collect();
        for part in [
            self.text.as_str(),
            self.controller_toml.as_str(),
            variants.as_str(),
            &self.rig.to_toml_string()?,
            env!("CARGO_PKG_VERSION"),
        ] {
            for b in part.bytes().chain([0xff]) {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
        Ok(format!("{h:016x}"))
    }

    /// Values of the map axes' columns (sorted, distinct), if the plan has two grid axes.
    pub fn map_axes(&self) -> Option<(usize, usize)> {
        let grid: Vec<usize> = (0..self.axes.len())
            .filter(|&i| matches!(self.axes[i].axis, Axis::Values(ref v) if v.len() > 1))
            .collect();
        match &self.map {
            Some((x, y)) => {
                let at = |k: &str| self.axes.iter().position(|a| a.key == k);
                at(x).zip(at(y))
            }
            None if grid.len() >= 2 => Some((grid[0], grid[1])),
            None => None,
        }
    }
}

/// One slice of a sweep: runs whose index i has i mod `count` = `number` − 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1-based shard number.
    pub number: usize,
    /// Shards in all.
    pub count: usize,
}

impl Shard {
    /// The whole sweep.
    pub const ALL: Shard = Shard {
        number: 1,
        count: 1,
    };

    /// Parse `K/N` (1 ≤ K ≤ N).
    pub fn parse(s: &str) -> Result<Shard, TwinError> {
        let bad = || TwinError::Argument {
            name: "shard",
            message: format!("`{s}`: expected K/N with 1 ≤ K ≤ N (e.g. 3/8)"),
        };
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (k, n): (usize, usize) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if k == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard {
            number: k,
            count: n,
        })
    }

    /// Whether run `index` is in this shard.
    pub fn holds(&self, index: usize) -> bool {
        index % self.count == self.number - 1
    }
}

/// An error's message without the library's argument prefix (`invalid excitation: …`): the
/// plan names its own key.
fn strip_argument(e: &TwinError) -> String {
    match e {
        TwinError::Argument { message, .. } => message.clone(),
        other => other.to_string(),
    }
}

/// The seed of run `index` (SplitMix64 of the plan seed and the index).
pub fn run_seed(seed: u64, index: u64) -> u64 {
    let mut z = seed
        .wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(index.wrapping_add(1).wrapping_mul(0xbf58_476d_1ce4_e5b9));
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The plan's axes keyed by name (for a row's perturbations).
pub fn by_name<'a>(plan: &'a Plan, values: &'a [f64]) -> BTreeMap<&'a str, f64> {
    plan.axes
        .iter()
        .zip(values)
        .map(|(a, v)| (a.key.as_str(), *v))
        .collect()
}
