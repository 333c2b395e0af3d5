//! Faults at the DAQ seam, as a wrapper around any [`Backend`]: sensor faults (dropout, gain
//! error, a stuck channel, noise bursts) change the samples the law reads; everything else
//! passes through. The amplifier faults act on the twin's amplifier itself
//! (`TwinBackend::set_amplifier_limit`), reached through [`FaultyDaq::inner_mut`].

use controller::{Command, Sample};
use hw::{Backend, HwError, Probes};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// Active faults: each with its value and the time it ends (s; infinity: until the end).
#[derive(Debug, Clone, Default)]
pub struct Faults {
    /// Accelerometer gain (0 = dropout).
    pub accel_gain: Option<(f64, f64)>,
    /// Accelerometer channel stuck at a voltage.
    pub accel_stuck: Option<(f64, f64)>,
    /// Noise burst RMS on both inputs (V).
    pub noise: Option<(f64, f64)>,
    /// Amplifier limit (V; 0 = failed).
    pub amp: Option<(f64, f64)>,
}

/// A backend with faults put in front of its inputs.
pub struct FaultyDaq<B> {
    inner: B,
    /// The faults now active.
    pub faults: Faults,
    rng: rand::rngs::StdRng,
}

impl<B: Backend> FaultyDaq<B> {
    /// Wrap `inner`; `seed` seeds the noise bursts.
    pub fn new(inner: B, seed: u64) -> Self {
        FaultyDaq {
            inner,
            faults: Faults::default(),
            rng: rand::rngs::StdRng::seed_from_u64(seed),
        }
    }
    /// The wrapped backend.
    pub fn inner(&self) -> &B {
        &self.inner
    }
    /// The wrapped backend, to act on it (taps, the amplifier).
    pub fn inner_mut(&mut self) -> &mut B {
        &mut self.inner
    }
}

impl<B: Backend> Backend for FaultyDaq<B> {
    fn sample_period_s(&self) -> f64 {
        self.inner.sample_period_s()
    }
    fn read_sample(&mut self) -> Result<Sample, HwError> {
        let mut s = self.inner.read_sample()?;
        if let Some((g, _)) = self.faults.accel_gain {
            s.accel_v *= g;
        }
        if let Some((v, _)) = self.faults.accel_stuck {
            s.accel_v = v;
        }
        if let Some((rms, _)) = self.faults.noise {
            if let Ok(n) = Normal::new(0.0, rms) {
                s.accel_v += n.sample(&mut self.rng);
                s.pzt_sensor_v += n.sample(&mut self.rng);
            }
        }
        Ok(s)
    }
    fn write_command(&mut self, command: &Command) -> Result<(), HwError> {
        self.inner.write_command(command)
    }
    fn tick(&mut self) -> Result<(), HwError> {
        self.inner.tick()
    }
    fn sample_timing(&self) -> Option<(u64, bool)> {
        self.inner.sample_timing()
    }
    fn shutdown(&mut self) -> Result<(), HwError> {
        self.inner.shutdown()
    }
    fn probes(&self) -> Probes {
        self.inner.probes()
    }
    fn shape(&self) -> Option<hw::log::Shape> {
        self.inner.shape()
    }
}
