//! `[signal_chain]`: the data of every element between the beam and the DAQ's numbers
//! (sensors, charge amplifiers, A/D, D/A, high-voltage amplifier) and its validation. The
//! running chain is `model::signal_chain`.

use serde::{Deserialize, Serialize};

use crate::error::TwinError;

/// `[signal_chain]`: every element between the beam and the DAQ's numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalChainConfig {
    /// Seed of the sensor-noise generator (runs are deterministic for a seed).
    pub seed: u64,
    /// Accelerometer and its charge amplifier.
    pub accelerometer: AccelerometerChain,
    /// PZT sensor patch's charge amplifier.
    pub pzt_sensor: PztSensorChain,
    /// Analogue input card (both channels).
    pub adc: Converter,
    /// Analogue output card.
    pub dac: Converter,
    /// High-voltage amplifier driving the actuator patches.
    pub amplifier: Amplifier,
}

/// `[signal_chain.accelerometer]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelerometerChain {
    /// Charge sensitivity (C per m/s²); 50 pC/(m/s²) = 50e-12.
    pub sensitivity_c_per_mps2: f64,
    /// Charge-amplifier gain (V per C); 100 mV/pC = 1e11.
    pub charge_amp_gain_v_per_c: f64,
    /// Charge-amplifier high-pass corner.
    pub highpass_hz: f64,
    /// Charge-amplifier output swing (±).
    pub output_limit_v: f64,
    /// Fitted non-collocation lag: a pure delay of the acceleration signal.
    pub lag_s: f64,
    /// White sensor noise at the amplifier output (RMS).
    pub noise_rms_v: f64,
}

/// `[signal_chain.pzt_sensor]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PztSensorChain {
    /// Charge-amplifier gain (V per C); its sign sets the channel polarity.
    pub charge_amp_gain_v_per_c: f64,
    /// High-pass corner.
    pub highpass_hz: f64,
    /// Output swing (±).
    pub output_limit_v: f64,
    /// White noise at the amplifier output (RMS).
    pub noise_rms_v: f64,
}

/// An A/D or D/A card: bipolar, `bits` resolution over ±`range_v`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Converter {
    /// Resolution.
    pub bits: u32,
    /// Full scale (±).
    pub range_v: f64,
}

/// `[signal_chain.amplifier]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Amplifier {
    /// Voltage gain.
    pub gain: f64,
    /// Output saturation (±).
    pub output_limit_v: f64,
    /// Dead zone at the output: |v| below it gives 0, above it v − sgn(v)·dead_zone_v.
    pub dead_zone_v: f64,
}

fn bad(key: String, message: impl Into<String>) -> TwinError {
    TwinError::Config {
        key,
        message: message.into(),
    }
}

fn check(key: &str, v: f64, allow_zero: bool) -> Result<(), TwinError> {
    let k = format!("signal_chain.{key}");
    if !v.is_finite() {
        return Err(bad(k, format!("must be finite, got {v}")));
    }
    if v < 0.0 || (!allow_zero && v == 0.0) {
        let rule = if allow_zero { ">= 0" } else { "> 0" };
        return Err(bad(k, format!("must be {rule}, got {v}")));
    }
    Ok(())
}

impl Converter {
    /// One code step.
    pub fn lsb_v(&self) -> f64 {
        2.0 * self.range_v / (1u64 << self.bits) as f64
    }

    /// Clip to the range and round to the nearest code (offset binary: 0 V is a code).
    pub fn quantise(&self, v: f64) -> f64 {
        let lsb = self.lsb_v();
        let max_code = ((1u64 << self.bits) - 1) as f64;
        let code = ((v + self.range_v) / lsb).round().clamp(0.0, max_code);
        code * lsb - self.range_v
    }

    fn validate(&self, key: &str) -> Result<(), TwinError> {
        if !(1..=24).contains(&self.bits) {
            return Err(bad(
                format!("signal_chain.{key}.bits"),
                format!("must lie in 1..=24, got {}", self.bits),
            ));
        }
        check(&format!("{key}.range_v"), self.range_v, false)
    }
}

impl Amplifier {
    /// Amplifier output for an input voltage: gain, dead zone, saturation.
    pub fn output_v(&self, input_v: f64) -> f64 {
        let v = self.gain * input_v;
        let v = if v.abs() <= self.dead_zone_v {
            0.0
        } else {
            v - self.dead_zone_v * v.signum()
        };
        v.clamp(-self.output_limit_v, self.output_limit_v)
    }
}

impl SignalChainConfig {
    /// Check every element; errors name `signal_chain.…` keys.
    pub fn validate(&self, tick_s: f64) -> Result<(), TwinError> {
        let a = &self.accelerometer;
        check(
            "accelerometer.sensitivity_c_per_mps2",
            a.sensitivity_c_per_mps2,
            false,
        )?;
        check(
            "accelerometer.charge_amp_gain_v_per_c",
            a.charge_amp_gain_v_per_c,
            false,
        )?;
        check("accelerometer.highpass_hz", a.highpass_hz, false)?;
        check("accelerometer.output_limit_v", a.output_limit_v, false)?;
        check("accelerometer.lag_s", a.lag_s, true)?;
        check("accelerometer.noise_rms_v", a.noise_rms_v, true)?;
        let p = &self.pzt_sensor;
        if !(p.charge_amp_gain_v_per_c.is_finite() && p.charge_amp_gain_v_per_c != 0.0) {
            return Err(bad(
                "signal_chain.pzt_sensor.charge_amp_gain_v_per_c".into(),
                "must be finite and non-zero (its sign is the channel polarity)",
            ));
        }
        check("pzt_sensor.highpass_hz", p.highpass_hz, false)?;
        check("pzt_sensor.output_limit_v", p.output_limit_v, false)?;
        check("pzt_sensor.noise_rms_v", p.noise_rms_v, true)?;
        for (key, hz) in [
            ("accelerometer.highpass_hz", a.highpass_hz),
            ("pzt_sensor.highpass_hz", p.highpass_hz),
        ] {
            if hz >= 0.5 / tick_s {
                return Err(bad(
                    format!("signal_chain.{key}"),
                    format!("must be below Nyquist ({} Hz)", 0.5 / tick_s),
                ));
            }
        }
        self.adc.validate("adc")?;
        self.dac.validate("dac")?;
        let m = &self.amplifier;
        check("amplifier.gain", m.gain, false)?;
        check("amplifier.output_limit_v", m.output_limit_v, false)?;
        check("amplifier.dead_zone_v", m.dead_zone_v, true)?;
        if m.dead_zone_v >= m.output_limit_v {
            return Err(bad(
                "signal_chain.amplifier.dead_zone_v".into(),
                "must be below output_limit_v",
            ));
        }
        Ok(())
    }
}
