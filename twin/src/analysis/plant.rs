//! `beamtwin linearize`: the discrete plant at the tick rate exactly as a controller sees it,
//! for a design tool (MATLAB, python-control) — the linear twin's own tick map
//! ([`LinearModel::tick_model`]: the beam's band modes or the first K, the acceleration
//! estimate) behind the D/A and the amplifier gain, with the signal chain's linear part behind
//! it (the accelerometer lag as delay states, the charge sensitivities and amplifiers, the
//! high-pass filters, the A/D's volts), the same blocks as [`crate::analysis::loop_model`].
//! Left out, and named so in the metadata: quantisation, sensor noise, clipping, the
//! amplifier's saturation and dead zone.
//!
//! Timing as the loop ticks (read → law → write → tick): y[k] = C·x[k] is the sample the law
//! reads at tick k, u[k] the command it writes then, held over the tick, and
//! x[k+1] = A·x[k] + B·u[k]. The plant has no feed-through (D = 0).

use std::path::Path;
use std::sync::Arc;

use controller::analysis::Siso;
use controller::{DelayLine, HighPass1};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::config::{BeamConfig, Converter};
use crate::error::TwinError;
use crate::model::linear_twin::{LinearModel, TickOutput};
use crate::model::tuned_params;
use crate::reference::PhysicalModel;

/// An input of the exported plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantInput {
    /// The D/A command (V), through the amplifier to the actuator (a signal generator adds here).
    DacV,
    /// A force at the tip (N), held over the tick (a disturbance input).
    TipForceN,
}

/// An output of the exported plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantOutput {
    /// The accelerometer channel at the A/D (V): lag, charge amplifier, high-pass.
    AccelV,
    /// The PZT-sensor channel at the A/D (V): charge amplifier, high-pass.
    PztSensorV,
    /// The deflection at the accelerometer (m), unsensed.
    TipDeflectionM,
    /// The tip acceleration (m/s²), unsensed (before the lag).
    TipAccelMps2,
}

impl PlantInput {
    /// Every input, in the default order.
    pub const ALL: [PlantInput; 2] = [PlantInput::DacV, PlantInput::TipForceN];

    /// Its name (`dac_v`, `tip_force_n`).
    pub fn name(self) -> &'static str {
        match self {
            PlantInput::DacV => "dac_v",
            PlantInput::TipForceN => "tip_force_n",
        }
    }

    /// Its unit.
    pub fn unit(self) -> &'static str {
        match self {
            PlantInput::DacV => "V",
            PlantInput::TipForceN => "N",
        }
    }
}

impl PlantOutput {
    /// Every output, in the default order.
    pub const ALL: [PlantOutput; 4] = [
        PlantOutput::AccelV,
        PlantOutput::PztSensorV,
        PlantOutput::TipDeflectionM,
        PlantOutput::TipAccelMps2,
    ];

    /// Its name (`accel_v`, `pzt_sensor_v`, `tip_deflection_m`, `tip_accel_mps2`).
    pub fn name(self) -> &'static str {
        match self {
            PlantOutput::AccelV => "accel_v",
            PlantOutput::PztSensorV => "pzt_sensor_v",
            PlantOutput::TipDeflectionM => "tip_deflection_m",
            PlantOutput::TipAccelMps2 => "tip_accel_mps2",
        }
    }

    /// Its unit.
    pub fn unit(self) -> &'static str {
        match self {
            PlantOutput::AccelV | PlantOutput::PztSensorV => "V",
            PlantOutput::TipDeflectionM => "m",
            PlantOutput::TipAccelMps2 => "m/s^2",
        }
    }

    fn beam_output(self) -> TickOutput {
        match self {
            PlantOutput::AccelV | PlantOutput::TipAccelMps2 => TickOutput::TipAccel,
            PlantOutput::PztSensorV => TickOutput::PztCharge,
            PlantOutput::TipDeflectionM => TickOutput::TipDeflection,
        }
    }
}

fn parse_list<T: Copy>(
    name: &'static str,
    s: &str,
    all: &[T],
    label: impl Fn(T) -> &'static str,
) -> Result<Vec<T>, TwinError> {
    let known = all.iter().map(|&x| label(x)).collect::<Vec<_>>().join(", ");
    let mut out: Vec<T> = Vec::new();
    for part in s.split(',').map(str::trim) {
        let Some(&x) = all.iter().find(|&&x| label(x) == part) else {
            return Err(TwinError::Argument {
                name,
                message: format!("`{part}` is not one of {known}"),
            });
        };
        if out.iter().any(|&y| label(y) == part) {
            return Err(TwinError::Argument {
                name,
                message: format!("`{part}` is named twice"),
            });
        }
        out.push(x);
    }
    Ok(out)
}

/// Parse a comma-separated input list (`dac_v,tip_force_n`); errors name `inputs`.
pub fn parse_inputs(s: &str) -> Result<Vec<PlantInput>, TwinError> {
    parse_list("inputs", s, &PlantInput::ALL, PlantInput::name)
}

/// Parse a comma-separated output list (`accel_v,pzt_sensor_v`); errors name `outputs`.
pub fn parse_outputs(s: &str) -> Result<Vec<PlantOutput>, TwinError> {
    parse_list("outputs", s, &PlantOutput::ALL, PlantOutput::name)
}

/// Which beam modes the plant keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ModeChoice {
    /// The band: the twin's modes placed on the physical model's below the sampling Nyquist
    /// frequency (the twin's other modes are the chain's own, unplaced and heavily damped; they
    /// still carry a quasi-static share of the response: 2-4 % NRMSE on a chirp).
    Band,
    /// The lowest K band modes.
    BandFirst(usize),
    /// The lowest K modes of the linear twin (the plant of `simulate --model linear:K`).
    First(usize),
    /// Every mode of the linear twin (the plant of `simulate --model linear`; the default).
    #[default]
    All,
}

impl ModeChoice {
    /// Parse `band`, `all` or a whole number K ≥ 1 (the lowest K modes, as
    /// `--model linear:K`); errors name `modes`.
    pub fn parse(s: &str) -> Result<Self, TwinError> {
        match s {
            "band" => Ok(ModeChoice::Band),
            "all" => Ok(ModeChoice::All),
            k => match k.parse::<usize>() {
                Ok(k) if k >= 1 => Ok(ModeChoice::First(k)),
                _ => Err(TwinError::Argument {
                    name: "modes",
                    message: format!("`{s}`: expected `band`, `all` or a whole number ≥ 1"),
                }),
            },
        }
    }
}

/// One beam mode in the plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantMode {
    /// Mode number (1 = lowest).
    pub mode: usize,
    /// Damped natural frequency (Hz).
    pub frequency_hz: f64,
    /// Damping ratio.
    pub damping_ratio: f64,
    /// Its states (first index; two states).
    pub first_state: usize,
}

/// A run of states of the plant and what they are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateBlock {
    /// What the states are.
    pub block: String,
    /// First state (from 0).
    pub first: usize,
    /// How many.
    pub count: usize,
}

/// The exported discrete plant: x[k+1] = A x[k] + B u[k], y[k] = C x[k] + D u[k].
#[derive(Debug, Clone, PartialEq)]
pub struct ExportedPlant {
    /// State matrix.
    pub a: DMatrix<f64>,
    /// Input matrix (one column per input).
    pub b: DMatrix<f64>,
    /// Output matrix (one row per output).
    pub c: DMatrix<f64>,
    /// Feed-through (zero: the loop reads a sample before it writes).
    pub d: DMatrix<f64>,
    /// The tick (s).
    pub ts_s: f64,
    /// Inputs, the columns of B.
    pub inputs: Vec<PlantInput>,
    /// Outputs, the rows of C.
    pub outputs: Vec<PlantOutput>,
    /// The beam modes kept, lowest first.
    pub modes: Vec<PlantMode>,
    /// The state layout.
    pub states: Vec<StateBlock>,
    /// The blocks modelled, in signal order.
    pub blocks_in: Vec<String>,
    /// What is left out.
    pub left_out: Vec<String>,
    /// The rig's name.
    pub rig: String,
    /// The twin model it equals (`linear`, `linear:K`: `simulate --model …`).
    pub model: String,
    /// The A/D card (left out: its quantisation is applied after y).
    pub adc: Converter,
    /// The D/A card (left out: its quantisation is applied before u).
    pub dac: Converter,
}

/// The plant's metadata, as written beside the matrices.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct PlantFile {
    #[serde(rename = "A")]
    a: Vec<Vec<f64>>,
    #[serde(rename = "B")]
    b: Vec<Vec<f64>>,
    #[serde(rename = "C")]
    c: Vec<Vec<f64>>,
    #[serde(rename = "D")]
    d: Vec<Vec<f64>>,
    #[serde(rename = "Ts")]
    ts: f64,
    inputs: Vec<String>,
    input_units: Vec<String>,
    outputs: Vec<String>,
    output_units: Vec<String>,
    modes: Vec<PlantMode>,
    states: Vec<StateBlock>,
    blocks_in: Vec<String>,
    left_out: Vec<String>,
    rig: String,
    model: String,
    adc: Converter,
    dac: Converter,
    timing: String,
}

const TIMING: &str = "y[k] = C x[k] is the sample the law reads at tick k; u[k] the command it \
                      writes then, held over the tick; x[k+1] = A x[k] + B u[k]";

/// A matrix as its rows (the JSON layout: an array of rows).
pub fn matrix_rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|r| m.row(r).iter().copied().collect())
        .collect()
}

/// The linear twin the plant is built on, with the modes `modes` keeps, and its label (the
/// `simulate --model` it equals, or which band modes it keeps).
pub fn plant_twin(
    cfg: &BeamConfig,
    modes: ModeChoice,
) -> Result<(Arc<LinearModel>, String), TwinError> {
    let params = tuned_params(cfg)?;
    let full = LinearModel::of(cfg, &params)?;
    let osc: Vec<usize> = (0..full.blocks().len())
        .filter(|&i| full.blocks()[i].dim == 2)
        .collect();
    let too_many = |k: usize, of: usize, what: &str| TwinError::Argument {
        name: "modes",
        message: format!("{k}: the twin has {of} {what} (keep 1 to {of})"),
    };
    match modes {
        ModeChoice::All => Ok((full, "linear".into())),
        ModeChoice::First(k) => {
            if k > osc.len() {
                return Err(too_many(k, osc.len(), "modes"));
            }
            Ok((Arc::new(full.truncated(k)?), format!("linear:{k}")))
        }
        ModeChoice::Band | ModeChoice::BandFirst(_) => {
            // Each placed mode is the block at its target frequency.
            let nyquist_hz = 0.5 / cfg.twin.tick_s;
            let mut band: Vec<usize> = Vec::new();
            let targets: Vec<f64> = match &params.placement {
                Some(p) => p.modes.iter().map(|m| m.to_hz).collect(),
                None => PhysicalModel::of(cfg)?
                    .modes_below(nyquist_hz)
                    .map(|m| m.frequency_hz)
                    .collect(),
            };
            for f in targets.iter().filter(|f| **f < nyquist_hz) {
                let best = osc.iter().copied().min_by(|&i, &j| {
                    let d = |k: usize| (full.blocks()[k].frequency_hz - f).abs();
                    d(i).total_cmp(&d(j))
                });
                if let Some(b) = best.filter(|b| !band.contains(b)) {
                    band.push(b);
                }
            }
            band.sort_unstable();
            if let ModeChoice::BandFirst(k) = modes {
                if k == 0 || k > band.len() {
                    return Err(too_many(k, band.len(), "band modes"));
                }
                band.truncate(k);
            }
            let label = format!(
                "linear, band modes only ({} of the twin's {}: {})",
                band.len(),
                osc.len(),
                band.iter()
                    .map(|&b| format!("{:.2} Hz", full.blocks()[b].frequency_hz))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            Ok((Arc::new(full.kept(&band)), label))
        }
    }
}

/// The plant of `cfg`'s twin with `modes` kept, from `inputs` to `outputs`.
pub fn linearize(
    cfg: &BeamConfig,
    modes: ModeChoice,
    inputs: &[PlantInput],
    outputs: &[PlantOutput],
) -> Result<ExportedPlant, TwinError> {
    if inputs.is_empty() {
        return Err(TwinError::Argument {
            name: "inputs",
            message: "name at least one input".into(),
        });
    }
    if outputs.is_empty() {
        return Err(TwinError::Argument {
            name: "outputs",
            message: "name at least one output".into(),
        });
    }
    let (twin, label) = plant_twin(cfg, modes)?;
    plant_of_twin(cfg, &twin, inputs, outputs, label)
}

/// The plant around an already built linear twin (`model`: its `--model` label).
pub fn plant_of_twin(
    cfg: &BeamConfig,
    twin: &Arc<LinearModel>,
    inputs: &[PlantInput],
    outputs: &[PlantOutput],
    model: String,
) -> Result<ExportedPlant, TwinError> {
    let sc = &cfg.signal_chain;
    let dt = cfg.twin.tick_s;
    let map = |key: &'static str| {
        move |e: controller::ControllerError| TwinError::Config {
            key: format!("signal_chain.{key}"),
            message: e.to_string(),
        }
    };
    // The beam's latched outputs the plant's outputs read, each once.
    let mut latches: Vec<TickOutput> = Vec::new();
    for o in outputs {
        if !latches.contains(&o.beam_output()) {
            latches.push(o.beam_output());
        }
    }
    let tick = twin.tick_model(&latches);
    let nb = tick.a.nrows();
    let sensor = |o: PlantOutput| -> Result<Siso, TwinError> {
        Ok(match o {
            PlantOutput::AccelV => DelayLine::new(sc.accelerometer.lag_s, dt)
                .map_err(map("accelerometer.lag_s"))?
                .linear()
                .then(&Siso::gain(
                    sc.accelerometer.sensitivity_c_per_mps2
                        * sc.accelerometer.charge_amp_gain_v_per_c,
                ))
                .then(
                    &HighPass1::new(sc.accelerometer.highpass_hz, dt)
                        .map_err(map("accelerometer.highpass_hz"))?
                        .linear(),
                ),
            PlantOutput::PztSensorV => Siso::gain(sc.pzt_sensor.charge_amp_gain_v_per_c).then(
                &HighPass1::new(sc.pzt_sensor.highpass_hz, dt)
                    .map_err(map("pzt_sensor.highpass_hz"))?
                    .linear(),
            ),
            PlantOutput::TipDeflectionM | PlantOutput::TipAccelMps2 => Siso::gain(1.0),
        })
    };
    let chains = outputs
        .iter()
        .map(|&o| sensor(o))
        .collect::<Result<Vec<_>, _>>()?;
    let n = nb + chains.iter().map(Siso::order).sum::<usize>();
    let (m, p) = (inputs.len(), outputs.len());
    let mut a = DMatrix::zeros(n, n);
    let mut b = DMatrix::zeros(n, m);
    let mut c = DMatrix::zeros(p, n);
    a.view_mut((0, 0), (nb, nb)).copy_from(&tick.a);
    for (j, inp) in inputs.iter().enumerate() {
        let (col, scale) = match inp {
            PlantInput::DacV => (0, sc.amplifier.gain),
            PlantInput::TipForceN => (1, 1.0),
        };
        b.view_mut((0, j), (nb, 1))
            .copy_from(&(tick.b.column(col) * scale));
    }
    let mut states = Vec::new();
    let m_beam = twin.order();
    states.push(StateBlock {
        block: "beam modes (real modal form, two states per mode)".into(),
        first: 0,
        count: m_beam,
    });
    states.push(StateBlock {
        block: "acceleration estimate: deflection history (m)".into(),
        first: m_beam,
        count: 3,
    });
    states.push(StateBlock {
        block: format!(
            "beam outputs latched at the tick's end ({})",
            latches
                .iter()
                .map(|l| match l {
                    TickOutput::TipAccel => "tip acceleration m/s^2",
                    TickOutput::TipDeflection => "tip deflection m",
                    TickOutput::PztCharge => "PZT-sensor charge C",
                })
                .collect::<Vec<_>>()
                .join(", ")
        ),
        first: m_beam + 3,
        count: latches.len(),
    });
    let mut at = nb;
    for (i, (o, s)) in outputs.iter().zip(&chains).enumerate() {
        let li = latches
            .iter()
            .position(|l| *l == o.beam_output())
            .unwrap_or(0);
        let r = tick.c.row(li).into_owned();
        let k = s.order();
        if k > 0 {
            a.view_mut((at, 0), (k, nb)).copy_from(&(&s.b * &r));
            a.view_mut((at, at), (k, k)).copy_from(&s.a);
            c.view_mut((i, at), (1, k)).copy_from(&s.c);
            states.push(StateBlock {
                block: match o {
                    PlantOutput::AccelV => format!(
                        "accelerometer channel: lag {} s as {} delay states, then the \
                         high-pass (1 state)",
                        sc.accelerometer.lag_s,
                        k - 1
                    ),
                    _ => format!("{} channel: high-pass (1 state)", o.name()),
                },
                first: at,
                count: k,
            });
        }
        c.view_mut((i, 0), (1, nb)).copy_from(&(&r * s.d));
        at += k;
    }
    let modes = twin
        .blocks()
        .iter()
        .filter(|blk| blk.dim == 2)
        .enumerate()
        .map(|(i, blk)| PlantMode {
            mode: i + 1,
            frequency_hz: blk.frequency_hz,
            damping_ratio: blk.damping_ratio,
            first_state: 2 * i,
        })
        .collect();
    let acc = &sc.accelerometer;
    let mut blocks_in = vec![
        "D/A (unit gain, volts in = volts out)".to_string(),
        format!("amplifier gain ×{}", sc.amplifier.gain),
        "PZT actuator moment and the beam (the linear twin's tick map: substeps, band-mode placement)"
            .to_string(),
        "tip acceleration estimate (the twin's stencil on its deflection history)".to_string(),
    ];
    if outputs.contains(&PlantOutput::AccelV) {
        blocks_in.push(format!(
            "accelerometer: lag {} s (delay states), {} C/(m/s^2) × charge amplifier {} V/C, \
             high-pass {} Hz",
            acc.lag_s, acc.sensitivity_c_per_mps2, acc.charge_amp_gain_v_per_c, acc.highpass_hz
        ));
    }
    if outputs.contains(&PlantOutput::PztSensorV) {
        blocks_in.push(format!(
            "PZT sensor: charge × charge amplifier {} V/C, high-pass {} Hz",
            sc.pzt_sensor.charge_amp_gain_v_per_c, sc.pzt_sensor.highpass_hz
        ));
    }
    blocks_in.push("A/D: volts (unit gain)".into());
    let left_out = vec![
        format!(
            "A/D quantisation ({} bits over ±{} V) and D/A quantisation ({} bits over ±{} V)",
            sc.adc.bits, sc.adc.range_v, sc.dac.bits, sc.dac.range_v
        ),
        format!(
            "sensor noise (accelerometer {} V rms, PZT sensor {} V rms)",
            acc.noise_rms_v, sc.pzt_sensor.noise_rms_v
        ),
        format!(
            "clipping: charge amplifiers ±{} V / ±{} V, amplifier ±{} V and its dead zone {} V",
            acc.output_limit_v,
            sc.pzt_sensor.output_limit_v,
            sc.amplifier.output_limit_v,
            sc.amplifier.dead_zone_v
        ),
        "the chain's large-motion nonlinearity (the twin's linearisation at rest)".into(),
    ];
    Ok(ExportedPlant {
        a,
        b,
        c,
        d: DMatrix::zeros(p, m),
        ts_s: dt,
        inputs: inputs.to_vec(),
        outputs: outputs.to_vec(),
        modes,
        states,
        blocks_in,
        left_out,
        rig: cfg.name.clone(),
        model,
        adc: sc.adc,
        dac: sc.dac,
    })
}

/// A plant file's format, from its extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantFormat {
    /// JSON (MATLAB `jsondecode`, Python `json`).
    Json,
    /// NumPy `.npz` (`np.load`).
    Npz,
}

impl PlantFormat {
    /// From `path`'s extension (`.json` or `.npz`); errors name `output`.
    pub fn of(path: &Path) -> Result<Self, TwinError> {
        match path.extension().and_then(|e| e.to_str()) {
            Some("json") => Ok(PlantFormat::Json),
            Some("npz") => Ok(PlantFormat::Npz),
            _ => Err(TwinError::Argument {
                name: "output",
                message: format!(
                    "{}: the file must end in .json or .npz (the format)",
                    path.display()
                ),
            }),
        }
    }
}

impl ExportedPlant {
    /// Number of states.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    fn file(&self) -> PlantFile {
        PlantFile {
            a: matrix_rows(&self.a),
            b: matrix_rows(&self.b),
            c: matrix_rows(&self.c),
            d: matrix_rows(&self.d),
            ts: self.ts_s,
            inputs: self.inputs.iter().map(|i| i.name().into()).collect(),
            input_units: self.inputs.iter().map(|i| i.unit().into()).collect(),
            outputs: self.outputs.iter().map(|o| o.name().into()).collect(),
            output_units: self.outputs.iter().map(|o| o.unit().into()).collect(),
            modes: self.modes.clone(),
            states: self.states.clone(),
            blocks_in: self.blocks_in.clone(),
            left_out: self.left_out.clone(),
            rig: self.rig.clone(),
            model: self.model.clone(),
            adc: self.adc,
            dac: self.dac,
            timing: TIMING.into(),
        }
    }

    /// The plant as JSON: `A`, `B`, `C`, `D` (arrays of rows), `Ts`, names, units, modes,
    /// state layout, blocks in and left out.
    pub fn to_json(&self) -> Result<String, TwinError> {
        serde_json::to_string_pretty(&self.file()).map_err(|e| TwinError::Serialize(e.to_string()))
    }

    /// Write the plant to `path` as JSON or `.npz` by its extension. The `.npz` holds `A`, `B`,
    /// `C`, `D` (float64, 2-D), `Ts` (0-d), `inputs`, `outputs`, their units (unicode arrays),
    /// `mode_frequency_hz`, `mode_damping_ratio` (1-D) and `meta` (the JSON metadata, a
    /// unicode scalar).
    pub fn write(&self, path: &Path) -> Result<(), TwinError> {
        let io = |e: std::io::Error| TwinError::Io {
            path: path.display().to_string(),
            source: e,
        };
        match PlantFormat::of(path)? {
            PlantFormat::Json => {
                let text = self.to_json()?;
                std::fs::write(path, text + "\n").map_err(io)
            }
            PlantFormat::Npz => {
                let mut meta = self.file();
                (meta.a, meta.b, meta.c, meta.d) = (vec![], vec![], vec![], vec![]);
                let meta = serde_json::to_string(&meta)
                    .map_err(|e| TwinError::Serialize(e.to_string()))?;
                let file = std::fs::File::create(path).map_err(io)?;
                let mut npz = zip::ZipWriter::new(std::io::BufWriter::new(file));
                for (name, m) in [
                    ("A", &self.a),
                    ("B", &self.b),
                    ("C", &self.c),
                    ("D", &self.d),
                ] {
                    write_matrix(&mut npz, name, m).map_err(io)?;
                }
                write_f64(&mut npz, "Ts", &[], &[self.ts_s]).map_err(io)?;
                let freq: Vec<f64> = self.modes.iter().map(|m| m.frequency_hz).collect();
                let zeta: Vec<f64> = self.modes.iter().map(|m| m.damping_ratio).collect();
                write_f64(&mut npz, "mode_frequency_hz", &[freq.len() as u64], &freq)
                    .map_err(io)?;
                write_f64(&mut npz, "mode_damping_ratio", &[zeta.len() as u64], &zeta)
                    .map_err(io)?;
                let names = |v: Vec<&str>| v.into_iter().map(String::from).collect::<Vec<_>>();
                write_strings(
                    &mut npz,
                    "inputs",
                    &names(self.inputs.iter().map(|i| i.name()).collect()),
                )
                .map_err(io)?;
                write_strings(
                    &mut npz,
                    "input_units",
                    &names(self.inputs.iter().map(|i| i.unit()).collect()),
                )
                .map_err(io)?;
                write_strings(
                    &mut npz,
                    "outputs",
                    &names(self.outputs.iter().map(|o| o.name()).collect()),
                )
                .map_err(io)?;
                write_strings(
                    &mut npz,
                    "output_units",
                    &names(self.outputs.iter().map(|o| o.unit()).collect()),
                )
                .map_err(io)?;
                write_string_scalar(&mut npz, "meta", &meta).map_err(io)?;
                let mut out = npz.finish().map_err(|e| io(std::io::Error::other(e)))?;
                std::io::Write::flush(&mut out).map_err(io)
            }
        }
    }
}

/// An `.npz` being written: a zip archive (stored, as `np.savez` writes it) of `.npy` members.
type Npz = zip::ZipWriter<std::io::BufWriter<std::fs::File>>;

fn member(npz: &mut Npz, name: &str, npy: &[u8]) -> std::io::Result<()> {
    let options =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    npz.start_file(format!("{name}.npy"), options)
        .map_err(std::io::Error::other)?;
    std::io::Write::write_all(npz, npy)
}

fn write_f64(npz: &mut Npz, name: &str, shape: &[u64], data: &[f64]) -> std::io::Result<()> {
    use npyz::WriterBuilder;
    let mut buf = Vec::new();
    {
        let mut w = npyz::WriteOptions::<f64>::new()
            .default_dtype()
            .shape(shape)
            .writer(&mut buf)
            .begin_nd()?;
        w.extend(data.iter().copied())?;
        w.finish()?;
    }
    member(npz, name, &buf)
}

fn write_matrix(npz: &mut Npz, name: &str, m: &DMatrix<f64>) -> std::io::Result<()> {
    // Row-major (C order), as NumPy lays out a 2-D array by default.
    let data: Vec<f64> = (0..m.nrows())
        .flat_map(|r| m.row(r).iter().copied().collect::<Vec<_>>())
        .collect();
    write_f64(npz, name, &[m.nrows() as u64, m.ncols() as u64], &data)
}

fn write_unicode(npz: &mut Npz, name: &str, shape: &[u64], v: &[&str]) -> std::io::Result<()> {
    use npyz::WriterBuilder;
    let len = v
        .iter()
        .map(|s| s.chars().count())
        .max()
        .unwrap_or(1)
        .max(1);
    let ty = format!("<U{len}")
        .parse::<npyz::TypeStr>()
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    let mut buf = Vec::new();
    {
        let mut w = npyz::WriteOptions::<str>::new()
            .dtype(npyz::DType::Plain(ty))
            .shape(shape)
            .writer(&mut buf)
            .begin_nd()?;
        for s in v {
            w.push(*s)?;
        }
        w.finish()?;
    }
    member(npz, name, &buf)
}

fn write_strings(npz: &mut Npz, name: &str, v: &[String]) -> std::io::Result<()> {
    let refs: Vec<&str> = v.iter().map(String::as_str).collect();
    write_unicode(npz, name, &[v.len() as u64], &refs)
}

fn write_string_scalar(npz: &mut Npz, name: &str, s: &str) -> std::io::Result<()> {
    write_unicode(npz, name, &[], &[s])
}

impl ExportedPlant {
    /// Step the plant from rest on `u` (one row per tick, one entry per input): y[k] for each
    /// tick (before the tick's input acts, as the loop reads it).
    pub fn respond(&self, u: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let mut x = nalgebra::DVector::<f64>::zeros(self.order());
        let mut out = Vec::with_capacity(u.len());
        for uk in u {
            let uk = nalgebra::DVector::from_column_slice(uk);
            let y = &self.c * &x + &self.d * &uk;
            out.push(y.iter().copied().collect());
            x = &self.a * &x + &self.b * &uk;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::linear_twin::LinearBeam;
    use crate::model::{Excitation, TwinBackend};
    use hw::Backend;

    /// The plant stepped on the D/A commands and tip forces the twin's backend saw equals the
    /// linear twin behind its signal chain: the beam's outputs to 1e-9 (relative to their
    /// peak), the A/D channels after the same quantisation code for code.
    #[test]
    fn the_plant_equals_the_linear_twin_behind_its_chain() {
        let mut cfg = BeamConfig::qiu2009();
        cfg.signal_chain.accelerometer.noise_rms_v = 0.0;
        cfg.signal_chain.pzt_sensor.noise_rms_v = 0.0;
        let (twin, _) = plant_twin(&cfg, ModeChoice::Band).expect("twin");
        let plant = plant_of_twin(
            &cfg,
            &twin,
            &PlantInput::ALL,
            &PlantOutput::ALL,
            "linear:4".into(),
        )
        .expect("plant");
        let mut be =
            TwinBackend::new(LinearBeam::new(twin.clone()), Excitation::None).expect("backend");
        let (mut u, mut seen) = (Vec::new(), Vec::new());
        let ticks = 1500;
        for k in 0..ticks {
            let s = be.read_sample().expect("sample");
            let p = be.probes();
            seen.push([
                s.accel_v,
                s.pzt_sensor_v,
                p.tip_deflection_m.unwrap_or(f64::NAN),
                p.tip_accel_mps2.unwrap_or(f64::NAN),
            ]);
            let t = k as f64 * cfg.twin.tick_s;
            let dac = 2.0 * (std::f64::consts::TAU * (2.0 + 10.0 * t) * t).sin();
            be.write_command(&controller::Command { dac_v: dac })
                .expect("write");
            let force = if k == 700 { 0.01 } else { 0.0 };
            be.tap(force);
            u.push(vec![be.drive().dac_out_v, force / cfg.twin.tick_s]);
            be.tick().expect("tick");
        }
        let y = plant.respond(&u);
        let adc = &cfg.signal_chain.adc;
        for j in 0..4 {
            let peak = seen.iter().map(|r| r[j].abs()).fold(0.0, f64::max);
            assert!(peak > 0.0);
            for (k, (r, yk)) in seen.iter().zip(&y).enumerate() {
                let want = if j < 2 { adc.quantise(yk[j]) } else { yk[j] };
                assert!(
                    (r[j] - want).abs() <= 1e-9 * peak,
                    "output {} at tick {k}: twin {} plant {want}",
                    PlantOutput::ALL[j].name(),
                    r[j]
                );
            }
        }
    }

    #[test]
    fn bad_lists_and_mode_counts_are_refused_naming_the_argument() {
        for (r, name) in [
            (parse_inputs("dac_v,volts").map(|_| ()), "inputs"),
            (parse_inputs("dac_v,dac_v").map(|_| ()), "inputs"),
            (parse_outputs("accel").map(|_| ()), "outputs"),
            (ModeChoice::parse("0").map(|_| ()), "modes"),
            (ModeChoice::parse("two").map(|_| ()), "modes"),
            (PlantFormat::of(Path::new("p.mat")).map(|_| ()), "output"),
        ] {
            match r {
                Err(TwinError::Argument { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{name}: {other:?}"),
            }
        }
        assert_eq!(
            parse_outputs("pzt_sensor_v, accel_v").expect("parses"),
            vec![PlantOutput::PztSensorV, PlantOutput::AccelV]
        );
    }
}
