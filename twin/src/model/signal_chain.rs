//! The rig's signal chain around the beam, as the DAQ sees it.
//!
//! Input side, per channel, evaluated once per sample period:
//! tip acceleration → (non-collocation lag, a pure delay fitted to §4.2) → accelerometer charge
//! (50 pC/(m/s²)) → charge amplifier (gain, 0.03 Hz high-pass, ±10 V) → noise → 12-bit A/D.
//! PZT-sensor charge (Eq. 6) → charge amplifier → noise → 12-bit A/D.
//!
//! Output side: controller volts → 12-bit D/A (±5 V) → + signal generator → high-voltage
//! amplifier (×52, ±260 V, optional dead zone) → PZT actuator volts.
//!
//! The lag model. With the accelerometer at the tip and the PZT sensor beside the actuator, the
//! beam's own mechanics puts the two signals in phase for mode 1 and in anti-phase for mode 2
//! (Φ₂(l) < 0 while the sensor's slope difference keeps its sign). The paper measures
//! φ₁ = −53.28° at 2.50 Hz and φ₂ = −170.2° at 16.41 Hz (Eqs. 47–48). One pure delay τ in the
//! accelerometer path explains both: φ₁ ≈ −360°·f₁·τ, φ₂ ≈ −180° − 360°·f₂·τ (mod 360°), on top
//! of what the twin itself shows with τ = 0 (−0.6° and −180.6°: the acceleration estimate is on
//! the physics' clock, and at f₂ the sensor also sees the actuator's quasi-static strain). The
//! least-squares τ over the two lags is 59.21 ms (the paper's Δt₁ = 59.2 ms): the rig file's
//! `accelerometer.lag_s`.

use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use controller::{DelayLine, HighPass1};

use crate::config::SignalChainConfig;
use crate::error::TwinError;
use crate::model::chain::BeamOutputs;

/// What the A/D delivers this sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sensed {
    /// Accelerometer channel (A/D volts).
    pub accel_v: f64,
    /// PZT-sensor channel (A/D volts).
    pub pzt_sensor_v: f64,
}

/// What reaches the actuator for one D/A command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Drive {
    /// D/A output after quantisation and clipping.
    pub dac_out_v: f64,
    /// Amplifier output: the PZT actuator voltage.
    pub amp_v: f64,
}

/// The running chain: filter states, delay history and the noise generator.
#[derive(Debug, Clone)]
pub struct SignalChain {
    cfg: SignalChainConfig,
    lag: DelayLine,
    hp_accel: HighPass1,
    hp_pzt: HighPass1,
    rng: StdRng,
    noise_accel: Option<Normal<f64>>,
    noise_pzt: Option<Normal<f64>>,
}

fn noise(rms: f64) -> Option<Normal<f64>> {
    (rms > 0.0).then(|| Normal::new(0.0, rms).ok()).flatten()
}

impl SignalChain {
    /// Build for sample period `tick_s`.
    pub fn new(cfg: &SignalChainConfig, tick_s: f64) -> Result<Self, TwinError> {
        cfg.validate(tick_s)?;
        let map = |key: &str| {
            let key = format!("signal_chain.{key}");
            move |e: controller::ControllerError| TwinError::Config {
                key: key.clone(),
                message: e.to_string(),
            }
        };
        Ok(SignalChain {
            lag: DelayLine::new(cfg.accelerometer.lag_s, tick_s)
                .map_err(map("accelerometer.lag_s"))?,
            hp_accel: HighPass1::new(cfg.accelerometer.highpass_hz, tick_s)
                .map_err(map("accelerometer.highpass_hz"))?,
            hp_pzt: HighPass1::new(cfg.pzt_sensor.highpass_hz, tick_s)
                .map_err(map("pzt_sensor.highpass_hz"))?,
            rng: StdRng::seed_from_u64(cfg.seed),
            noise_accel: noise(cfg.accelerometer.noise_rms_v),
            noise_pzt: noise(cfg.pzt_sensor.noise_rms_v),
            cfg: cfg.clone(),
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &SignalChainConfig {
        &self.cfg
    }

    /// Accelerometer volts per m/s² at the charge-amplifier output (pass band).
    pub fn accel_v_per_mps2(&self) -> f64 {
        let a = &self.cfg.accelerometer;
        a.sensitivity_c_per_mps2 * a.charge_amp_gain_v_per_c
    }

    /// Sense one sample of the beam's outputs.
    pub fn sense(&mut self, out: &BeamOutputs) -> Sensed {
        let a = &self.cfg.accelerometer;
        let lagged = self.lag.step(out.tip_accel_mps2);
        let va = self
            .hp_accel
            .step(self.accel_v_per_mps2() * lagged)
            .clamp(-a.output_limit_v, a.output_limit_v);
        let p = &self.cfg.pzt_sensor;
        let vp = self
            .hp_pzt
            .step(p.charge_amp_gain_v_per_c * out.pzt_charge_c)
            .clamp(-p.output_limit_v, p.output_limit_v);
        let na = self.noise_accel.map_or(0.0, |n| n.sample(&mut self.rng));
        let np = self.noise_pzt.map_or(0.0, |n| n.sample(&mut self.rng));
        Sensed {
            accel_v: self.cfg.adc.quantise(va + na),
            pzt_sensor_v: self.cfg.adc.quantise(vp + np),
        }
    }

    /// The actuator voltage for a D/A command plus the signal generator's output (volts at the
    /// amplifier input).
    pub fn drive(&self, dac_v: f64, generator_v: f64) -> Drive {
        let dac_out_v = self.cfg.dac.quantise(dac_v);
        Drive {
            dac_out_v,
            amp_v: self.cfg.amplifier.output_v(dac_out_v + generator_v),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{Amplifier, Converter};

    fn converter(bits: u32, range_v: f64) -> Converter {
        Converter { bits, range_v }
    }

    #[test]
    fn twelve_bit_converter_rounds_to_its_codes_and_clips_at_full_scale() {
        let adc = converter(12, 10.0);
        assert!((adc.lsb_v() - 20.0 / 4096.0).abs() < 1e-15);
        assert_eq!(adc.quantise(0.0), 0.0);
        assert!((adc.quantise(0.6 * adc.lsb_v()) - adc.lsb_v()).abs() < 1e-12);
        assert!((adc.quantise(0.4 * adc.lsb_v())).abs() < 1e-12);
        assert_eq!(adc.quantise(-50.0), -10.0);
        assert!((adc.quantise(50.0) - (10.0 - adc.lsb_v())).abs() < 1e-12);
        for k in 0..1000 {
            let v = -9.9 + 0.0198 * k as f64;
            assert!((adc.quantise(v) - v).abs() <= 0.5 * adc.lsb_v() + 1e-12);
        }
    }

    #[test]
    fn amplifier_applies_gain_dead_zone_and_saturation() {
        let amp = Amplifier {
            gain: 52.0,
            output_limit_v: 260.0,
            dead_zone_v: 10.0,
        };
        assert_eq!(amp.output_v(0.1), 0.0);
        assert!((amp.output_v(1.0) - 42.0).abs() < 1e-12);
        assert!((amp.output_v(-1.0) + 42.0).abs() < 1e-12);
        assert_eq!(amp.output_v(6.0), 260.0);
        assert_eq!(amp.output_v(-6.0), -260.0);
    }
}
