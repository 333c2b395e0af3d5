//! Linear analysis of the closed loop on the twin itself.
//!
//! [`plant_model`] linearises one control tick of the rapier beam by central differences —
//! state x = [θ; θ̇] plus the last tick's tip acceleration and the acceleration estimate's
//! deflection history (three substeps: it is part of the twin's state), input the actuator voltage held
//! over the tick (zero-order hold, as the D/A does) — and puts the signal chain's linear part
//! around it: amplifier gain in front; the accelerometer lag, charge sensitivity and 0.03 Hz
//! high-pass behind. Closing a law's own discrete model ([`controller::Controller::linear_model`])
//! around it gives the closed-loop eigenvalues: the twin's small-signal behaviour exactly, with
//! saturation, dead zone, quantisation and noise left out.

use controller::analysis::{
    close_loop, close_loop_multi, discrete_modes, spectral_radius, DiscreteMode, LawModel,
    MultiPlant, Plant, Siso,
};
use controller::{Controller, DelayLine, HighPass1, Input};
use nalgebra::{DMatrix, DVector, RowDVector};

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::chain::{Beam, ChainState};
use crate::model::linear_twin::LinearModel;

/// Which sensor channel the plant model outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Accelerometer A/D volts.
    Accelerometer,
    /// PZT-sensor A/D volts.
    PztSensor,
}

impl Channel {
    /// The channel a law's input reads.
    pub fn of(input: Input) -> Channel {
        match input {
            Input::Accelerometer => Channel::Accelerometer,
            Input::PztSensor => Channel::PztSensor,
        }
    }
}

fn numerical(message: impl Into<String>) -> TwinError {
    TwinError::Numerical {
        what: "loop analysis",
        message: message.into(),
    }
}

/// The beam over one tick: input actuator volts, output tip acceleration (m/s²) for
/// `Channel::Accelerometer` or PZT charge (C) for `Channel::PztSensor`.
pub fn beam_tick_model(beam: &mut Beam, channel: Channel) -> Result<Siso, TwinError> {
    let n = beam.layout().segments();
    let rest = ChainState {
        angle_rad: vec![0.0; n],
        rate_rad_s: vec![0.0; n],
    };
    let eps_rad = 1e-7;
    let eps_rate = eps_rad / beam.config().twin.tick_s;
    let eps_w = eps_rad * beam.config().accelerometer.position_m;
    let eps_v = 1e-2;
    // State layout: θ (n), θ̇ (n), the tick's accel (1, output only), the deflection history (3).
    let hist = 2 * n + 1;
    let m = hist + 3;
    // Probe k < m perturbs state k (the accel entry has no column: nothing reads it); k = m is
    // the input. Rows: the state after the tick.
    let probe = |beam: &mut Beam, k: usize, sign: f64| -> Result<Vec<f64>, TwinError> {
        let mut s = rest.clone();
        let mut w = [0.0; 3];
        let mut v = 0.0;
        if k < n {
            s.angle_rad[k] = sign * eps_rad;
        } else if k < 2 * n {
            s.rate_rad_s[k - n] = sign * eps_rate;
        } else if (hist..m).contains(&k) {
            w[k - hist] = sign * eps_w;
        } else {
            v = sign * eps_v;
        }
        beam.set_state(&s)?;
        beam.set_accel_history_m(w);
        beam.set_tip_force(0.0);
        beam.set_actuator_voltage(v);
        let out = beam.step();
        let st = beam.state();
        let mut row: Vec<f64> = st.angle_rad.into_iter().chain(st.rate_rad_s).collect();
        row.push(out.tip_accel_mps2);
        row.extend(beam.accel_history_m());
        Ok(row)
    };
    let mut a = DMatrix::zeros(m, m);
    let mut b = DVector::zeros(m);
    for k in (0..=m).filter(|&k| k != 2 * n) {
        let plus = probe(beam, k, 1.0)?;
        let minus = probe(beam, k, -1.0)?;
        let scale = if k < n {
            eps_rad
        } else if k < 2 * n {
            eps_rate
        } else if k < m {
            eps_w
        } else {
            eps_v
        };
        for r in 0..m {
            let d = (plus[r] - minus[r]) / (2.0 * scale);
            if k < m {
                a[(r, k)] = d;
            } else {
                b[r] = d;
            }
        }
    }
    beam.set_actuator_voltage(0.0);
    beam.set_state(&rest)?;
    if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return Err(numerical("non-finite tick linearisation"));
    }
    let mut c = RowDVector::zeros(m);
    match channel {
        Channel::Accelerometer => c[2 * n] = 1.0,
        Channel::PztSensor => {
            // Charge = K_s · Σ w_j θ_j of the state after the tick.
            let k = beam.config().sensor_factor_c_per_rad();
            for (j, w) in beam.layout().sensor_weights.iter().enumerate() {
                c[j] = k * w;
            }
        }
    }
    Ok(Siso { a, b, c, d: 0.0 })
}

/// The plant the controller sees: D/A volts → A/D volts on `channel`, linear part only.
pub fn plant_model(beam: &mut Beam, channel: Channel) -> Result<Plant, TwinError> {
    let cfg = beam.config().clone();
    let beam_m = beam_tick_model(beam, channel)?;
    plant_of(&cfg, beam_m, channel)
}

/// [`plant_model`] of the linear twin (a sweep's perturbed rig): its tick model, exactly.
pub fn linear_plant(
    cfg: &BeamConfig,
    model: &std::sync::Arc<LinearModel>,
    channel: Channel,
) -> Result<Plant, TwinError> {
    plant_of(cfg, model.tick_siso(channel == Channel::PztSensor), channel)
}

/// The plant on every channel `law` reads, one output row each in its input order: the
/// beam's tick model shared, each channel's sensor chain behind it (a two-input state-space
/// law sees both the accelerometer and the PZT sensor of the same beam).
pub fn plant_for(beam: &mut Beam, law: &LawModel) -> Result<MultiPlant, TwinError> {
    let cfg = beam.config().clone();
    let mut parts = Vec::new();
    for i in &law.inputs {
        let ch = Channel::of(*i);
        let beam_m = beam_tick_model(beam, ch)?;
        let nb = beam_m.order();
        parts.push((nb, plant_of(&cfg, beam_m, ch)?.0));
    }
    merge(&parts)
}

/// [`plant_for`] on the linear twin (a sweep's perturbed rig).
pub fn linear_plant_for(
    cfg: &BeamConfig,
    model: &std::sync::Arc<LinearModel>,
    law: &LawModel,
) -> Result<MultiPlant, TwinError> {
    let mut parts = Vec::new();
    for i in &law.inputs {
        let ch = Channel::of(*i);
        let beam_m = model.tick_siso(ch == Channel::PztSensor);
        let nb = beam_m.order();
        parts.push((nb, plant_of(cfg, beam_m, ch)?.0));
    }
    merge(&parts)
}

/// One multi-output plant from single-output plants that share their first `nb` states (the
/// beam) and each append their own sensor's: [beam; sensor 1; sensor 2 …].
fn merge(parts: &[(usize, Siso)]) -> Result<MultiPlant, TwinError> {
    let Some((nb, first)) = parts.first() else {
        return Err(numerical("a law with no input channel"));
    };
    let nb = *nb;
    let total = nb + parts.iter().map(|(_, p)| p.order() - nb).sum::<usize>();
    let mut a = DMatrix::zeros(total, total);
    let mut b = DVector::zeros(total);
    let mut c = DMatrix::zeros(parts.len(), total);
    a.view_mut((0, 0), (nb, nb))
        .copy_from(&first.a.view((0, 0), (nb, nb)));
    b.rows_mut(0, nb).copy_from(&first.b.rows(0, nb));
    let mut at = nb;
    for (i, (_, p)) in parts.iter().enumerate() {
        let s = p.order() - nb;
        a.view_mut((at, 0), (s, nb))
            .copy_from(&p.a.view((nb, 0), (s, nb)));
        a.view_mut((at, at), (s, s))
            .copy_from(&p.a.view((nb, nb), (s, s)));
        b.rows_mut(at, s).copy_from(&p.b.rows(nb, s));
        for j in 0..nb {
            c[(i, j)] = p.c[j];
        }
        for j in 0..s {
            c[(i, at + j)] = p.c[nb + j];
        }
        if p.d != 0.0 {
            return Err(numerical("the plant must have no feed-through"));
        }
        at += s;
    }
    Ok(MultiPlant { a, b, c })
}

/// The signal chain's linear part around a beam tick model: amplifier gain in front, the
/// sensor behind.
fn plant_of(cfg: &BeamConfig, beam_m: Siso, channel: Channel) -> Result<Plant, TwinError> {
    let sc = &cfg.signal_chain;
    let dt = cfg.twin.tick_s;
    let map = |e: controller::ControllerError| numerical(e.to_string());
    let amp = Siso::gain(sc.amplifier.gain);
    let sensor = match channel {
        Channel::Accelerometer => DelayLine::new(sc.accelerometer.lag_s, dt)
            .map_err(map)?
            .linear()
            .then(&Siso::gain(
                sc.accelerometer.sensitivity_c_per_mps2 * sc.accelerometer.charge_amp_gain_v_per_c,
            ))
            .then(
                &HighPass1::new(sc.accelerometer.highpass_hz, dt)
                    .map_err(map)?
                    .linear(),
            ),
        Channel::PztSensor => Siso::gain(sc.pzt_sensor.charge_amp_gain_v_per_c).then(
            &HighPass1::new(sc.pzt_sensor.highpass_hz, dt)
                .map_err(map)?
                .linear(),
        ),
    };
    Ok(Plant(amp.then(&beam_m).then(&sensor)))
}

/// Closed-loop modes of a law on a plant.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopModes {
    /// All oscillatory and real modes, by frequency.
    pub modes: Vec<DiscreteMode>,
    /// Largest |λ| (< 1: stable).
    pub spectral_radius: f64,
}

impl LoopModes {
    /// Stable (all |λ| < 1)?
    pub fn stable(&self) -> bool {
        self.spectral_radius < 1.0
    }

    /// The closed-loop mode nearest `f_hz` (the beam's mode i after closing the loop).
    pub fn nearest(&self, f_hz: f64) -> Option<DiscreteMode> {
        self.modes
            .iter()
            .filter(|m| m.eigenvalue.im > 0.0)
            .min_by(|a, b| {
                (a.frequency_hz - f_hz)
                    .abs()
                    .total_cmp(&(b.frequency_hz - f_hz).abs())
            })
            .copied()
    }
}

/// Close a law's multi-input model around the plant on its channels ([`plant_for`]).
pub fn closed_loop_model(
    plant: &MultiPlant,
    law: &LawModel,
    dt_s: f64,
) -> Result<LoopModes, TwinError> {
    let a = close_loop_multi(plant, law).map_err(|e| numerical(e.to_string()))?;
    Ok(LoopModes {
        modes: discrete_modes(&a, dt_s),
        spectral_radius: spectral_radius(&a),
    })
}

/// A law's model on its own channels, or why it has none.
pub fn law_model_of(law: &dyn Controller) -> Result<LawModel, TwinError> {
    law.law_model().ok_or_else(|| {
        numerical(format!(
            "law `{}` switches with sgn(·), which has no small-signal model; analyse its \
             saturated variant (law = \"vsc_saturated\") instead",
            law.name()
        ))
    })
}

/// Close `law` around `plant` and read the modes.
pub fn closed_loop(plant: &Plant, law: &dyn Controller, dt_s: f64) -> Result<LoopModes, TwinError> {
    let k = law.linear_model().ok_or_else(|| {
        numerical(format!(
            "law `{}` switches with sgn(·), which has no small-signal model; analyse its \
             saturated variant (law = \"vsc_saturated\") instead",
            law.name()
        ))
    })?;
    let a = close_loop(plant, &k).map_err(|e| numerical(e.to_string()))?;
    Ok(LoopModes {
        modes: discrete_modes(&a, dt_s),
        spectral_radius: spectral_radius(&a),
    })
}
