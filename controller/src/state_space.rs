//! A general linear law from any design tool (#25 item 1): `law = "state_space"`,
//!
//! x[k+1] = A·x[k] + B·y[k],  u[k] = gain · (C·x[k] + D·y[k]),
//!
//! y the named input channels (A/D-side volts, in the order given), u the D/A volts (clamped
//! to `dac_limit_v` like every law's). The format is `SS_FORMAT.md`'s:
//!
//! ```toml
//! law = "state_space"
//! dac_limit_v = 5.0
//! [state_space]
//! inputs = ["accel_v"]          # "accel_v", "pzt_sensor_v", or both: the columns of B and D
//! gain = 1.0                    # scalar output gain (live/console `gain`, a sweep axis)
//! ts_s = 0.002                  # must equal the loop's tick
//! a = [[0.9, 0.1], [0.0, 0.8]]  # n×n (n ≤ 200; n = 0, a = [], is a static gain D)
//! b = [[1.0], [0.0]]            # n×m
//! c = [[0.5, -0.2]]             # 1×n
//! d = [[0.0]]                   # 1×m
//! ```
//!
//! or `matrices = "FILE"` instead of `a, b, c, d`: a JSON or `.npz` file, which this pure crate
//! does not read — `twin::config::resolve` reads it and hands the matrices in inline. Every
//! check names its key (`state_space.b`: "has 3 rows, A is 4×4"); the spectral radius of A is
//! computed at build and reported ([`StateSpace::spectral_radius`]): an unstable controller is
//! allowed (some designs are), and said so by the commands that load it.

use nalgebra::{DMatrix, DVector, RowDVector};
use serde::{Deserialize, Serialize};

use crate::analysis::{spectral_radius, LawModel, Siso};
use crate::error::{param, ControllerError};
use crate::laws::MAX_LOOP_GAIN_V_PER_V;
use crate::seam::Controller;
use crate::signal::{Command, Input, Internals, Sample};

/// The largest controller order accepted (states of A).
pub const MAX_STATE_SPACE_ORDER: usize = 200;

/// The input channel names a `[state_space]` law may read.
pub const INPUT_NAMES: [&str; 2] = ["accel_v", "pzt_sensor_v"];

/// `[state_space]`: the law's matrices (inline, or the name of a file the resolver reads).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateSpaceParams {
    /// The input channels, in the order of B's and D's columns (`accel_v`, `pzt_sensor_v`).
    /// May be left out when the matrix file names them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inputs: Option<Vec<String>>,
    /// Scalar output gain (u = gain·(C x + D y)).
    #[serde(default = "one")]
    pub gain: f64,
    /// The sample period the matrices were designed for (s); must equal the loop's tick. May
    /// be left out when the matrix file gives `Ts`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ts_s: Option<f64>,
    /// A JSON or `.npz` file with A, B, C, D (next to the controller file; read by the
    /// resolver, which replaces it with the inline matrices).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub matrices: Option<String>,
    /// A, n×n, as rows.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a: Option<Vec<Vec<f64>>>,
    /// B, n×m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<Vec<Vec<f64>>>,
    /// C, 1×n.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c: Option<Vec<Vec<f64>>>,
    /// D, 1×m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d: Option<Vec<Vec<f64>>>,
}

fn one() -> f64 {
    1.0
}

/// Parse the `inputs` names (the key is `state_space.inputs`).
pub fn parse_inputs(names: &[String]) -> Result<Vec<Input>, ControllerError> {
    const KEY: &str = "state_space.inputs";
    if names.is_empty() || names.len() > 2 {
        return Err(param(
            KEY,
            format!(
                "takes 1 or 2 of {}, got {} names",
                INPUT_NAMES.join(", "),
                names.len()
            ),
        ));
    }
    let mut out = Vec::new();
    for n in names {
        let i = match n.as_str() {
            "accel_v" => Input::Accelerometer,
            "pzt_sensor_v" => Input::PztSensor,
            other => {
                return Err(param(
                    KEY,
                    format!(
                        "unknown input `{other}` (known: {})",
                        INPUT_NAMES.join(", ")
                    ),
                ))
            }
        };
        if out.contains(&i) {
            return Err(param(KEY, format!("`{n}` is named twice")));
        }
        out.push(i);
    }
    Ok(out)
}

/// The shape check of one inline matrix: `rows`×`cols`, finite entries.
fn matrix(
    name: &str,
    rows_of: &Option<Vec<Vec<f64>>>,
    rows: usize,
    cols: usize,
    what: &str,
) -> Result<DMatrix<f64>, ControllerError> {
    let key = format!("state_space.{name}");
    let m = rows_of.as_ref().ok_or_else(|| {
        param(
            &key,
            "missing (inline matrices need all of a, b, c and d; or give `matrices = \"FILE\"`)",
        )
    })?;
    // A 1×0 (C of a static gain) may be written `[]` or `[[]]`.
    let empty_row = rows == 1 && cols == 0 && m.is_empty();
    if m.len() != rows && !empty_row {
        return Err(param(&key, format!("has {} rows, {what}", m.len())));
    }
    for (i, r) in m.iter().enumerate() {
        if r.len() != cols {
            return Err(param(
                &key,
                format!("row {i} has {} entries, {what}", r.len()),
            ));
        }
        if let Some((j, v)) = r.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(param(
                &key,
                format!("entry ({i}, {j}) is {v}: every entry must be finite"),
            ));
        }
        // A bound no design reaches, far from where products of entries overflow (a D of
        // 1e308 made the closed-loop eigen-solver of `analyse` spin on infinities).
        if let Some((j, v)) = r
            .iter()
            .enumerate()
            .find(|(_, v)| v.abs() > MAX_MATRIX_ENTRY)
        {
            return Err(param(
                &key,
                format!("entry ({i}, {j}) is {v}: at most {MAX_MATRIX_ENTRY:e} in size"),
            ));
        }
    }
    Ok(DMatrix::from_fn(rows, cols, |i, j| m[i][j]))
}

/// The largest entry of A, B, C or D a state-space law takes (in size).
pub const MAX_MATRIX_ENTRY: f64 = 1e12;

impl StateSpaceParams {
    /// The input channels (named here, parsed).
    pub fn input_channels(&self) -> Result<Vec<Input>, ControllerError> {
        let names = self.inputs.as_ref().ok_or_else(|| {
            param(
                "state_space.inputs",
                format!(
                    "missing: name the law's inputs ({}, or both), here or in the matrix file",
                    INPUT_NAMES.join(", ")
                ),
            )
        })?;
        parse_inputs(names)
    }

    /// Check everything but the tick, and build the matrices.
    fn checked(&self) -> Result<Checked, ControllerError> {
        let inputs = self.input_channels()?;
        if !(self.gain.is_finite() && self.gain.abs() <= MAX_LOOP_GAIN_V_PER_V) {
            return Err(param(
                "state_space.gain",
                format!(
                    "must be finite with |gain| ≤ {MAX_LOOP_GAIN_V_PER_V}, got {}",
                    self.gain
                ),
            ));
        }
        let ts = self.ts_s.ok_or_else(|| {
            param(
                "state_space.ts_s",
                "missing: the sample period the matrices were designed for (s)",
            )
        })?;
        if !(ts.is_finite() && ts > 0.0) {
            return Err(param(
                "state_space.ts_s",
                format!("must be finite and > 0, got {ts}"),
            ));
        }
        let inline = [&self.a, &self.b, &self.c, &self.d]
            .iter()
            .any(|m| m.is_some());
        match (&self.matrices, inline) {
            (Some(f), true) => {
                return Err(param(
                    "state_space.matrices",
                    format!(
                        "`{f}` given together with inline a, b, c, d: give exactly one of them"
                    ),
                ))
            }
            (Some(f), false) => {
                return Err(param(
                    "state_space.matrices",
                    format!(
                        "`{f}` is read by the controller resolver (a controller file's \
                         folder is needed), not by the law itself"
                    ),
                ))
            }
            (None, false) => {
                return Err(param(
                    "state_space",
                    "no matrices: give `matrices = \"FILE\"` or inline a, b, c and d",
                ))
            }
            (None, true) => {}
        }
        let n = self.a.as_ref().map_or(0, |a| a.len());
        if n > MAX_STATE_SPACE_ORDER {
            return Err(param(
                "state_space.a",
                format!("order {n} exceeds the largest accepted, {MAX_STATE_SPACE_ORDER}"),
            ));
        }
        let m = inputs.len();
        let a = matrix("a", &self.a, n, n, &format!("A must be square ({n} rows)"))?;
        let b = matrix(
            "b",
            &self.b,
            n,
            m,
            &format!("A is {n}×{n} and there are {m} inputs"),
        )?;
        let c = matrix(
            "c",
            &self.c,
            1,
            n,
            &format!("C is 1×n (one output, dac_v), A is {n}×{n}"),
        )?;
        let d = matrix(
            "d",
            &self.d,
            1,
            m,
            &format!("D is 1×m (one output), there are {m} inputs"),
        )?;
        Ok(Checked {
            inputs,
            ts_s: ts,
            a,
            b,
            c: RowDVector::from_iterator(n, c.iter().copied()),
            d: RowDVector::from_iterator(m, d.iter().copied()),
        })
    }

    /// Validate (shapes, finite entries, order, inputs, gain; the tick is checked by
    /// [`StateSpaceParams::build`]).
    pub fn validate(&self) -> Result<(), ControllerError> {
        self.checked().map(|_| ())
    }

    /// The period the law was designed for (s), if given.
    pub fn period_s(&self) -> Option<f64> {
        self.ts_s
    }

    /// Build the law for a loop ticking every `dt_s`: `ts_s` must equal it (to 1e-9 relative).
    pub fn build(&self, dt_s: f64, limit_v: f64) -> Result<StateSpace, ControllerError> {
        let k = self.checked()?;
        if (k.ts_s - dt_s).abs() > 1e-9 * dt_s {
            return Err(param(
                "state_space.ts_s",
                format!("{} s, the loop ticks every {dt_s} s", k.ts_s),
            ));
        }
        if !(limit_v.is_finite() && limit_v > 0.0) {
            return Err(param("dac_limit_v", "must be finite and > 0"));
        }
        let n = k.a.nrows();
        let m = k.inputs.len();
        let radius = if n == 0 { 0.0 } else { spectral_radius(&k.a) };
        Ok(StateSpace {
            a: k.a,
            b: k.b,
            c: k.c,
            d: k.d,
            inputs: k.inputs,
            gain: self.gain,
            limit_v,
            x: DVector::zeros(n),
            next: DVector::zeros(n),
            y: DVector::zeros(m),
            last_u: 0.0,
            spectral_radius: radius,
        })
    }
}

struct Checked {
    inputs: Vec<Input>,
    ts_s: f64,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: RowDVector<f64>,
    d: RowDVector<f64>,
}

/// The running state-space law.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: RowDVector<f64>,
    d: RowDVector<f64>,
    inputs: Vec<Input>,
    gain: f64,
    limit_v: f64,
    x: DVector<f64>,
    /// Scratch for x[k+1] (no allocation in a tick).
    next: DVector<f64>,
    y: DVector<f64>,
    last_u: f64,
    spectral_radius: f64,
}

impl StateSpace {
    /// Largest |λ| of A (> 1: the controller alone is unstable).
    pub fn spectral_radius(&self) -> f64 {
        self.spectral_radius
    }

    /// The controller's order n.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// The input channels, in order.
    pub fn inputs(&self) -> &[Input] {
        &self.inputs
    }

    /// The state x[k+1] after the last step.
    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }

    /// Take `old`'s state when it has the same order and inputs (a retuned gain); else stay at
    /// rest.
    pub fn carry_from(&mut self, old: &StateSpace) {
        if old.x.len() == self.x.len() && old.inputs == self.inputs {
            self.x.copy_from(&old.x);
            self.y.copy_from(&old.y);
            self.last_u = old.last_u;
        }
    }
}

impl Controller for StateSpace {
    fn name(&self) -> &str {
        "state-space"
    }
    fn step(&mut self, sample: &Sample, _dt_s: f64) -> Command {
        for (i, ch) in self.inputs.iter().enumerate() {
            self.y[i] = ch.read(sample);
        }
        let u = self.gain * (self.c.dot(&self.x.transpose()) + self.d.dot(&self.y.transpose()));
        self.next.gemv(1.0, &self.a, &self.x, 0.0);
        self.next.gemv(1.0, &self.b, &self.y, 1.0);
        std::mem::swap(&mut self.x, &mut self.next);
        self.last_u = u;
        Command {
            dac_v: u.clamp(-self.limit_v, self.limit_v),
        }
    }
    fn reset(&mut self) {
        self.x.fill(0.0);
        self.y.fill(0.0);
        self.last_u = 0.0;
    }
    fn internals(&self) -> Internals {
        Internals {
            state_norm: Some(self.x.norm()),
            output_v: Some(self.last_u),
            ..Internals::default()
        }
    }
    /// The exact model from the law's one input to D/A volts (None with two inputs: see
    /// [`Controller::law_model`]).
    fn linear_model(&self) -> Option<Siso> {
        if self.inputs.len() != 1 {
            return None;
        }
        Some(Siso {
            a: self.a.clone(),
            b: self.b.column(0).into_owned(),
            c: &self.c * self.gain,
            d: self.d[0] * self.gain,
        })
    }
    fn law_model(&self) -> Option<LawModel> {
        Some(LawModel {
            inputs: self.inputs.clone(),
            a: self.a.clone(),
            b: self.b.clone(),
            c: &self.c * self.gain,
            d: &self.d * self.gain,
        })
    }
    fn running(&self) -> Option<&dyn std::any::Any> {
        Some(self)
    }
    fn carry_state(&mut self, old: &dyn Controller) {
        if let Some(o) = old.running().and_then(|a| a.downcast_ref::<StateSpace>()) {
            self.carry_from(o);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ControllerConfig;
    use crate::error::ControllerError;

    const SS: &str = r#"
law = "state_space"
dac_limit_v = 5.0
[state_space]
inputs = ["accel_v", "pzt_sensor_v"]
gain = 2.0
ts_s = 0.002
a = [[0.9, 0.1], [0.0, 0.8]]
b = [[1.0, 0.5], [0.0, 1.0]]
c = [[0.5, -0.2]]
d = [[0.1, 0.0]]
"#;

    fn key(text: &str, dt: f64) -> (String, String) {
        let e = ControllerConfig::from_toml_str(text)
            .and_then(|c| c.build(dt).map(|_| ()))
            .unwrap_err();
        let m = e.to_string();
        match e {
            ControllerError::Param { key, .. } => (key, m),
        }
    }

    fn s(t: f64, a: f64, p: f64) -> Sample {
        Sample {
            time_s: t,
            accel_v: a,
            pzt_sensor_v: p,
        }
    }

    #[test]
    fn a_two_state_two_input_law_steps_as_worked_by_hand() {
        let mut law = ControllerConfig::from_toml_str(SS)
            .unwrap()
            .build(0.002)
            .unwrap();
        assert_eq!(law.name(), "state-space");
        // k = 0: x = 0, y = (1, 2): u = 2·(0 + 0.1·1) = 0.2; x1 = B y = (1 + 1, 2) = (2, 2).
        assert!((law.step(&s(0.0, 1.0, 2.0), 0.002).dac_v - 0.2).abs() < 1e-15);
        let i = law.internals();
        assert!((i.output_v.unwrap() - 0.2).abs() < 1e-15);
        assert!((i.state_norm.unwrap() - 8f64.sqrt()).abs() < 1e-15);
        // k = 1: y = (0, 0): u = 2·(0.5·2 − 0.2·2) = 1.2; x2 = A x1 = (1.8 + 0.2, 1.6) = (2, 1.6).
        assert!((law.step(&s(0.002, 0.0, 0.0), 0.002).dac_v - 1.2).abs() < 1e-15);
        // k = 2: y = (−1, 0): u = 2·(1 − 0.32 − 0.1) = 1.16.
        assert!((law.step(&s(0.004, -1.0, 0.0), 0.002).dac_v - 1.16).abs() < 1e-14);
        // Clamped to dac_limit_v; the internals keep the unclamped output.
        let u = law.step(&s(0.006, 100.0, 0.0), 0.002).dac_v;
        assert_eq!(u, 5.0);
        assert!(law.internals().output_v.unwrap() > 5.0);
        law.reset();
        assert_eq!(
            law.step(&s(0.0, 0.0, 0.0), 0.002).dac_v,
            0.0,
            "reset: from rest"
        );
        // Two inputs: no single-input model, but the law model has both columns.
        assert!(law.linear_model().is_none());
        let m = law.law_model().unwrap();
        assert_eq!(m.inputs, [Input::Accelerometer, Input::PztSensor]);
        assert_eq!(m.d[0], 0.2, "the model includes the gain");
        assert_eq!(m.c[1], -0.4);
    }

    #[test]
    fn the_single_input_model_is_the_law_exactly() {
        let text = SS
            .replace(r#"["accel_v", "pzt_sensor_v"]"#, r#"["accel_v"]"#)
            .replace("b = [[1.0, 0.5], [0.0, 1.0]]", "b = [[1.0], [0.5]]")
            .replace("d = [[0.1, 0.0]]", "d = [[0.1]]");
        let mut law = ControllerConfig::from_toml_str(&text)
            .unwrap()
            .build(0.002)
            .unwrap();
        let m = law.linear_model().unwrap();
        let mut x = DVector::zeros(2);
        for k in 0..50 {
            let y = (0.3 * k as f64).sin();
            let want = (m.c.clone() * &x)[0] + m.d * y;
            x = &m.a * &x + &m.b * y;
            let got = law.step(&s(0.0, y, 9.0), 0.002).dac_v;
            assert!((got - want).abs() < 1e-12, "{k}: {got} vs {want}");
        }
    }

    #[test]
    fn a_static_gain_has_order_zero_and_the_spectral_radius_is_reported() {
        let text = "law = \"state_space\"\ndac_limit_v = 5.0\n[state_space]\ninputs = [\"pzt_sensor_v\"]\n\
                    ts_s = 0.002\na = []\nb = []\nc = [[]]\nd = [[-0.5]]\n";
        let cfg = ControllerConfig::from_toml_str(text).unwrap();
        let mut law = cfg.build(0.002).unwrap();
        assert_eq!(law.step(&s(0.0, 7.0, 2.0), 0.002).dac_v, -1.0);
        let p = cfg.state_space.as_ref().unwrap();
        assert_eq!(p.build(0.002, 5.0).unwrap().spectral_radius(), 0.0);
        let unstable = SS.replace("[0.0, 0.8]]", "[0.0, 1.25]]");
        let c = ControllerConfig::from_toml_str(&unstable).unwrap();
        let r = c
            .state_space
            .unwrap()
            .build(0.002, 5.0)
            .unwrap()
            .spectral_radius();
        assert!(
            (r - 1.25).abs() < 1e-12,
            "an unstable controller is allowed: {r}"
        );
    }

    #[test]
    fn every_bad_input_names_its_key() {
        let big = format!(
            "a = [{}]",
            vec![format!("[{}]", vec!["0.0"; 201].join(",")); 201].join(",")
        );
        for (from, to, want, says) in [
            (
                "a = [[0.9, 0.1], [0.0, 0.8]]",
                "a = [[0.9, 0.1]]",
                "state_space.a",
                "A must be square",
            ),
            (
                "[0.0, 0.8]]",
                "[0.0]]",
                "state_space.a",
                "row 1 has 1 entries",
            ),
            (
                "b = [[1.0, 0.5], [0.0, 1.0]]",
                "b = [[1.0, 0.5]]",
                "state_space.b",
                "has 1 rows, A is 2×2",
            ),
            (
                "[0.0, 1.0]]",
                "[0.0]]",
                "state_space.b",
                "there are 2 inputs",
            ),
            (
                "c = [[0.5, -0.2]]",
                "c = [[0.5, -0.2], [1.0, 1.0]]",
                "state_space.c",
                "has 2 rows",
            ),
            (
                "c = [[0.5, -0.2]]",
                "c = [[0.5]]",
                "state_space.c",
                "row 0 has 1 entries",
            ),
            (
                "d = [[0.1, 0.0]]",
                "d = [[0.1]]",
                "state_space.d",
                "there are 2 inputs",
            ),
            ("d = [[0.1, 0.0]]", "", "state_space.d", "missing"),
            ("0.8]]", "nan]]", "state_space.a", "entry (1, 1) is NaN"),
            ("0.8]]", "1e308]]", "state_space.a", "at most 1e12"),
            (
                "d = [[0.1, 0.0]]",
                "d = [[inf, 0.0]]",
                "state_space.d",
                "finite",
            ),
            (
                "\"pzt_sensor_v\"]",
                "\"tip_v\"]",
                "state_space.inputs",
                "unknown input `tip_v`",
            ),
            (
                "\"pzt_sensor_v\"]",
                "\"accel_v\"]",
                "state_space.inputs",
                "named twice",
            ),
            (
                "inputs = [\"accel_v\", \"pzt_sensor_v\"]\n",
                "",
                "state_space.inputs",
                "missing",
            ),
            ("ts_s = 0.002", "ts_s = -1.0", "state_space.ts_s", "> 0"),
            ("ts_s = 0.002\n", "", "state_space.ts_s", "missing"),
            ("gain = 2.0", "gain = nan", "state_space.gain", "finite"),
            ("gain = 2.0", "gain = 1e6", "state_space.gain", "1000"),
            (
                "gain = 2.0",
                "gian = 2.0",
                "state_space.gian",
                "unknown field",
            ),
            (
                "gain = 2.0",
                "gain = 2.0\nmatrices = \"m.npz\"",
                "state_space.matrices",
                "exactly one",
            ),
            (
                "a = [[0.9, 0.1], [0.0, 0.8]]",
                big.as_str(),
                "state_space.a",
                "order 201 exceeds",
            ),
        ] {
            assert!(SS.contains(from), "{from}");
            let (k, m) = key(&SS.replace(from, to), 0.002);
            assert_eq!(k, want, "{from} -> {to}: {m}");
            assert!(m.contains(says), "{from} -> {to}: {m}");
        }
        // A file the resolver has not read; matrices neither inline nor named.
        let only_file = SS
            .lines()
            .filter(|l| {
                !["a =", "b =", "c =", "d ="]
                    .iter()
                    .any(|p| l.starts_with(p))
            })
            .collect::<Vec<_>>()
            .join("\n");
        let (k, m) = key(&format!("{only_file}\nmatrices = \"lqg.npz\"\n"), 0.002);
        assert_eq!(k, "state_space.matrices", "{m}");
        assert_eq!(key(&only_file, 0.002).0, "state_space");
        let (k, m) = key("law = \"state_space\"\ndac_limit_v = 5.0\n", 0.002);
        assert_eq!(
            (k.as_str(), m.contains("needs a [state_space]")),
            ("state_space", true)
        );
        // The tick is the loop's: refused naming both periods.
        let (k, m) = key(SS, 0.001);
        assert_eq!(k, "state_space.ts_s");
        assert!(m.contains("0.002 s, the loop ticks every 0.001 s"), "{m}");
        // ts_s is checked against the law's own period at load, not a fixed 2 ms.
        let fast = SS.replace("ts_s = 0.002", "ts_s = 0.001");
        assert!(ControllerConfig::from_toml_str(&fast)
            .unwrap()
            .build(0.001)
            .is_ok());
    }

    #[test]
    fn a_retuned_gain_carries_the_state_and_a_new_order_starts_from_rest() {
        let cfg = ControllerConfig::from_toml_str(&SS.replace("5.0", "1000.0")).unwrap();
        let mut old = cfg.build(0.002).unwrap();
        for k in 0..20 {
            old.step(&s(k as f64 * 0.002, 1.0, 0.5), 0.002);
        }
        let mut twice = cfg.clone();
        twice.state_space.as_mut().unwrap().gain = 4.0;
        let mut new = twice.build(0.002).unwrap();
        new.carry_state(old.as_ref());
        let probe = s(0.04, 0.3, -0.2);
        let (u_old, u_new) = (old.step(&probe, 0.002).dac_v, new.step(&probe, 0.002).dac_v);
        assert!((u_new - 2.0 * u_old).abs() < 1e-12, "{u_new} vs 2·{u_old}");
        // Another law kind, or another order, leaves the new law at rest.
        let mut fresh = twice.build(0.002).unwrap();
        fresh.carry_state(&crate::seam::OpenLoop);
        assert_eq!(fresh.internals().state_norm, Some(0.0));
    }
}
