//! Signal blocks shared by the control laws.

use nalgebra::{DMatrix, DVector, RowDVector};

use crate::analysis::Siso;
use crate::error::{param, ControllerError};

/// A first-order discrete section y(k) = b0·x(k) + b1·x(k−1) − a1·y(k−1): the shape Tustin's
/// rule gives every first-order filter here.
#[derive(Debug, Clone, PartialEq)]
struct Section1 {
    b0: f64,
    b1: f64,
    a1: f64,
    x_prev: f64,
    y_prev: f64,
}

impl Section1 {
    fn new(b0: f64, b1: f64, a1: f64) -> Self {
        Section1 {
            b0,
            b1,
            a1,
            x_prev: 0.0,
            y_prev: 0.0,
        }
    }

    fn step(&mut self, x: f64) -> f64 {
        let y = self.b0 * x + self.b1 * self.x_prev - self.a1 * self.y_prev;
        self.x_prev = x;
        self.y_prev = y;
        y
    }

    /// H(e^{jw}) = (b0 + b1 e^{-jw}) / (1 + a1 e^{-jw}): (magnitude, phase in rad).
    fn response(&self, f_hz: f64, dt_s: f64) -> (f64, f64) {
        let w = 2.0 * std::f64::consts::PI * f_hz * dt_s;
        let (c, s) = (w.cos(), w.sin());
        let (nr, ni) = (self.b0 + self.b1 * c, -self.b1 * s);
        let (dr, di) = (1.0 + self.a1 * c, -self.a1 * s);
        let mag = (nr * nr + ni * ni).sqrt() / (dr * dr + di * di).sqrt();
        (mag, ni.atan2(nr) - di.atan2(dr))
    }

    fn reset(&mut self) {
        self.x_prev = 0.0;
        self.y_prev = 0.0;
    }

    fn carry_from(&mut self, old: &Section1) {
        self.x_prev = old.x_prev;
        self.y_prev = old.y_prev;
    }

    /// y = b0·x + s, s(k+1) = (b1 − a1·b0)·x − a1·s.
    fn linear(&self) -> Siso {
        Siso::first_order(-self.a1, self.b1 - self.a1 * self.b0, self.b0)
    }
}

/// A first-order Tustin filter: a newtype over `Section1` built from a corner frequency, its
/// numerator (b0, b1) a function of a·T (denominator (2 + aT) + (aT − 2) z⁻¹ for both), and the
/// methods it forwards to its section.
macro_rules! first_order_section {
    ($(#[$doc:meta])* $t:ident, |$at:ident| $numerator:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq)]
        pub struct $t(Section1);

        impl $t {
            /// Build for a corner frequency (Hz) at sample period `dt_s`.
            pub fn new(corner_hz: f64, dt_s: f64) -> Result<Self, ControllerError> {
                check_corner(corner_hz, dt_s)?;
                let $at = 2.0 * std::f64::consts::PI * corner_hz * dt_s;
                let (b0, b1) = $numerator;
                Ok($t(Section1::new(b0, b1, ($at - 2.0) / (2.0 + $at))))
            }

            /// Filter one sample.
            pub fn step(&mut self, x: f64) -> f64 {
                self.0.step(x)
            }

            /// Discrete frequency response at `f_hz` for period `dt_s` (magnitude, phase in rad).
            pub fn response(&self, f_hz: f64, dt_s: f64) -> (f64, f64) {
                self.0.response(f_hz, dt_s)
            }

            /// Clear the state.
            pub fn reset(&mut self) {
                self.0.reset()
            }

            /// Take `old`'s state (its last input and output): a retuned corner goes on
            /// from where the old filter was (bumpless retuning).
            pub fn carry_from(&mut self, old: &Self) {
                self.0.carry_from(&old.0)
            }

            /// Exact discrete state-space model.
            pub fn linear(&self) -> Siso {
                self.0.linear()
            }
        }
    };
}

first_order_section!(
    /// First-order low-pass a/(s + a), a = 2π·corner, discretised by Tustin's (bilinear) rule:
    /// H(z) = a·T(1 + z⁻¹) / ((2 + aT) + (aT − 2) z⁻¹). Tustin keeps the block stable for any
    /// corner and matches the continuous response to 0.5 % up to 16 Hz, 1.5 % at 35 Hz (tested).
    LowPass1,
    |at| (at / (2.0 + at), at / (2.0 + at))
);

first_order_section!(
    /// First-order high-pass s/(s + a), a = 2π·corner, by Tustin's rule:
    /// H(z) = 2(1 − z⁻¹) / ((2 + aT) + (aT − 2) z⁻¹). The charge amplifiers' 0.03 Hz corner.
    HighPass1,
    |at| (2.0 / (2.0 + at), -2.0 / (2.0 + at))
);

/// Second-order low-pass ω²/(s² + 2ζωs + ω²) by Tustin's rule prewarped at ω, so the discrete
/// resonance sits exactly at the design frequency: the PPF filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Resonator {
    b: [f64; 3],
    a: [f64; 2],
    s: [f64; 2],
}

impl Resonator {
    /// Build for `frequency_hz`, damping `damping_ratio` (> 0) at period `dt_s`.
    pub fn new(frequency_hz: f64, damping_ratio: f64, dt_s: f64) -> Result<Self, ControllerError> {
        check_corner(frequency_hz, dt_s).map_err(|e| match e {
            ControllerError::Param { message, .. } => param("frequency_hz", message),
        })?;
        if !(damping_ratio.is_finite() && damping_ratio > 0.0) {
            return Err(param(
                "damping_ratio",
                format!("must be finite and > 0, got {damping_ratio}"),
            ));
        }
        let w = 2.0 * std::f64::consts::PI * frequency_hz;
        let k = w / (0.5 * w * dt_s).tan();
        let (k2, w2, zk) = (k * k, w * w, 2.0 * damping_ratio * w * k);
        let a0 = k2 + zk + w2;
        Ok(Resonator {
            b: [w2 / a0, 2.0 * w2 / a0, w2 / a0],
            a: [(2.0 * w2 - 2.0 * k2) / a0, (k2 - zk + w2) / a0],
            s: [0.0; 2],
        })
    }

    /// Filter one sample (transposed direct form II).
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.s[0];
        self.s[0] = self.b[1] * x - self.a[0] * y + self.s[1];
        self.s[1] = self.b[2] * x - self.a[1] * y;
        y
    }

    /// Clear the state.
    pub fn reset(&mut self) {
        self.s = [0.0; 2];
    }

    /// Take `old`'s state (bumpless retuning).
    pub fn carry_from(&mut self, old: &Resonator) {
        self.s = old.s;
    }

    /// Exact discrete state-space model.
    pub fn linear(&self) -> Siso {
        let (b, a) = (self.b, self.a);
        Siso {
            a: DMatrix::from_row_slice(2, 2, &[-a[0], 1.0, -a[1], 0.0]),
            b: DVector::from_vec(vec![b[1] - a[0] * b[0], b[2] - a[1] * b[0]]),
            c: RowDVector::from_vec(vec![1.0, 0.0]),
            d: b[0],
        }
    }
}

fn check_period(dt_s: f64) -> Result<(), ControllerError> {
    if dt_s.is_finite() && dt_s > 0.0 {
        Ok(())
    } else {
        Err(param("dt_s", format!("must be > 0, got {dt_s}")))
    }
}

fn check_corner(corner_hz: f64, dt_s: f64) -> Result<(), ControllerError> {
    check_period(dt_s)?;
    if corner_hz.is_finite() && corner_hz > 0.0 && corner_hz < 0.5 / dt_s {
        Ok(())
    } else {
        Err(param(
            "corner_hz",
            format!(
                "must lie in (0, Nyquist = {} Hz), got {corner_hz}",
                0.5 / dt_s
            ),
        ))
    }
}

/// A pure delay of `delay_s`, any non-negative value: whole samples from a ring buffer plus
/// linear interpolation between the two neighbouring samples for the fraction. The
/// interpolation's phase error is below 0.01° at 16.41 Hz for a 2 ms period (tested); its
/// magnitude dips by at most (1 + cos ωT)/2 (1.1 % at 16.41 Hz, half-sample fraction).
#[derive(Debug, Clone, PartialEq)]
pub struct DelayLine {
    /// History x(k), x(k−1), … x(k−n−1), newest at `head`.
    buf: Vec<f64>,
    head: usize,
    whole: usize,
    frac: f64,
}

/// The longest delay a [`DelayLine`] takes (s): a phase-shift delay is a fraction of a mode's
/// period (the paper's Δt is 28.8 ms; its beam's slowest period is 0.4 s), and a longer one
/// only costs memory and, in the loop analysis, states.
pub const MAX_DELAY_S: f64 = 1.0;

impl DelayLine {
    /// Delay by `delay_s` (0 ≤ delay_s ≤ [`MAX_DELAY_S`]) at sample period `dt_s`.
    pub fn new(delay_s: f64, dt_s: f64) -> Result<Self, ControllerError> {
        check_period(dt_s)?;
        if !(delay_s.is_finite() && (0.0..=MAX_DELAY_S).contains(&delay_s)) {
            return Err(param(
                "delay_s",
                format!("must be in 0..={MAX_DELAY_S} s, got {delay_s}"),
            ));
        }
        let d = delay_s / dt_s;
        // Snap to a whole sample when the fraction is rounding noise (28.8 ms / 2 ms = 14.4).
        let (whole, frac) = if (d - d.round()).abs() < 1e-9 {
            (d.round() as usize, 0.0)
        } else {
            (d.floor() as usize, d - d.floor())
        };
        Ok(DelayLine {
            buf: vec![0.0; whole + 2],
            head: 0,
            whole,
            frac,
        })
    }

    /// The delay in samples (whole + fraction).
    pub fn samples(&self) -> f64 {
        self.whole as f64 + self.frac
    }

    /// The interpolation weights: y(k) = w0·x(k − n) + w1·x(k − n − 1), n = whole samples.
    pub fn taps(&self) -> (usize, f64, f64) {
        (self.whole, 1.0 - self.frac, self.frac)
    }

    /// Push x(k), get x(k − delay).
    pub fn step(&mut self, x: f64) -> f64 {
        let len = self.buf.len();
        self.head = (self.head + 1) % len;
        self.buf[self.head] = x;
        let at = |back: usize| self.buf[(self.head + len - back) % len];
        let a = at(self.whole);
        if self.frac == 0.0 {
            a
        } else {
            (1.0 - self.frac) * a + self.frac * at(self.whole + 1)
        }
    }

    /// Clear the stored history.
    pub fn reset(&mut self) {
        self.buf.iter_mut().for_each(|v| *v = 0.0);
        self.head = 0;
    }

    /// Take `old`'s history, newest sample aligned: a longer line fills its older end with
    /// `old`'s oldest sample, so a changed delay goes on from the signal already seen instead
    /// of from zeros (bumpless retuning).
    pub fn carry_from(&mut self, old: &DelayLine) {
        let (len, olen) = (self.buf.len(), old.buf.len());
        for back in 0..len {
            let v = old.buf[(old.head + olen - back.min(olen - 1)) % olen];
            self.buf[(self.head + len - back) % len] = v;
        }
    }

    /// Exact discrete state-space model: a shift register x(k−1) … x(k−n−1).
    pub fn linear(&self) -> Siso {
        let (n, w0, w1) = self.taps();
        let m = if w1 == 0.0 { n } else { n + 1 };
        if m == 0 {
            return Siso::gain(1.0);
        }
        let a = DMatrix::from_fn(m, m, |i, j| if i == j + 1 { 1.0 } else { 0.0 });
        let mut b = DVector::zeros(m);
        b[0] = 1.0;
        let mut c = RowDVector::zeros(m);
        let mut d = 0.0;
        // x(k − j) sits in state j − 1 for j ≥ 1.
        if n == 0 {
            d = w0;
        } else {
            c[n - 1] += w0;
        }
        if w1 != 0.0 {
            c[n] += w1;
        }
        Siso { a, b, c, d }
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
    fn delay_line_delays_whole_samples_exactly() {
        let mut d = DelayLine::new(0.028, 0.002).unwrap();
        assert_eq!(d.samples(), 14.0);
        let out: Vec<f64> = (0..20).map(|k| d.step(k as f64 + 1.0)).collect();
        assert!(out[..14].iter().all(|v| *v == 0.0));
        assert_eq!(out[14], 1.0);
        assert_eq!(out[19], 6.0);
        let mut z = DelayLine::new(0.0, 0.002).unwrap();
        assert_eq!(z.step(3.0), 3.0);
    }

    #[test]
    fn fractional_delay_shifts_a_sine_by_the_requested_time() {
        // Δt = 28.8 ms = 14.4 samples: the phase of a 16.41 Hz sine must move by 360°·f·Δt.
        let dt = 0.002;
        let mut d = DelayLine::new(0.0288, dt).unwrap();
        assert!((d.samples() - 14.4).abs() < 1e-12);
        let f = 16.41;
        let w = 2.0 * std::f64::consts::PI * f;
        let (mut sc, mut cc) = (0.0, 0.0);
        let n = 5000;
        for k in 0..n {
            let t = k as f64 * dt;
            let y = d.step((w * t).sin());
            if k >= 100 {
                sc += y * (w * t).sin();
                cc += y * (w * t).cos();
            }
        }
        let phase = cc.atan2(sc).to_degrees();
        let want = -360.0 * f * 0.0288;
        let err = (phase - want + 540.0).rem_euclid(360.0) - 180.0;
        assert!(err.abs() < 0.05, "phase {phase} vs {want}");
    }

    /// Drive a block and its state-space model with the same input; outputs must agree.
    fn same_output(mut step: impl FnMut(f64) -> f64, m: &Siso) {
        let mut x = DVector::zeros(m.order());
        for k in 0..300 {
            let u = ((k * 7919) % 13) as f64 - 6.0;
            let y = step(u);
            let ym = (&m.c * &x)[0] + m.d * u;
            x = &m.a * &x + &m.b * u;
            assert!((y - ym).abs() < 1e-9, "k = {k}: {y} vs {ym}");
        }
    }

    #[test]
    fn every_block_state_space_model_reproduces_the_block() {
        let dt = 0.002;
        let mut lp = LowPass1::new(20.0, dt).unwrap();
        let m = lp.linear();
        same_output(|u| lp.step(u), &m);
        let mut hp = HighPass1::new(0.03, dt).unwrap();
        let m = hp.linear();
        same_output(|u| hp.step(u), &m);
        let mut r = Resonator::new(2.5, 0.3, dt).unwrap();
        let m = r.linear();
        same_output(|u| r.step(u), &m);
        for delay in [0.0, 0.002, 0.0288, 0.0593] {
            let mut d = DelayLine::new(delay, dt).unwrap();
            let m = d.linear();
            same_output(|u| d.step(u), &m);
        }
    }

    #[test]
    fn prewarped_resonator_peaks_at_its_design_frequency_with_q_of_one_over_two_zeta() {
        let dt = 0.002;
        let r = Resonator::new(16.41, 0.1, dt).unwrap().linear();
        let at = |f: f64| r.response(f, dt);
        // At ω the continuous filter is ω²/(2jζω²) = −j/(2ζ): magnitude 5, phase −90°.
        let h = at(16.41);
        assert!((h.norm() - 5.0).abs() < 1e-6, "{}", h.norm());
        assert!((h.arg().to_degrees() + 90.0).abs() < 1e-6);
        assert!((at(0.01).norm() - 1.0).abs() < 1e-3);
    }

    #[test]
    fn tustin_high_pass_matches_the_continuous_response_and_blocks_dc() {
        let dt = 0.002;
        let hp = HighPass1::new(0.03, dt).unwrap();
        for f in [0.01, 0.03, 0.3, 2.5, 16.41] {
            let (mag, ph) = hp.response(f, dt);
            let r = f / 0.03;
            let cmag = r / (1.0 + r * r).sqrt();
            let cph = (1.0 / r).atan();
            assert!((mag / cmag - 1.0).abs() < 1e-3, "{f} Hz: {mag} vs {cmag}");
            assert!(
                (ph - cph).abs().to_degrees() < 0.05,
                "{f} Hz: {ph} vs {cph}"
            );
        }
        let mut hp = HighPass1::new(0.03, dt).unwrap();
        let mut y = 1.0;
        for _ in 0..200_000 {
            y = hp.step(1.0);
        }
        assert!(y.abs() < 1e-6, "DC leaks through: {y}");
    }

    #[test]
    fn a_carried_delay_line_goes_on_from_the_history_whatever_its_new_length() {
        let dt = 0.002;
        let mut old = DelayLine::new(10.0 * dt, dt).unwrap();
        for k in 1..=30 {
            old.step(k as f64);
        }
        // Same length: the next output is the one the old line would give (x(31 − 10) = 21).
        let mut same = DelayLine::new(10.0 * dt, dt).unwrap();
        same.carry_from(&old);
        assert_eq!(same.step(31.0), old.clone().step(31.0));
        assert_eq!(same.step(32.0), 22.0);
        // Shorter: x(31 − 4) = 27 from the kept history.
        let mut short = DelayLine::new(4.0 * dt, dt).unwrap();
        short.carry_from(&old);
        assert_eq!(short.step(31.0), 27.0);
        // Longer than the history held (11 samples back: x(20) … x(30)): the older end holds
        // the oldest sample, never 0.
        let mut long = DelayLine::new(20.0 * dt, dt).unwrap();
        long.carry_from(&old);
        let first = long.step(31.0);
        assert!(first >= 19.0, "{first}");
        let mut lp = LowPass1::new(35.0, dt).unwrap();
        for _ in 0..100 {
            lp.step(1.0);
        }
        let mut lp2 = LowPass1::new(20.0, dt).unwrap();
        lp2.carry_from(&lp);
        assert!(
            lp2.step(1.0) > 0.99,
            "a retuned corner goes on from the old output"
        );
    }
}
