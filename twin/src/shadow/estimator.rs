//! The estimator: a bank of three steady-state Kalman filters on the one exported plant
//! ([`crate::analysis::plant`], the model `beamtwin linearize` writes; designed by
//! [`crate::analysis::lqg::kalman_filter`], the LQG law's own filter design) — one on both
//! sensors (the estimate, the innovations, the NIS), one on each sensor alone (which of them
//! stays consistent names a faulty channel) — and the virtual sensors read off its state.
//! Sans I/O: fed each tick's command and measurements ([`ShadowInput`]), it returns what it
//! estimates ([`ShadowStep`]).
//!
//! Timing as the loop's (read → law → write → tick): at tick k the filter predicts y[k] from
//! ξ = x̂[k|k−1], updates with the measured y[k], then ξ ← A x̂[k|k] + B u[k] with u[k] the
//! command held over the tick (the D/A command, quantised as the D/A does, plus the signal
//! generator's voltage when the backend reports it).

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};

use crate::analysis::lqg::{kalman_filter, KalmanNoise};
use crate::analysis::plant::{
    plant_of_twin, plant_twin, ExportedPlant, ModeChoice, PlantInput, PlantOutput,
};
use crate::config::{BeamConfig, Converter};
use crate::error::TwinError;
use crate::shadow::detector::{Detector, DetectorSpec, WindowInput};
use crate::shadow::messages::{AlarmKind, ModeEstimate, ShadowAlarm, ShadowResidual, ShadowState};

/// What shadow mode runs: the plant's modes, the filter's noise, the detector.
#[derive(Debug, Clone, PartialEq)]
pub struct ShadowSpec {
    /// The plant's beam modes (default: every mode of the linear twin, the plant `linearize`
    /// exports by default; the band alone leaves the other modes' quasi-static share in the
    /// innovations: a mean NIS of 2.5 instead of 2 on a random drive, and false alarms).
    pub modes: ModeChoice,
    /// The filter's noise model.
    pub noise: KalmanNoise,
    /// The detector.
    pub detector: DetectorSpec,
    /// The slow modal tracker.
    pub tracker: crate::shadow::tracker::TrackerSpec,
}

impl Default for ShadowSpec {
    fn default() -> Self {
        ShadowSpec {
            modes: ModeChoice::All,
            noise: KalmanNoise {
                force_noise_n: 3e-5,
                input_noise_v: 0.003,
                sensor_noise_scale: 1.0,
            },
            detector: DetectorSpec::default(),
            tracker: Default::default(),
        }
    }
}

/// One filter of the bank.
#[derive(Debug, Clone)]
struct Filter {
    /// Measured rows (p × n).
    c: DMatrix<f64>,
    /// Update gain (n × p).
    m: DMatrix<f64>,
    /// S⁻¹ (p × p).
    s_inv: DMatrix<f64>,
    /// √S_ii.
    sd: Vec<f64>,
}

/// A shadow's design, made once before a run (and shared by every [`Shadow`] of it).
#[derive(Debug, Clone)]
pub struct ShadowModel {
    /// The plant (inputs `dac_v`, `tip_force_n`; outputs `accel_v`, `pzt_sensor_v`,
    /// `tip_deflection_m`).
    pub plant: ExportedPlant,
    a: DMatrix<f64>,
    bu: DVector<f64>,
    /// Both sensors, accelerometer only, PZT sensor only.
    filters: [Filter; 3],
    /// A(I − M C) of the two-sensor filter: how a drive error reaches its innovations.
    a_err: DMatrix<f64>,
    defl: DVector<f64>,
    vel: DVector<f64>,
    strain: DVector<f64>,
    /// Per mode: its deflection and velocity rows over the state, ω (rad/s).
    modes: Vec<(DVector<f64>, DVector<f64>, f64)>,
    dac: Converter,
    /// The detector's settings.
    pub spec: ShadowSpec,
}

fn shadow_err(message: impl Into<String>) -> TwinError {
    TwinError::Argument {
        name: "shadow",
        message: message.into(),
    }
}

impl ShadowModel {
    /// Design the shadow of `cfg`'s twin for a run whose backend ticks every
    /// `sample_period_s` (a model for another tick is refused: its matrices are per tick).
    pub fn design(
        cfg: &BeamConfig,
        spec: &ShadowSpec,
        sample_period_s: f64,
    ) -> Result<Arc<ShadowModel>, TwinError> {
        let ts = cfg.twin.tick_s;
        if !(sample_period_s.is_finite() && (sample_period_s - ts).abs() <= 1e-9 * ts) {
            return Err(shadow_err(format!(
                "the shadow model's tick is the rig file's twin.tick_s = {ts} s but the backend \
                 ticks every {sample_period_s} s: the model's matrices hold for one tick; give \
                 the rig file whose tick is the backend's"
            )));
        }
        spec.detector.check()?;
        let (twin, label) = plant_twin(cfg, spec.modes)?;
        let plant = plant_of_twin(
            cfg,
            &twin,
            &[PlantInput::DacV, PlantInput::TipForceN],
            &[
                PlantOutput::AccelV,
                PlantOutput::PztSensorV,
                PlantOutput::TipDeflectionM,
            ],
            label,
        )?;
        let n = plant.order();
        let filter = |sensors: &[PlantOutput]| -> Result<Filter, TwinError> {
            let k = kalman_filter(cfg, &plant, sensors, &spec.noise)?;
            let s_inv =
                k.s.clone()
                    .try_inverse()
                    .ok_or_else(|| shadow_err("the innovation covariance is singular"))?;
            Ok(Filter {
                c: plant.c.select_rows(&k.rows),
                sd: (0..k.s.nrows()).map(|i| k.s[(i, i)].sqrt()).collect(),
                m: k.m,
                s_inv,
            })
        };
        let both = filter(&[PlantOutput::AccelV, PlantOutput::PztSensorV])?;
        let accel = filter(&[PlantOutput::AccelV])?;
        let pzt = filter(&[PlantOutput::PztSensorV])?;
        let a = plant.a.clone();
        let a_err = &a * (DMatrix::<f64>::identity(n, n) - &both.m * &both.c);
        let bu = plant.b.column(0).into_owned();
        // Virtual sensors over the beam's modal states (the plant's first ones).
        let nz = twin.order();
        let [w_row, v_row, e_row] = twin.virtual_rows(cfg.accelerometer.position_m);
        let over = |row: &[f64], keep: &dyn Fn(usize) -> bool| {
            DVector::from_iterator(
                n,
                (0..n).map(|i| if i < nz && keep(i) { row[i] } else { 0.0 }),
            )
        };
        let all = |_: usize| true;
        let modes = plant
            .modes
            .iter()
            .map(|md| {
                let own = |i: usize| i == md.first_state || i == md.first_state + 1;
                (
                    over(&w_row, &own),
                    over(&v_row, &own),
                    std::f64::consts::TAU * md.frequency_hz,
                )
            })
            .collect();
        Ok(Arc::new(ShadowModel {
            defl: plant.c.row(2).transpose(),
            vel: over(&v_row, &all),
            strain: over(&e_row, &all),
            modes,
            a,
            bu,
            a_err,
            filters: [both, accel, pzt],
            dac: cfg.signal_chain.dac,
            spec: spec.clone(),
            plant,
        }))
    }
}

/// The longest gap of lost samples the filter predicts across (periods); a longer one is the
/// link's failure (the client stops long before: `hw::udp`'s silence bound).
const MAX_GAP_PERIODS: u32 = 1000;

/// One tick as the shadow sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadowInput {
    /// Sample time.
    pub t_s: f64,
    /// The D/A command written this tick.
    pub dac_v: f64,
    /// The signal generator's voltage at the amplifier input this tick (0 when none).
    pub generator_v: f64,
    /// The accelerometer channel read this tick.
    pub accel_v: f64,
    /// The PZT-sensor channel.
    pub pzt_sensor_v: f64,
    /// The loop missed this tick (a late or missing sample, held): no measurement update, and
    /// the detector does not judge the windows around it (a gap is the link's, not the rig's).
    pub missed: bool,
    /// The D/A voltage the device reports it held over the period that ended at this sample
    /// (a network DAQ's readback), when it does: the filter's last prediction is corrected to
    /// it, so a command the device applied a tick late (or a watchdog's 0 V) is not a fault.
    pub dac_held_v: Option<f64>,
    /// The device's sample periods since the last tick: 1 on every tick of a twin or card; on
    /// a network DAQ 0 for a tick run on a held sample (the device has not moved on: nothing is
    /// predicted, nothing updated) and 2 or more after a lost sample (the missing periods are
    /// predicted with the drive last assumed).
    pub periods: u32,
}

/// What one tick gives.
#[derive(Debug, Clone, PartialEq)]
pub struct ShadowStep {
    /// Virtual sensors (from the filter without a sensor that is raised as faulty).
    pub state: ShadowState,
    /// Innovations and NIS.
    pub residual: ShadowResidual,
    /// An alarm raised at this tick (the end of a detector window).
    pub alarm: Option<ShadowAlarm>,
}

/// A running shadow: the filters' predictions, the drive-only response, the detector.
#[derive(Debug, Clone)]
pub struct Shadow {
    model: Arc<ShadowModel>,
    xi: [DVector<f64>; 3],
    /// The model's response to the drive alone (for the drive's share of each mode).
    x_drive: DVector<f64>,
    /// The two-sensor filter's innovation sensitivity to the drive (for the actuator test).
    eta: DVector<f64>,
    /// Per mode: exponentially averaged energy of the drive part and of the whole.
    energy: Vec<(f64, f64)>,
    detector: Detector,
    /// The D/A voltage the last prediction assumed held (the command, quantised).
    assumed_dac_v: f64,
}

impl Shadow {
    /// A shadow at rest (the beam assumed still at the start, as every run starts).
    pub fn new(model: Arc<ShadowModel>) -> Self {
        let n = model.plant.order();
        let z = DVector::zeros(n);
        Shadow {
            xi: [z.clone(), z.clone(), z.clone()],
            x_drive: z.clone(),
            eta: z,
            energy: vec![(0.0, 0.0); model.modes.len()],
            assumed_dac_v: 0.0,
            detector: Detector::new(&model.spec.detector, model.plant.ts_s),
            model,
        }
    }

    /// The design it runs.
    pub fn model(&self) -> &ShadowModel {
        &self.model
    }

    /// One tick.
    pub fn step(&mut self, input: &ShadowInput) -> ShadowStep {
        let md = self.model.clone();
        let advance = input.periods > 0;
        for _ in 1..input.periods.min(MAX_GAP_PERIODS) {
            let u = self.assumed_dac_v + input.generator_v;
            for xi in &mut self.xi {
                *xi = &md.a * &*xi + &md.bu * u;
            }
            self.x_drive = &md.a * &self.x_drive + &md.bu * u;
            self.eta = &md.a_err * &self.eta + &md.bu * u;
        }
        // The device held another voltage than the last prediction assumed: correct every
        // prediction by B Δu (exact for the linear filter; Δu = 0 when the command was on time).
        if let (Some(held), false, true) = (input.dac_held_v, input.missed, advance) {
            let du = held - self.assumed_dac_v;
            if du != 0.0 && du.is_finite() {
                for xi in &mut self.xi {
                    *xi += &md.bu * du;
                }
                self.x_drive += &md.bu * du;
                self.eta += &md.bu * du;
            }
        }
        if advance {
            self.assumed_dac_v = md.dac.quantise(input.dac_v);
        }
        let u = self.assumed_dac_v + input.generator_v;
        let missed = input.missed || !advance;
        let y_all = [input.accel_v, input.pzt_sensor_v];
        // While a sensor fault is raised, the virtual sensors come from the filter that does
        // not read that sensor.
        let use_filter = match self.detector.active() {
            Some((AlarmKind::SensorFault, Some("accel_v"))) => 2,
            Some((AlarmKind::SensorFault, Some(_))) => 1,
            _ => 0,
        };
        let mut post: Option<DVector<f64>> = None;
        let mut e_both = [0.0; 2];
        let mut nis = [0.0; 3];
        for (i, f) in md.filters.iter().enumerate() {
            let xi = &self.xi[i];
            let y: DVector<f64> = match i {
                0 => DVector::from_column_slice(&y_all),
                1 => DVector::from_element(1, y_all[0]),
                _ => DVector::from_element(1, y_all[1]),
            };
            let e = y - &f.c * xi;
            nis[i] = (e.transpose() * &f.s_inv * &e)[(0, 0)];
            let x = if missed { xi.clone() } else { xi + &f.m * &e };
            if advance {
                self.xi[i] = &md.a * &x + &md.bu * u;
            }
            if i == 0 {
                e_both = [e[0], e[1]];
            }
            if i == use_filter {
                post = Some(x);
            }
        }
        // The actuator test's regressor: the two-sensor innovation a drive error of 100 %
        // would give, φ = C η (η⁺ = A(I − MC) η + B u).
        let f0 = &md.filters[0];
        let phi = &f0.c * &self.eta;
        let e_vec = DVector::from_column_slice(&e_both);
        let glr_num = (phi.transpose() * &f0.s_inv * &e_vec)[(0, 0)];
        let glr_den = (phi.transpose() * &f0.s_inv * &phi)[(0, 0)];
        if advance {
            self.eta = &md.a_err * &self.eta + &md.bu * u;
        }
        let x = post.unwrap_or_else(|| self.xi[0].clone());
        // Virtual sensors.
        let dt = md.plant.ts_s;
        let keep = (-dt / 1.0).exp();
        let modes = md
            .modes
            .iter()
            .zip(self.energy.iter_mut())
            .enumerate()
            .map(|(i, ((w_row, v_row, omega), en))| {
                let w = w_row.dot(&x);
                let v = v_row.dot(&x);
                let wd = w_row.dot(&self.x_drive);
                let vd = v_row.dot(&self.x_drive);
                let amp2 = w * w + (v / omega).powi(2);
                let drive2 = wd * wd + (vd / omega).powi(2);
                en.0 = keep * en.0 + (1.0 - keep) * drive2;
                en.1 = keep * en.1 + (1.0 - keep) * amp2;
                ModeEstimate {
                    mode: (i + 1) as u32,
                    frequency_hz: omega / std::f64::consts::TAU,
                    deflection_m: w,
                    amplitude_m: amp2.sqrt(),
                    drive_share: if en.1 > 0.0 {
                        (en.0 / en.1).min(1.0)
                    } else {
                        0.0
                    },
                }
            })
            .collect();
        if advance {
            self.x_drive = &md.a * &self.x_drive + &md.bu * u;
        }
        let state = ShadowState {
            t_s: input.t_s,
            tip_deflection_m: md.defl.dot(&x),
            tip_velocity_mps: md.vel.dot(&x),
            clamp_strain: md.strain.dot(&x),
            modes,
        };
        let alarm = self.detector.push(&WindowInput {
            t_s: input.t_s,
            missed,
            nis,
            glr_num,
            glr_den,
        });
        let residual = ShadowResidual {
            t_s: input.t_s,
            accel_v: e_both[0],
            pzt_sensor_v: e_both[1],
            accel_normalised: e_both[0] / f0.sd[0],
            pzt_sensor_normalised: e_both[1] / f0.sd[1],
            nis: nis[0],
            window_mean_nis: self.detector.last_window_mean_nis(),
        };
        ShadowStep {
            state,
            residual,
            alarm,
        }
    }

    /// The detector (its statistics so far).
    pub fn detector(&self) -> &Detector {
        &self.detector
    }
}
