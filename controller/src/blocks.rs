//! Signal blocks shared by the control laws.

use crate::error::{param, ControllerError};

/// First-order low-pass a/(s + a), a = 2π·corner, discretised by Tustin's (bilinear) rule:
/// H(z) = a·T(1 + z⁻¹) / ((2 + aT) + (aT − 2) z⁻¹). Tustin keeps the block stable for any
/// corner and matches the continuous response to 0.5 % up to 16 Hz, 1.5 % at 35 Hz (tested).
#[derive(Debug, Clone, PartialEq)]
pub struct LowPass1 {
    b0: f64,
    a1: f64,
    x_prev: f64,
    y_prev: f64,
}

impl LowPass1 {
    /// Build for a corner frequency (Hz) at sample period `dt_s`.
    pub fn new(corner_hz: f64, dt_s: f64) -> Result<Self, ControllerError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(param("dt_s", format!("must be > 0, got {dt_s}")));
        }
        if !(corner_hz.is_finite() && corner_hz > 0.0 && corner_hz < 0.5 / dt_s) {
            return Err(param(
                "corner_hz",
                format!(
                    "must lie in (0, Nyquist = {} Hz), got {corner_hz}",
                    0.5 / dt_s
                ),
            ));
        }
        let at = 2.0 * std::f64::consts::PI * corner_hz * dt_s;
        Ok(LowPass1 {
            b0: at / (2.0 + at),
            a1: (at - 2.0) / (2.0 + at),
            x_prev: 0.0,
            y_prev: 0.0,
        })
    }

    /// Filter one sample.
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.b0 * (x + self.x_prev) - self.a1 * self.y_prev;
        self.x_prev = x;
        self.y_prev = y;
        y
    }

    /// Discrete frequency response at `f_hz` for period `dt_s` (magnitude, phase in rad).
    pub fn response(&self, f_hz: f64, dt_s: f64) -> (f64, f64) {
        let w = 2.0 * std::f64::consts::PI * f_hz * dt_s;
        // H(e^{jw}) = b0 (1 + e^{-jw}) / (1 + a1 e^{-jw})
        let (c, s) = (w.cos(), w.sin());
        let (nr, ni) = (self.b0 * (1.0 + c), -self.b0 * s);
        let (dr, di) = (1.0 + self.a1 * c, -self.a1 * s);
        let mag = (nr * nr + ni * ni).sqrt() / (dr * dr + di * di).sqrt();
        (mag, ni.atan2(nr) - di.atan2(dr))
    }

    /// Clear the state.
    pub fn reset(&mut self) {
        self.x_prev = 0.0;
        self.y_prev = 0.0;
    }
}

/// A pure delay of a whole number of samples (Δt rounded to the sample period).
#[derive(Debug, Clone, PartialEq)]
pub struct DelayLine {
    buf: Vec<f64>,
    head: usize,
}

impl DelayLine {
    /// Delay by `delay_s` at sample period `dt_s` (rounded to the nearest sample; ≥ 0).
    pub fn new(delay_s: f64, dt_s: f64) -> Result<Self, ControllerError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(param("dt_s", format!("must be > 0, got {dt_s}")));
        }
        if !(delay_s.is_finite() && delay_s >= 0.0) {
            return Err(param(
                "delay_s",
                format!("must be finite and >= 0, got {delay_s}"),
            ));
        }
        let n = (delay_s / dt_s).round() as usize;
        Ok(DelayLine {
            buf: vec![0.0; n],
            head: 0,
        })
    }

    /// Delay in samples.
    pub fn samples(&self) -> usize {
        self.buf.len()
    }

    /// Push x(k), get x(k − n).
    pub fn step(&mut self, x: f64) -> f64 {
        if self.buf.is_empty() {
            return x;
        }
        let out = self.buf[self.head];
        self.buf[self.head] = x;
        self.head = (self.head + 1) % self.buf.len();
        out
    }

    /// Clear the stored history.
    pub fn reset(&mut self) {
        self.buf.iter_mut().for_each(|v| *v = 0.0);
        self.head = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tustin_low_pass_matches_the_continuous_response_below_nyquist() {
        let dt = 0.002;
        let corner = 35.0;
        let lp = LowPass1::new(corner, dt).unwrap();
        // Tustin's frequency warping makes the error grow as (f/f_s)²: tolerances per frequency.
        for (f, tol_mag, tol_deg) in [
            (1.0, 0.005, 0.5),
            (2.5, 0.005, 0.5),
            (16.41, 0.005, 0.5),
            (35.0, 0.015, 1.5),
            (60.0, 0.05, 2.5),
        ] {
            let (mag, ph) = lp.response(f, dt);
            let r = f / corner;
            let cmag = 1.0 / (1.0 + r * r).sqrt();
            let cph = -r.atan();
            assert!(
                (mag / cmag - 1.0).abs() < tol_mag,
                "{f} Hz: {mag} vs {cmag}"
            );
            assert!(
                (ph - cph).abs().to_degrees() < tol_deg,
                "{f} Hz: {ph} vs {cph}"
            );
        }
    }

    #[test]
    fn low_pass_has_unit_dc_gain_and_its_simulated_sine_matches_its_response() {
        let dt = 0.002;
        let mut lp = LowPass1::new(20.0, dt).unwrap();
        let mut y = 0.0;
        for _ in 0..2000 {
            y = lp.step(1.0);
        }
        assert!((y - 1.0).abs() < 1e-12);
        lp.reset();
        let f = 16.41;
        let (mag, _) = lp.response(f, dt);
        let mut peak: f64 = 0.0;
        for k in 0..5000 {
            let out = lp.step((2.0 * std::f64::consts::PI * f * k as f64 * dt).sin());
            if k > 2500 {
                peak = peak.max(out.abs());
            }
        }
        assert!((peak / mag - 1.0).abs() < 0.01, "{peak} vs {mag}");
    }

    #[test]
    fn corner_above_nyquist_is_rejected_naming_the_parameter() {
        let e = LowPass1::new(300.0, 0.002).unwrap_err();
        assert!(e.to_string().contains("corner_hz"));
        let e = DelayLine::new(-0.01, 0.002).unwrap_err();
        assert!(e.to_string().contains("delay_s"));
    }

    #[test]
    fn delay_line_delays_by_the_rounded_number_of_samples() {
        let mut d = DelayLine::new(0.0288, 0.002).unwrap();
        assert_eq!(d.samples(), 14);
        let out: Vec<f64> = (0..20).map(|k| d.step(k as f64 + 1.0)).collect();
        assert!(out[..14].iter().all(|v| *v == 0.0));
        assert_eq!(out[14], 1.0);
        assert_eq!(out[19], 6.0);
        let mut z = DelayLine::new(0.0, 0.002).unwrap();
        assert_eq!(z.step(3.0), 3.0);
    }
}
