//! `beamtwin design lqg`: a steady-state Kalman filter and an LQR on the reduced plant
//! ([`crate::analysis::plant`]: the lowest K band modes, the acceleration estimate, the lag's
//! delay states, the high-pass filters), written as a `state_space` law.
//!
//! The loop reads y[k], then writes u[k] in the same tick (hw's read → law → write → tick),
//! and the plant has no feed-through, so the filter is the *current* estimator: with ξ[k] =
//! x̂[k|k−1], x̂[k|k] = ξ + M(y − Cξ), u = −K x̂[k|k], ξ[k+1] = A x̂[k|k] + B u — the law
//! x[k+1] = (A − BK)(I − MC) x + (A − BK) M y, u = −K(I − MC) x − KM y. `Estimator::Predictor`
//! gives the one-tick-later form (u = −K ξ, D = 0).
//!
//! Weights: `q[i]` on mode i's tip velocity squared (its share of the deflection at the
//! accelerometer times ω_i; V² per (m/s)²), `r` on the command squared (per V²). Noise: a white
//! tip force (N rms per tick) and a fictitious one at the D/A (V rms; more of it makes the
//! filter trust the model's input less, a robustness knob), the sensors' noise from the rig
//! file with the A/D's quantisation (LSB²/12).

use std::sync::Arc;

use controller::analysis::discrete_modes;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::analysis::plant::{
    plant_of_twin, plant_twin, ExportedPlant, ModeChoice, PlantInput, PlantOutput,
};
use crate::analysis::riccati::{dlqe, dlqr};
use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::linear_twin::{LinearModel, TickOutput};

/// Which estimator form the law takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Estimator {
    /// x̂[k|k]: the law uses y[k] in u[k] (the loop's timing; the default).
    #[default]
    Current,
    /// x̂[k|k−1]: u[k] from y[k−1] and before (D = 0).
    Predictor,
}

/// What to design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LqgSpec {
    /// Beam modes of the design plant (lowest first).
    pub modes: usize,
    /// The law's inputs: `accel_v`, `pzt_sensor_v` or both.
    pub sensors: Vec<String>,
    /// Weight on each mode's tip velocity² (V²/(m/s)²), mode 1 first; missing: 0.
    pub q: Vec<f64>,
    /// Weight on the command² (per V²).
    pub r: f64,
    /// Tip-force process noise (N rms per tick).
    pub force_noise_n: f64,
    /// Fictitious process noise at the D/A (V rms per tick).
    pub input_noise_v: f64,
    /// Scale on the rig's sensor noise (with quantisation) in the filter.
    pub sensor_noise_scale: f64,
    /// Estimator form.
    pub estimator: Estimator,
    /// The law's `dac_limit_v`.
    pub dac_limit_v: f64,
}

/// One band mode, open loop and with the law (the design's prediction on the full linear twin).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictedMode {
    /// Mode number.
    pub mode: usize,
    /// Open-loop frequency (Hz).
    pub open_hz: f64,
    /// Open-loop damping ratio.
    pub open_damping_ratio: f64,
    /// Closed-loop frequency (Hz): the least damped closed-loop pole within ±15 % of the
    /// open-loop mode (the nearest if none is).
    pub closed_hz: f64,
    /// Closed-loop damping ratio.
    pub closed_damping_ratio: f64,
}

/// A finished design.
#[derive(Debug, Clone)]
pub struct LqgDesign {
    /// What was asked.
    pub spec: LqgSpec,
    /// The design plant (inputs `dac_v`, `tip_force_n`; outputs the sensors).
    pub plant: ExportedPlant,
    /// LQR gain (u = −K x̂).
    pub k: DMatrix<f64>,
    /// Its Riccati solution.
    pub x: DMatrix<f64>,
    /// Filter measurement-update gain M.
    pub m: DMatrix<f64>,
    /// The filter's a-priori error covariance.
    pub p: DMatrix<f64>,
    /// The law: x⁺ = A x + B y, u = C x + D y.
    pub law_a: DMatrix<f64>,
    /// Law input matrix.
    pub law_b: DMatrix<f64>,
    /// Law output row.
    pub law_c: DMatrix<f64>,
    /// Law feed-through.
    pub law_d: DMatrix<f64>,
    /// Predicted closed-loop band table on the full linear twin.
    pub band: Vec<PredictedMode>,
    /// Largest |λ| of that closed loop.
    pub closed_spectral_radius: f64,
    /// Largest |λ| of the law's own A.
    pub law_spectral_radius: f64,
    /// The LQR's state weight (n × n) and command weight (1 × 1).
    pub q_weight: DMatrix<f64>,
    /// The LQR's command weight.
    pub r_weight: DMatrix<f64>,
    /// The filter's noise input matrix (columns: tip force, D/A) and its covariance.
    pub noise_g: DMatrix<f64>,
    /// Process-noise covariance (2 × 2).
    pub noise_w: DMatrix<f64>,
    /// Measurement-noise covariance (one per sensor).
    pub noise_v: DMatrix<f64>,
    /// The rig's amplifier gain (V/V).
    pub amplifier_gain: f64,
    /// The rig's accelerometer lag (s).
    pub lag_s: f64,
}

fn arg(name: &'static str, message: impl Into<String>) -> TwinError {
    TwinError::Argument {
        name,
        message: message.into(),
    }
}

fn sensor_outputs(sensors: &[String]) -> Result<Vec<PlantOutput>, TwinError> {
    if sensors.is_empty() {
        return Err(arg("sensors", "name accel_v, pzt_sensor_v or both"));
    }
    let mut out = Vec::new();
    for s in sensors {
        let o = match s.as_str() {
            "accel_v" => PlantOutput::AccelV,
            "pzt_sensor_v" => PlantOutput::PztSensorV,
            other => {
                return Err(arg(
                    "sensors",
                    format!("`{other}` is not a law input (accel_v, pzt_sensor_v)"),
                ))
            }
        };
        if out.contains(&o) {
            return Err(arg("sensors", format!("`{s}` is named twice")));
        }
        out.push(o);
    }
    Ok(out)
}

fn check(spec: &LqgSpec) -> Result<(), TwinError> {
    if spec.modes == 0 {
        return Err(arg("modes", "keep at least one mode"));
    }
    if spec.q.is_empty() || spec.q.iter().any(|q| !(q.is_finite() && *q >= 0.0)) {
        return Err(arg(
            "q",
            "weights must be finite and ≥ 0, one per mode (mode 1 first)",
        ));
    }
    if spec.q.len() > spec.modes {
        return Err(arg(
            "q",
            format!("{} weights for {} modes", spec.q.len(), spec.modes),
        ));
    }
    if spec.q.iter().all(|q| *q == 0.0) {
        return Err(arg("q", "at least one weight must be positive"));
    }
    for (name, v, zero_ok) in [
        ("r", spec.r, false),
        ("noise", spec.force_noise_n, false),
        ("input_noise", spec.input_noise_v, true),
        ("sensor_noise_scale", spec.sensor_noise_scale, false),
        ("dac_limit", spec.dac_limit_v, false),
    ] {
        if !(v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0))) {
            return Err(arg(
                name,
                format!(
                    "must be finite and {}, got {v}",
                    if zero_ok { "≥ 0" } else { "> 0" }
                ),
            ));
        }
    }
    Ok(())
}

/// The noise a Kalman filter on the twin's plant assumes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KalmanNoise {
    /// Tip-force process noise (N rms per tick).
    pub force_noise_n: f64,
    /// Fictitious process noise at the D/A (V rms per tick).
    pub input_noise_v: f64,
    /// Scale on the rig's sensor noise (with the A/D's quantisation).
    pub sensor_noise_scale: f64,
}

/// A steady-state Kalman filter on a plant of [`plant_of_twin`] (inputs `dac_v`,
/// `tip_force_n`), its measurements the plant's outputs `sensors` (each an output row).
#[derive(Debug, Clone, PartialEq)]
pub struct KalmanFilter {
    /// The plant rows measured, in the order of `sensors`.
    pub rows: Vec<usize>,
    /// Measurement-update gain M (x̂[k|k] = x̂[k|k−1] + M (y − C x̂[k|k−1])).
    pub m: DMatrix<f64>,
    /// A-priori error covariance.
    pub p: DMatrix<f64>,
    /// Innovation covariance S = C P Cᵀ + V.
    pub s: DMatrix<f64>,
    /// Noise input matrix (columns: tip force, D/A).
    pub g: DMatrix<f64>,
    /// Process-noise covariance (2 × 2).
    pub w: DMatrix<f64>,
    /// Measurement-noise covariance (one per sensor): the rig's sensor noise and the A/D's
    /// quantisation (LSB²/12), scaled.
    pub v: DMatrix<f64>,
}

/// The steady-state Kalman filter of `plant` measured on `sensors` (`accel_v`,
/// `pzt_sensor_v`): a white tip force and a fictitious D/A noise in, the rig's sensor noise
/// with quantisation out — the one filter design, for the LQG law and for shadow mode.
pub fn kalman_filter(
    cfg: &BeamConfig,
    plant: &ExportedPlant,
    sensors: &[PlantOutput],
    noise: &KalmanNoise,
) -> Result<KalmanFilter, TwinError> {
    let col = |i: PlantInput| plant.inputs.iter().position(|x| *x == i);
    let (Some(iu), Some(iw)) = (col(PlantInput::DacV), col(PlantInput::TipForceN)) else {
        return Err(arg(
            "plant",
            "a Kalman filter needs the plant's dac_v and tip_force_n inputs",
        ));
    };
    let mut rows = Vec::new();
    for s in sensors {
        match plant.outputs.iter().position(|o| o == s) {
            Some(r) if matches!(s, PlantOutput::AccelV | PlantOutput::PztSensorV) => rows.push(r),
            _ => {
                return Err(arg(
                    "sensors",
                    format!("`{}` is not a measured output of the plant", s.name()),
                ))
            }
        }
    }
    let n = plant.order();
    let c = plant.c.select_rows(&rows);
    let sc = &cfg.signal_chain;
    let lsb2 = sc.adc.lsb_v().powi(2) / 12.0;
    let v = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        sensors.len(),
        sensors.iter().map(|s| {
            let rms = match s {
                PlantOutput::AccelV => sc.accelerometer.noise_rms_v,
                _ => sc.pzt_sensor.noise_rms_v,
            };
            noise.sensor_noise_scale * (rms * rms + lsb2)
        }),
    ));
    let mut g = DMatrix::<f64>::zeros(n, 2);
    g.column_mut(0).copy_from(&plant.b.column(iw));
    g.column_mut(1).copy_from(&plant.b.column(iu));
    let w = DMatrix::from_row_slice(
        2,
        2,
        &[
            noise.force_noise_n.powi(2),
            0.0,
            0.0,
            noise.input_noise_v.powi(2),
        ],
    );
    let (m, p) = dlqe(&plant.a, &g, &c, &w, &v)?;
    let s = &c * &p * c.transpose() + &v;
    Ok(KalmanFilter {
        rows,
        m,
        p,
        s,
        g,
        w,
        v,
    })
}

/// Design the LQG of `spec` on `cfg`'s twin.
pub fn design_lqg(cfg: &BeamConfig, spec: &LqgSpec) -> Result<LqgDesign, TwinError> {
    check(spec)?;
    let sensors = sensor_outputs(&spec.sensors)?;
    let (twin, label) = plant_twin(cfg, ModeChoice::BandFirst(spec.modes))?;
    let plant = plant_of_twin(
        cfg,
        &twin,
        &[PlantInput::DacV, PlantInput::TipForceN],
        &sensors,
        label,
    )?;
    let n = plant.order();
    let a = &plant.a;
    let bu = plant.b.columns(0, 1).into_owned();
    let c = &plant.c;

    // Q: mode i's tip velocity, ω_i times its share of the deflection after a tick.
    let defl = twin.tick_model(&[TickOutput::TipDeflection]);
    let row = defl.a.row(twin.order() + 3);
    let mut q = DMatrix::<f64>::zeros(n, n);
    for (i, w) in spec.q.iter().enumerate() {
        let mode = &plant.modes[i];
        let omega = std::f64::consts::TAU * mode.frequency_hz;
        let j = mode.first_state;
        let r2 = DMatrix::from_row_slice(1, 2, &[row[j] * omega, row[j + 1] * omega]);
        let blk = r2.transpose() * &r2 * *w;
        let mut view = q.view_mut((j, j), (2, 2));
        view += blk;
    }
    let r = DMatrix::from_element(1, 1, spec.r);
    let (k, x) = dlqr(a, &bu, &q, &r)?;

    let KalmanFilter { m, p, g, w, v, .. } = kalman_filter(
        cfg,
        &plant,
        &sensors,
        &KalmanNoise {
            force_noise_n: spec.force_noise_n,
            input_noise_v: spec.input_noise_v,
            sensor_noise_scale: spec.sensor_noise_scale,
        },
    )?;

    let id = DMatrix::<f64>::identity(n, n);
    let abk = a - &bu * &k;
    let (law_a, law_b, law_c, law_d) = match spec.estimator {
        Estimator::Current => {
            let imc = &id - &m * c;
            (&abk * &imc, &abk * &m, -(&k * &imc), -(&k * &m))
        }
        Estimator::Predictor => {
            let l = a * &m;
            (
                &abk - &l * c,
                l,
                -k.clone(),
                DMatrix::zeros(1, sensors.len()),
            )
        }
    };
    let law_spectral_radius = controller::analysis::spectral_radius(&law_a);
    let (band, closed_spectral_radius) = predict(cfg, &sensors, &law_a, &law_b, &law_c, &law_d)?;
    Ok(LqgDesign {
        spec: spec.clone(),
        plant,
        k,
        x,
        m,
        p,
        law_a,
        law_b,
        law_c,
        law_d,
        band,
        closed_spectral_radius,
        law_spectral_radius,
        q_weight: q,
        r_weight: r,
        noise_g: g,
        noise_w: w,
        noise_v: v,
        amplifier_gain: cfg.signal_chain.amplifier.gain,
        lag_s: cfg.signal_chain.accelerometer.lag_s,
    })
}

/// The closed loop of a law (x⁺ = A x + B y, u = C x + D y on `sensors`) around the full linear
/// twin's plant: the band table and the spectral radius.
pub fn predict(
    cfg: &BeamConfig,
    sensors: &[PlantOutput],
    la: &DMatrix<f64>,
    lb: &DMatrix<f64>,
    lc: &DMatrix<f64>,
    ld: &DMatrix<f64>,
) -> Result<(Vec<PredictedMode>, f64), TwinError> {
    let (full, _) = plant_twin(cfg, ModeChoice::All)?;
    let (band, _) = plant_twin(cfg, ModeChoice::Band)?;
    let modes: Vec<(f64, f64)> = band
        .blocks()
        .iter()
        .map(|b| (b.frequency_hz, b.damping_ratio))
        .collect();
    predict_on(cfg, &full, sensors, [la, lb, lc, ld], &modes)
}

/// The robustness corners: f1, f2 × (1 ± `df`), the lag ± `dlag_s`, the actuator gain
/// × (1 ± `dgain`) — 16 rigs (the sweep's perturbations, [`crate::model::ModalPerturbation`])
/// — and for each the closed loop's spectral radius with the design's law.
pub fn corners(
    cfg: &BeamConfig,
    design: &LqgDesign,
    df: f64,
    dlag_s: f64,
    dgain: f64,
) -> Result<Vec<(crate::model::ModalPerturbation, f64, f64)>, TwinError> {
    let sensors = sensor_outputs(&design.spec.sensors)?;
    let (full, _) = plant_twin(cfg, ModeChoice::All)?;
    let mut out = Vec::new();
    for i in 0..16u32 {
        let bit = |b: u32| if i >> b & 1 == 1 { 1.0 } else { -1.0 };
        let p = crate::model::ModalPerturbation {
            frequency_scale: vec![1.0 + bit(0) * df, 1.0 + bit(1) * df],
            damping_scale: 1.0,
            actuator_gain_scale: 1.0 + bit(3) * dgain,
        };
        let lag = bit(2) * dlag_s;
        let mut c = cfg.clone();
        c.signal_chain.accelerometer.lag_s = (c.signal_chain.accelerometer.lag_s + lag).max(0.0);
        let twin = Arc::new(full.perturbed(&p)?);
        let law = [&design.law_a, &design.law_b, &design.law_c, &design.law_d];
        let (_, rho) = predict_on(&c, &twin, &sensors, law, &[])?;
        out.push((p, lag, rho));
    }
    Ok(out)
}

fn predict_on(
    cfg: &BeamConfig,
    full: &Arc<LinearModel>,
    sensors: &[PlantOutput],
    [la, lb, lc, ld]: [&DMatrix<f64>; 4],
    band: &[(f64, f64)],
) -> Result<(Vec<PredictedMode>, f64), TwinError> {
    let plant = plant_of_twin(cfg, full, &[PlantInput::DacV], sensors, "linear".into())?;
    let (np, nk) = (plant.order(), la.nrows());
    let mut acl = DMatrix::<f64>::zeros(np + nk, np + nk);
    let (pa, pb, pc) = (&plant.a, &plant.b, &plant.c);
    acl.view_mut((0, 0), (np, np))
        .copy_from(&(pa + pb * ld * pc));
    acl.view_mut((0, np), (np, nk)).copy_from(&(pb * lc));
    acl.view_mut((np, 0), (nk, np)).copy_from(&(lb * pc));
    acl.view_mut((np, np), (nk, nk)).copy_from(la);
    let dt = cfg.twin.tick_s;
    let closed = discrete_modes(&acl, dt);
    let rho = controller::analysis::spectral_radius(&acl);
    let band = band
        .iter()
        .enumerate()
        .filter_map(|(i, &(f, z))| {
            // The least damped closed-loop pole within ±15 % of the mode (the law's own
            // filter poles sit there too, and a tap excites them as much), else the nearest.
            let upper = closed.iter().filter(|c| c.eigenvalue.im > 0.0);
            let c = upper
                .clone()
                .filter(|c| (c.frequency_hz - f).abs() <= 0.15 * f)
                .min_by(|x, y| x.damping_ratio.total_cmp(&y.damping_ratio))
                .or_else(|| {
                    upper.min_by(|x, y| {
                        (x.frequency_hz - f)
                            .abs()
                            .total_cmp(&(y.frequency_hz - f).abs())
                    })
                })?;
            Some(PredictedMode {
                mode: i + 1,
                open_hz: f,
                open_damping_ratio: z,
                closed_hz: c.frequency_hz,
                closed_damping_ratio: c.damping_ratio,
            })
        })
        .collect();
    Ok((band, rho))
}

fn toml_matrix(m: &DMatrix<f64>) -> String {
    let rows: Vec<String> = (0..m.nrows())
        .map(|r| {
            let v: Vec<String> = m.row(r).iter().map(|x| format!("{x:?}")).collect();
            format!("[{}]", v.join(", "))
        })
        .collect();
    format!("[\n  {},\n]", rows.join(",\n  "))
}

impl LqgDesign {
    /// The band table as text lines.
    pub fn band_table(&self) -> Vec<String> {
        let mut out = vec!["mode  open Hz  open zeta  closed Hz  closed zeta  ratio".to_string()];
        for b in &self.band {
            out.push(format!(
                "{:>4}  {:>7.2}  {:>9.4}  {:>9.2}  {:>11.4}  {:>5.2}",
                b.mode,
                b.open_hz,
                b.open_damping_ratio,
                b.closed_hz,
                b.closed_damping_ratio,
                b.closed_damping_ratio / b.open_damping_ratio
            ));
        }
        out
    }

    /// The design as a `state_space` controller file: a header comment (weights, reduced
    /// order, the predicted band table, the plant) and the law with inline matrices.
    /// `command`: the command line that made it (recorded in the header); `notes`: more
    /// header lines.
    pub fn to_toml(&self, command: &str, notes: &[String]) -> String {
        let s = &self.spec;
        let pl = &self.plant;
        let mut h = vec![
            "LQG: steady-state Kalman filter + LQR on the twin's reduced plant, as a state_space law."
                .to_string(),
            format!("Made by: {command}"),
            format!(
                "Plant: {} ({} tick {} s), {} lowest modes ({}), inputs dac_v (x{} amplifier), \
                 sensors {}; {} states including the accelerometer lag {} s as delay states \
                 and the 0.03 Hz high-pass filters (`beamtwin linearize --modes band` gives \
                 the same plant). Redo it for a calibrated rig: beamtwin design lqg --beam \
                 RIG.toml -o lqg.toml.",
                pl.rig,
                pl.model,
                pl.ts_s,
                s.modes,
                pl.modes
                    .iter()
                    .map(|m| format!("{:.2} Hz", m.frequency_hz))
                    .collect::<Vec<_>>()
                    .join(", "),
                self.amplifier_gain,
                s.sensors.join(" + "),
                pl.order(),
                self.lag_s,
            ),
            format!(
                "Weights: q = [{}] on each mode's tip velocity^2 (V^2/(m/s)^2), r = {} on dac_v^2.",
                s.q.iter().map(|q| format!("{q}")).collect::<Vec<_>>().join(", "),
                s.r
            ),
            format!(
                "Noise: tip force {} N rms, D/A {} V rms (fictitious), sensors x{} the rig's \
                 noise with quantisation.",
                s.force_noise_n, s.input_noise_v, s.sensor_noise_scale
            ),
            format!(
                "Estimator: {} (x = {}); law order {}, spectral radius of its A {:.6}.",
                match s.estimator {
                    Estimator::Current => "current, u[k] uses y[k]",
                    Estimator::Predictor => "predictor, u[k] from y up to k-1",
                },
                "x_hat[k|k-1]",
                self.law_a.nrows(),
                self.law_spectral_radius
            ),
            format!(
                "Predicted closed loop on the full linear twin (every mode; spectral radius {:.6}):",
                self.closed_spectral_radius
            ),
        ];
        h.extend(self.band_table().into_iter().map(|l| format!("  {l}")));
        h.extend(notes.iter().cloned());
        let mut out = String::new();
        for line in h {
            out += "# ";
            out += &line;
            out += "\n";
        }
        let inputs: Vec<String> = s.sensors.iter().map(|x| format!("\"{x}\"")).collect();
        out += &format!(
            "law = \"state_space\"\ndac_limit_v = {:?}\n\n[state_space]\ninputs = [{}]\ngain = 1.0\nts_s = {:?}\n",
            s.dac_limit_v,
            inputs.join(", "),
            pl.ts_s
        );
        for (name, m) in [
            ("a", &self.law_a),
            ("b", &self.law_b),
            ("c", &self.law_c),
            ("d", &self.law_d),
        ] {
            out += &format!("{name} = {}\n", toml_matrix(m));
        }
        out
    }
}
