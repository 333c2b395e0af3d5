//! The one control loop: a [`Backend`] delivers samples and takes commands once per tick,
//! [`Ticker`] runs one tick (read a sample, let the [`controller::Controller`] compute, the
//! safety layer, write the command, advance) and [`run_loop`] drives it to the end, commanding
//! 0 V on every exit path.

use controller::{Command, Controller, Sample};

use crate::exchange::{Probes, Tick, TickTiming};
use crate::{log, realtime, safety, HwError};

/// A source of samples and sink of commands, advanced one tick at a time.
pub trait Backend {
    /// The tick period.
    fn sample_period_s(&self) -> f64;
    /// The input channels at the current tick.
    fn read_sample(&mut self) -> Result<Sample, HwError>;
    /// Set the actuator command held from now on.
    fn write_command(&mut self, command: &Command) -> Result<(), HwError>;
    /// Advance to the next tick.
    fn tick(&mut self) -> Result<(), HwError>;
    /// For device-paced backends: the last sample's arrival jitter (ns) and whether samples
    /// were missing before it. `None`: the loop paces itself.
    fn sample_timing(&self) -> Option<(u64, bool)> {
        None
    }
    /// End the session after the final 0 V command (a DAQ is told to stop).
    fn shutdown(&mut self) -> Result<(), HwError> {
        Ok(())
    }
    /// What the backend knows beyond the DAQ channels at the current tick (a twin knows the
    /// true tip motion, amplifier output and generator voltage), for the log.
    fn probes(&self) -> Probes {
        Probes::default()
    }
    /// The beam's shape at the current tick, when the backend knows it (the twin).
    fn shape(&self) -> Option<log::Shape> {
        None
    }
}

/// How [`run_loop`] runs.
#[derive(Debug, Clone)]
pub struct LoopOptions {
    /// Ticks to run.
    pub ticks: u64,
    /// Clamp and slew limit applied to every command.
    pub safety: safety::SafetyLimits,
    /// Set from a signal handler to stop at the next tick (0 V, log finalised).
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// Sleep to absolute deadlines each tick at this many times real time (`Some(1.0)`: real
    /// time; `Some(0.25)`: slow motion); `None` for device-paced backends and for simulation as
    /// fast as it goes.
    pub pace: Option<f64>,
}

/// What [`run_loop`] did.
#[derive(Debug, Clone, Default)]
pub struct LoopReport {
    /// Ticks completed.
    pub ticks: u64,
    /// Safety interventions.
    pub safety: safety::SafetyCounts,
    /// Timing of every tick.
    pub timing: realtime::TimingStats,
    /// Stopped early by the stop flag.
    pub stopped: bool,
}

/// The one control loop, a tick at a time: read → law → safety (finite check, clamp, slew) →
/// write → tick, optionally paced to absolute deadlines. [`run_loop`] drives it to the end;
/// a caller with work of its own between ticks (a training session) calls [`Ticker::tick`]
/// itself and [`Ticker::finish`] at the end. A non-finite command is never written: the actuator
/// goes to 0 V and the loop ends with [`HwError::NonFiniteCommand`] (one policy everywhere).
pub struct Ticker {
    dt_s: f64,
    guard: safety::Safety,
    pacer: Option<realtime::Pacer>,
    report: LoopReport,
}

impl Ticker {
    /// Start a loop on `backend` with `safety` limits; `pace` sleeps to absolute deadlines at
    /// that many times real time.
    pub fn new<B: Backend + ?Sized>(
        backend: &B,
        safety: safety::SafetyLimits,
        pace: Option<f64>,
    ) -> Self {
        let dt_s = backend.sample_period_s();
        // Never a panic on any speed: an unrepresentable period is an hour per tick.
        let period = |speed: f64| {
            std::time::Duration::try_from_secs_f64(dt_s / speed)
                .unwrap_or(std::time::Duration::from_secs(3600))
        };
        Ticker {
            dt_s,
            guard: safety::Safety::new(safety),
            pacer: pace.map(|speed| realtime::Pacer::start(period(speed))),
            report: LoopReport::default(),
        }
    }

    /// One tick. `on_tick(backend, controller, tick)` runs after the command is written and
    /// before the backend advances (the backend still shows the state the sample came from).
    pub fn tick<B: Backend + ?Sized, C: Controller + ?Sized>(
        &mut self,
        backend: &mut B,
        controller: &mut C,
        mut on_tick: impl FnMut(&B, &C, &Tick),
    ) -> Result<(), HwError> {
        let (mut jitter_ns, mut missed) = (0, false);
        if let Some(p) = &mut self.pacer {
            (jitter_ns, missed) = p.wait();
        }
        let sample = backend.read_sample()?;
        let t_in = realtime::monotonic_ns();
        if let Some((j, m)) = backend.sample_timing() {
            jitter_ns = j;
            missed |= m;
        }
        let raw = controller.step(&sample, self.dt_s);
        if !raw.dac_v.is_finite() {
            return Err(HwError::NonFiniteCommand {
                law: controller.name().to_string(),
                time_s: sample.time_s,
            });
        }
        let command = Command {
            dac_v: self.guard.apply(raw.dac_v, self.dt_s),
        };
        backend.write_command(&command)?;
        let timing = TickTiming {
            jitter_ns,
            latency_ns: realtime::monotonic_ns().saturating_sub(t_in),
            missed,
        };
        self.report
            .timing
            .record(timing.jitter_ns, timing.latency_ns, timing.missed);
        on_tick(
            backend,
            controller,
            &Tick {
                sample,
                command,
                timing,
            },
        );
        backend.tick()?;
        self.report.ticks += 1;
        Ok(())
    }

    /// End the loop: 0 V to the actuator, the backend shut down, the report.
    pub fn finish<B: Backend + ?Sized>(mut self, backend: &mut B) -> Result<LoopReport, HwError> {
        self.report.safety = self.guard.counts();
        let zero = backend.write_command(&Command { dac_v: 0.0 });
        let down = backend.shutdown();
        zero?;
        down?;
        Ok(self.report)
    }
}

/// The control loop to the end: [`Ticker`] for `opts.ticks` ticks or until `opts.stop` is set.
/// Whatever happens the actuator is left at 0 V and the backend shut down.
pub fn run_loop<B: Backend + ?Sized, C: Controller + ?Sized>(
    backend: &mut B,
    controller: &mut C,
    opts: &LoopOptions,
    mut on_tick: impl FnMut(&B, &C, &Tick),
) -> Result<LoopReport, HwError> {
    let mut ticker = Ticker::new(backend, opts.safety, opts.pace);
    let mut stopped = false;
    let mut result = Ok(());
    for _ in 0..opts.ticks {
        if opts
            .stop
            .as_ref()
            .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
        {
            stopped = true;
            break;
        }
        result = ticker.tick(backend, controller, &mut on_tick);
        if result.is_err() {
            break;
        }
    }
    let finished = ticker.finish(backend);
    result?;
    let mut report = finished?;
    report.stopped = stopped;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A first-order plant y' = −y + u, sampled: enough to see the loop close.
    struct Plant {
        y: f64,
        u: f64,
        t: f64,
        fail_at: Option<u64>,
        n: u64,
    }
    impl Backend for Plant {
        fn sample_period_s(&self) -> f64 {
            0.01
        }
        fn read_sample(&mut self) -> Result<Sample, HwError> {
            if Some(self.n) == self.fail_at {
                return Err(HwError::Backend {
                    backend: "plant".into(),
                    message: "cable pulled".into(),
                });
            }
            Ok(Sample {
                time_s: self.t,
                accel_v: self.y,
                pzt_sensor_v: 0.0,
            })
        }
        fn write_command(&mut self, c: &Command) -> Result<(), HwError> {
            self.u = c.dac_v;
            Ok(())
        }
        fn tick(&mut self) -> Result<(), HwError> {
            self.y += 0.01 * (-self.y + self.u);
            self.t += 0.01;
            self.n += 1;
            Ok(())
        }
    }

    struct Gain(f64);
    impl Controller for Gain {
        fn name(&self) -> &str {
            "gain"
        }
        fn step(&mut self, s: &Sample, _dt: f64) -> Command {
            Command {
                dac_v: -self.0 * s.accel_v,
            }
        }
        fn reset(&mut self) {}
    }

    fn run_ticks<C: Controller>(
        p: &mut Plant,
        c: &mut C,
        ticks: u64,
        on_tick: impl FnMut(&Plant, &C, &Tick),
    ) -> Result<LoopReport, HwError> {
        let opts = LoopOptions {
            ticks,
            safety: safety::SafetyLimits {
                dac_limit_v: 1e3,
                slew_v_per_s: f64::INFINITY,
            },
            stop: None,
            pace: None,
        };
        run_loop(p, c, &opts, on_tick)
    }

    fn plant(fail_at: Option<u64>) -> Plant {
        Plant {
            y: 1.0,
            u: 0.0,
            t: 0.0,
            fail_at,
            n: 0,
        }
    }

    #[test]
    fn feedback_through_the_loop_speeds_up_the_decay() {
        let mut open = plant(None);
        run_ticks(&mut open, &mut controller::OpenLoop, 100, |_, _, _| {}).unwrap();
        let mut closed = plant(None);
        let mut seen = 0;
        run_ticks(&mut closed, &mut Gain(4.0), 100, |_, _, t| {
            seen += 1;
            assert!(t.command.dac_v <= 0.0);
        })
        .unwrap();
        assert_eq!(seen, 100);
        assert!(
            closed.y.abs() < 0.1 * open.y.abs(),
            "{} vs {}",
            closed.y,
            open.y
        );
    }

    #[test]
    fn a_backend_error_still_leaves_the_actuator_at_zero() {
        let mut p = plant(Some(5));
        let err = run_ticks(&mut p, &mut Gain(4.0), 100, |_, _, _| {}).unwrap_err();
        assert!(err.to_string().contains("cable pulled"));
        assert_eq!(p.u, 0.0);
    }

    #[test]
    fn a_nan_command_is_refused_and_the_actuator_zeroed() {
        let mut p = plant(None);
        let err = run_ticks(&mut p, &mut Gain(f64::NAN), 10, |_, _, _| {}).unwrap_err();
        assert!(matches!(err, HwError::NonFiniteCommand { .. }), "{err}");
        assert_eq!(p.u, 0.0);
    }
}
