//! The paper's control laws on the accelerometer channel: acceleration proportional feedback
//! (APF, Eq. 15), switching sliding-mode control (Eq. 44), saturated sliding-mode control
//! (Eqs. 45–46) and the combined APF + VSC law (Eqs. 41–42).
//!
//! Every law reads y_a(t − Δt) through the same [`SensingPath`]: a whole-sample delay line for
//! the phase-shift time Δt followed by two first-order low-passes (Tustin). Outputs are D/A
//! volts, clamped to the configured full control value.

use crate::analysis::{LawModel, Siso};
use crate::blocks::{DelayLine, LowPass1, Resonator};
use crate::error::{param, ControllerError};
use crate::seam::Controller;
use crate::signal::{Command, Input, Internals, Sample};

/// y_a(t − Δt) · a/(s+a) · b/(s+b), discretised.
#[derive(Debug, Clone, PartialEq)]
pub struct SensingPath {
    delay: DelayLine,
    lp_a: LowPass1,
    lp_b: LowPass1,
}

impl SensingPath {
    /// Δt = `delay_s` (≥ 0, rounded to samples), corners `a_hz`, `b_hz`, period `dt_s`.
    pub fn new(delay_s: f64, a_hz: f64, b_hz: f64, dt_s: f64) -> Result<Self, ControllerError> {
        Ok(SensingPath {
            delay: DelayLine::new(delay_s, dt_s)?,
            lp_a: LowPass1::new(a_hz, dt_s)?,
            lp_b: LowPass1::new(b_hz, dt_s)?,
        })
    }

    /// Push one sample; get the delayed, filtered value.
    pub fn step(&mut self, y: f64) -> f64 {
        let d = self.delay.step(y);
        let f = self.lp_a.step(d);
        self.lp_b.step(f)
    }

    /// Forget all history.
    pub fn reset(&mut self) {
        self.delay.reset();
        self.lp_a.reset();
        self.lp_b.reset();
    }

    /// Take `old`'s history: the delay line's samples (newest aligned) and both filters'
    /// states, whatever the new delay and corners.
    pub fn carry_from(&mut self, old: &SensingPath) {
        self.delay.carry_from(&old.delay);
        self.lp_a.carry_from(&old.lp_a);
        self.lp_b.carry_from(&old.lp_b);
    }

    /// Samples of delay (whole + fraction).
    pub fn delay_samples(&self) -> f64 {
        self.delay.samples()
    }

    /// Exact discrete model: delay, then the two low-passes.
    pub fn linear(&self) -> Siso {
        self.delay
            .linear()
            .then(&self.lp_a.linear())
            .then(&self.lp_b.linear())
    }
}

/// The paper's saturation function, Eq. 45: s/σ inside the boundary layer, sgn(s) outside.
pub fn sat(s: f64, sigma: f64) -> f64 {
    if s.abs() <= sigma {
        s / sigma
    } else {
        s.signum()
    }
}

/// sgn with sgn(0) = 0.
pub fn sgn(s: f64) -> f64 {
    if s > 0.0 {
        1.0
    } else if s < 0.0 {
        -1.0
    } else {
        0.0
    }
}

fn clamp(u: f64, limit: f64) -> f64 {
    u.clamp(-limit, limit)
}

/// The largest loop gain a law accepts (V of D/A per V of sensor). At 1000 V/V one step of the
/// 12-bit ±5 V A/D (2.4 mV) already drives the ±5 V D/A to its limit: a larger gain is no longer
/// a gain but a relay, and a typo (`1e6` for `1e0`) is refused instead of run (#16 item 2).
pub const MAX_LOOP_GAIN_V_PER_V: f64 = 1000.0;

fn check_gain(key: &str, v: f64) -> Result<(), ControllerError> {
    if v.is_finite() && v > 0.0 && v <= MAX_LOOP_GAIN_V_PER_V {
        Ok(())
    } else {
        Err(param(
            key,
            format!("must lie in (0, {MAX_LOOP_GAIN_V_PER_V}] V/V, got {v}"),
        ))
    }
}

fn check_positive(key: &str, v: f64) -> Result<(), ControllerError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(param(key, format!("must be finite and > 0, got {v}")))
    }
}

/// Acceleration proportional feedback, Eq. 15: u = −σ·K_a·y_a(t − Δt)·a/(s+a)·b/(s+b), where
/// σ = −1 when the phase shift sits near −180° (the paper's "gain multiplied by −1"), else +1.
#[derive(Debug, Clone, PartialEq)]
pub struct Apf {
    path: SensingPath,
    gain_v_per_v: f64,
    sign: f64,
    limit_v: f64,
    last_filtered: f64,
}

impl Apf {
    /// Build; `gain_v_per_v` = K_a (D/A volts per accelerometer volt, > 0).
    pub fn new(
        gain_v_per_v: f64,
        invert_sign: bool,
        path: SensingPath,
        limit_v: f64,
    ) -> Result<Self, ControllerError> {
        check_gain("gain_v_per_v", gain_v_per_v)?;
        check_positive("dac_limit_v", limit_v)?;
        Ok(Apf {
            path,
            gain_v_per_v,
            sign: if invert_sign { -1.0 } else { 1.0 },
            limit_v,
            last_filtered: 0.0,
        })
    }

    /// a_c of Eq. 17–18: the last delayed, filtered acceleration.
    pub fn corrected_signal(&self) -> f64 {
        self.last_filtered
    }
}

impl Controller for Apf {
    fn name(&self) -> &str {
        "apf"
    }
    fn step(&mut self, sample: &Sample, _dt_s: f64) -> Command {
        self.last_filtered = self.path.step(sample.accel_v);
        Command {
            dac_v: clamp(
                -self.sign * self.gain_v_per_v * self.last_filtered,
                self.limit_v,
            ),
        }
    }
    fn reset(&mut self) {
        self.path.reset();
        self.last_filtered = 0.0;
    }
    fn internals(&self) -> Internals {
        Internals {
            filtered_v: Some(self.last_filtered),
            ..Internals::default()
        }
    }
    fn linear_model(&self) -> Option<Siso> {
        Some(self.path.linear().scaled(-self.sign * self.gain_v_per_v))
    }
    fn running(&self) -> Option<&dyn std::any::Any> {
        Some(self)
    }
    fn carry_state(&mut self, old: &dyn Controller) {
        if let Some(o) = old.running().and_then(|a| a.downcast_ref::<Apf>()) {
            self.carry_from(o);
        }
    }
}

impl Apf {
    /// Take `old`'s sensing-path history (bumpless retuning).
    pub fn carry_from(&mut self, old: &Apf) {
        self.path.carry_from(&old.path);
        self.last_filtered = old.last_filtered;
    }
}

/// How the sliding-mode law switches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Switching {
    /// sgn(s_a): Eq. 44 (chatters near equilibrium).
    Sign,
    /// sat(s_a, σ): Eq. 46 with Eq. 45's boundary layer σ (volts of s_a).
    Saturation {
        /// Boundary-layer width σ.
        sigma: f64,
    },
}

/// Sliding-mode control with the constant-plus-proportional reaching law, Eq. 44/46:
/// s_a = c1·y_a(t − Δt)·ε/(s+ε)·d/(s+d), u = −Q_r·sw(s_a) − k_r·s_a, plus an optional APF term
/// −K_a1·(APF path) for the combined law of Eq. 41–42.
#[derive(Debug, Clone, PartialEq)]
pub struct SlidingMode {
    path: SensingPath,
    c1: f64,
    q_r_v: f64,
    k_r: f64,
    switching: Switching,
    apf: Option<Apf>,
    limit_v: f64,
    last_s: f64,
}

impl SlidingMode {
    /// Build; `q_r_v` is Q_r in D/A volts, `k_r` in volts per volt of s_a.
    pub fn new(
        path: SensingPath,
        c1: f64,
        q_r_v: f64,
        k_r: f64,
        switching: Switching,
        apf: Option<Apf>,
        limit_v: f64,
    ) -> Result<Self, ControllerError> {
        if !(c1.is_finite() && c1 != 0.0) {
            return Err(param(
                "c1",
                format!("must be finite and non-zero, got {c1}"),
            ));
        }
        check_positive("q_r_v", q_r_v)?;
        if !(k_r.is_finite() && (0.0..=MAX_LOOP_GAIN_V_PER_V).contains(&k_r)) {
            return Err(param(
                "k_r",
                format!("must lie in [0, {MAX_LOOP_GAIN_V_PER_V}], got {k_r}"),
            ));
        }
        if let Switching::Saturation { sigma } = switching {
            check_positive("sigma", sigma)?;
        }
        check_positive("dac_limit_v", limit_v)?;
        if q_r_v > limit_v {
            return Err(param(
                "q_r_v",
                format!("{q_r_v} V exceeds the full control value {limit_v} V"),
            ));
        }
        Ok(SlidingMode {
            path,
            c1,
            q_r_v,
            k_r,
            switching,
            apf,
            limit_v,
            last_s: 0.0,
        })
    }

    /// The sliding variable s_a of the last step.
    pub fn sliding_variable(&self) -> f64 {
        self.last_s
    }
}

impl Controller for SlidingMode {
    fn name(&self) -> &str {
        match (self.switching, self.apf.is_some()) {
            (_, true) => "apf+vsc",
            (Switching::Sign, false) => "vsc-switching",
            (Switching::Saturation { .. }, false) => "vsc-saturated",
        }
    }
    fn step(&mut self, sample: &Sample, dt_s: f64) -> Command {
        let s = self.c1 * self.path.step(sample.accel_v);
        self.last_s = s;
        let sw = match self.switching {
            Switching::Sign => sgn(s),
            Switching::Saturation { sigma } => sat(s, sigma),
        };
        let mut u = -self.q_r_v * sw - self.k_r * s;
        if let Some(apf) = &mut self.apf {
            u += apf.step(sample, dt_s).dac_v;
        }
        Command {
            dac_v: clamp(u, self.limit_v),
        }
    }
    fn reset(&mut self) {
        self.path.reset();
        if let Some(a) = &mut self.apf {
            a.reset();
        }
        self.last_s = 0.0;
    }
    fn internals(&self) -> Internals {
        Internals {
            filtered_v: self.apf.as_ref().map(|a| a.corrected_signal()),
            sliding_v: Some(self.last_s),
            ..Internals::default()
        }
    }
    /// Inside the boundary layer the saturated law is linear: u = −(Q_r/σ + k_r)·s_a.
    fn linear_model(&self) -> Option<Siso> {
        let Switching::Saturation { sigma } = self.switching else {
            return None;
        };
        let k = -(self.q_r_v / sigma + self.k_r) * self.c1;
        let own = self.path.linear().scaled(k);
        Some(match &self.apf {
            Some(a) => own.plus(&a.linear_model()?),
            None => own,
        })
    }
    fn running(&self) -> Option<&dyn std::any::Any> {
        Some(self)
    }
    fn carry_state(&mut self, old: &dyn Controller) {
        if let Some(o) = old.running().and_then(|a| a.downcast_ref::<SlidingMode>()) {
            self.path.carry_from(&o.path);
            self.last_s = o.last_s;
            if let (Some(a), Some(oa)) = (&mut self.apf, &o.apf) {
                a.carry_from(oa);
            }
        }
    }
}

/// One PPF filter: its resonator and gain.
#[derive(Debug, Clone, PartialEq)]
pub struct PpfFilter {
    /// The second-order filter ω_f²/(s² + 2ζ_f ω_f s + ω_f²).
    pub resonator: Resonator,
    /// Gain g (D/A volts per volt of filter output).
    pub gain_v_per_v: f64,
}

/// Positive position feedback (Goh & Caughey; Fanson & Caughey): one second-order filter per
/// targeted mode, driven by a position-like signal (the PZT sensor), fed back positively:
/// u = σ·Σ gᵢ·ηᵢ, η̈ᵢ + 2ζᵢωᵢη̇ᵢ + ωᵢ²ηᵢ = ωᵢ²·y. σ = −1 flips the feedback sign for a chain
/// whose sensor polarity is inverted.
#[derive(Debug, Clone, PartialEq)]
pub struct Ppf {
    input: Input,
    filters: Vec<PpfFilter>,
    sign: f64,
    limit_v: f64,
    last: [f64; 2],
}

impl Ppf {
    /// Build from 1 or 2 filters.
    pub fn new(
        input: Input,
        filters: Vec<PpfFilter>,
        invert_sign: bool,
        limit_v: f64,
    ) -> Result<Self, ControllerError> {
        if filters.is_empty() || filters.len() > 2 {
            return Err(param(
                "filter",
                format!("PPF takes 1 or 2 filters, got {}", filters.len()),
            ));
        }
        for (i, f) in filters.iter().enumerate() {
            check_gain(&format!("filter[{i}].gain_v_per_v"), f.gain_v_per_v)?;
        }
        check_positive("dac_limit_v", limit_v)?;
        Ok(Ppf {
            input,
            filters,
            sign: if invert_sign { -1.0 } else { 1.0 },
            limit_v,
            last: [0.0; 2],
        })
    }
}

impl Controller for Ppf {
    fn name(&self) -> &str {
        "ppf"
    }
    fn step(&mut self, sample: &Sample, _dt_s: f64) -> Command {
        let y = self.input.read(sample);
        let mut u = 0.0;
        for (i, f) in self.filters.iter_mut().enumerate() {
            let eta = f.resonator.step(y);
            self.last[i] = eta;
            u += f.gain_v_per_v * eta;
        }
        Command {
            dac_v: clamp(self.sign * u, self.limit_v),
        }
    }
    fn reset(&mut self) {
        self.filters.iter_mut().for_each(|f| f.resonator.reset());
        self.last = [0.0; 2];
    }
    fn internals(&self) -> Internals {
        Internals {
            ppf_v: Some(self.last),
            ..Internals::default()
        }
    }
    /// Only meaningful against a plant whose output is the same channel (`input`).
    fn linear_model(&self) -> Option<Siso> {
        let mut it = self.filters.iter();
        let first = it.next()?;
        let mut m = first.resonator.linear().scaled(first.gain_v_per_v);
        for f in it {
            m = m.plus(&f.resonator.linear().scaled(f.gain_v_per_v));
        }
        Some(m.scaled(self.sign))
    }
    fn law_model(&self) -> Option<LawModel> {
        Some(LawModel::single(self.input, &self.linear_model()?))
    }
    fn running(&self) -> Option<&dyn std::any::Any> {
        Some(self)
    }
    fn carry_state(&mut self, old: &dyn Controller) {
        if let Some(o) = old.running().and_then(|a| a.downcast_ref::<Ppf>()) {
            for (f, of) in self.filters.iter_mut().zip(&o.filters) {
                f.resonator.carry_from(&of.resonator);
            }
            self.last = o.last;
        }
    }
}

impl Ppf {
    /// The channel this law reads.
    pub fn input(&self) -> Input {
        self.input
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const DT: f64 = 0.002;

    fn sample(t: f64, y: f64) -> Sample {
        Sample {
            time_s: t,
            accel_v: y,
            pzt_sensor_v: 0.0,
        }
    }

    /// Steady-state amplitude and phase (rad) of a law's output for a unit sine input at f.
    fn sine_response(law: &mut dyn Controller, f: f64) -> (f64, f64) {
        let n = 5000;
        let (mut c, mut s) = (0.0, 0.0);
        let mut count = 0.0;
        for k in 0..n {
            let t = k as f64 * DT;
            let u = law.step(&sample(t, (2.0 * PI * f * t).sin()), DT).dac_v;
            if k >= n / 2 {
                c += u * (2.0 * PI * f * t).cos();
                s += u * (2.0 * PI * f * t).sin();
                count += 1.0;
            }
        }
        let (c, s) = (2.0 * c / count, 2.0 * s / count);
        ((c * c + s * s).sqrt(), c.atan2(s))
    }

    #[test]
    fn apf_matches_eq_15_frequency_response_including_the_delay() {
        let (ka, dt_shift, a, b) = (0.5, 0.0288, 35.0, 20.0);
        let path = SensingPath::new(dt_shift, a, b, DT).unwrap();
        assert!((path.delay_samples() - 14.4).abs() < 1e-12);
        let mut apf = Apf::new(ka, false, path, 1e9).unwrap();
        for f in [2.5, 16.41] {
            let (mag, ph) = sine_response(&mut apf, f);
            apf.reset();
            // −Ka · e^{−jωΔt} · a/(jω+a) · b/(jω+b), Δt = 14.4 samples (fractional).
            let w = 2.0 * PI * f;
            let delay = dt_shift;
            let (ra, rb) = (f / a, f / b);
            let cmag = ka / ((1.0 + ra * ra).sqrt() * (1.0 + rb * rb).sqrt());
            let cph = PI - w * delay - ra.atan() - rb.atan();
            let dph = (ph - cph).rem_euclid(2.0 * PI);
            let dph = dph.min(2.0 * PI - dph);
            assert!(
                (mag / cmag - 1.0).abs() < 0.01,
                "{f} Hz: |u| {mag} vs {cmag}"
            );
            assert!(
                dph.to_degrees() < 1.0,
                "{f} Hz: phase off by {}°",
                dph.to_degrees()
            );
        }
    }

    #[test]
    fn apf_sign_inversion_flips_the_command_and_output_is_clamped() {
        let mk = |inv| {
            Apf::new(
                100.0,
                inv,
                SensingPath::new(0.0, 35.0, 20.0, DT).unwrap(),
                5.0,
            )
        };
        let (mut p, mut m) = (mk(false).unwrap(), mk(true).unwrap());
        let mut last = (0.0, 0.0);
        for k in 0..200 {
            let s = sample(k as f64 * DT, 1.0);
            last = (p.step(&s, DT).dac_v, m.step(&s, DT).dac_v);
        }
        assert_eq!(last, (-5.0, 5.0));
    }

    #[test]
    fn switching_vsc_switches_at_full_q_near_equilibrium_and_saturated_does_not() {
        let path = || SensingPath::new(0.0, 0.5, 20.0, DT).unwrap();
        let mut sw = SlidingMode::new(path(), 1.0, 1.25, 0.0, Switching::Sign, None, 5.0).unwrap();
        let mut sa = SlidingMode::new(
            path(),
            1.0,
            1.25,
            0.0,
            Switching::Saturation { sigma: 0.05 },
            None,
            5.0,
        )
        .unwrap();
        // A tiny residual vibration: 1 mV at 16 Hz.
        let (mut sw_max, mut sa_max) = (0.0f64, 0.0f64);
        for k in 0..2000 {
            let t = k as f64 * DT;
            let s = sample(t, 1e-3 * (2.0 * PI * 16.0 * t).sin());
            sw_max = sw_max.max(sw.step(&s, DT).dac_v.abs());
            sa_max = sa_max.max(sa.step(&s, DT).dac_v.abs());
        }
        assert_eq!(sw_max, 1.25, "sgn law applies ±Q however small s_a is");
        assert!(
            sa_max < 0.05 * 1.25,
            "sat law stays proportional inside σ: {sa_max}"
        );
        assert_eq!(sw.name(), "vsc-switching");
        assert_eq!(sa.name(), "vsc-saturated");
    }

    #[test]
    fn linear_models_reproduce_the_laws_sine_response() {
        let path = || SensingPath::new(0.0288, 35.0, 20.0, DT).unwrap();
        let mut apf = Apf::new(0.7, false, path(), 1e9).unwrap();
        let vpath = SensingPath::new(0.0288, 5.0, 20.0, DT).unwrap();
        // Small input: the saturated law stays inside its boundary layer.
        let mut sat_vsc = SlidingMode::new(
            vpath,
            1.0,
            1.25,
            2.0,
            Switching::Saturation { sigma: 1e3 },
            None,
            5.0,
        )
        .unwrap();
        for law in [&mut apf as &mut dyn Controller, &mut sat_vsc] {
            let m = law.linear_model().unwrap();
            for f in [2.5, 16.41] {
                let (mag, ph) = sine_response(law, f);
                law.reset();
                let h = m.response(f, DT);
                assert!(
                    (mag / h.norm() - 1.0).abs() < 0.01,
                    "{}: {mag} vs {}",
                    law.name(),
                    h.norm()
                );
                let d = (ph - h.arg()).rem_euclid(2.0 * PI);
                assert!(
                    d.min(2.0 * PI - d).to_degrees() < 0.5,
                    "{} at {f} Hz",
                    law.name()
                );
            }
        }
        let sw = SlidingMode::new(path(), 1.0, 1.0, 0.0, Switching::Sign, None, 5.0).unwrap();
        assert!(sw.linear_model().is_none(), "sgn has no small-signal model");
    }

    #[test]
    fn ppf_reads_the_pzt_channel_and_rings_at_its_filter_frequency() {
        let f = PpfFilter {
            resonator: Resonator::new(2.5, 0.2, DT).unwrap(),
            gain_v_per_v: 1.0,
        };
        let mut ppf = Ppf::new(Input::PztSensor, vec![f], false, 1e9).unwrap();
        // Accelerometer input is ignored.
        let s = Sample {
            time_s: 0.0,
            accel_v: 1.0,
            pzt_sensor_v: 0.0,
        };
        assert_eq!(ppf.step(&s, DT).dac_v, 0.0);
        // At 2.5 Hz the filter output lags the input by 90° with gain 1/(2ζ) = 2.5.
        let n = 5000;
        let (mut c, mut sn) = (0.0, 0.0);
        for k in 0..n {
            let t = k as f64 * DT;
            let x = (2.0 * PI * 2.5 * t).sin();
            let u = ppf
                .step(
                    &Sample {
                        time_s: t,
                        accel_v: 0.0,
                        pzt_sensor_v: x,
                    },
                    DT,
                )
                .dac_v;
            if k >= n / 2 {
                c += u * (2.0 * PI * 2.5 * t).cos();
                sn += u * (2.0 * PI * 2.5 * t).sin();
            }
        }
        let (c, sn) = (4.0 * c / n as f64, 4.0 * sn / n as f64);
        assert!(((c * c + sn * sn).sqrt() - 2.5).abs() < 0.05);
        assert!((c.atan2(sn).to_degrees() + 90.0).abs() < 1.0);
        assert!(Ppf::new(Input::PztSensor, vec![], false, 5.0).is_err());
    }

    #[test]
    fn sat_is_eq_45() {
        assert_eq!(sat(0.5, 1.0), 0.5);
        assert_eq!(sat(-3.0, 1.0), -1.0);
        assert_eq!(sat(0.2, 0.1), 1.0);
        assert_eq!(sgn(0.0), 0.0);
    }

    #[test]
    fn bad_parameters_name_their_keys() {
        let p = || SensingPath::new(0.0, 35.0, 20.0, DT).unwrap();
        assert!(Apf::new(0.0, false, p(), 5.0)
            .unwrap_err()
            .to_string()
            .contains("gain_v_per_v"));
        let e = SlidingMode::new(p(), 1.0, 6.0, 0.0, Switching::Sign, None, 5.0).unwrap_err();
        assert!(e.to_string().contains("q_r_v"));
        let e = SlidingMode::new(p(), 0.0, 1.0, 0.0, Switching::Sign, None, 5.0).unwrap_err();
        assert!(e.to_string().contains("c1"));
        let e = SlidingMode::new(p(), 1.0, 1.0, -1.0, Switching::Sign, None, 5.0).unwrap_err();
        assert!(e.to_string().contains("k_r"));
        let e = SlidingMode::new(
            p(),
            1.0,
            1.0,
            0.0,
            Switching::Saturation { sigma: 0.0 },
            None,
            5.0,
        )
        .unwrap_err();
        assert!(e.to_string().contains("sigma"));
    }
}
