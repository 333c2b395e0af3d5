//! A running law that another thread may change at a tick boundary: a new law (a live
//! parameter change, validated and built there), arm/disarm and a latched e-stop — the same
//! rules as the training console's (`arm` starts the law from rest, e-stop holds 0 V until
//! cleared, and clearing it leaves control off until the next `arm`). A new law takes the
//! running one's state ([`Controller::carry_state`]: delay line, filters, controller state), so
//! a parameter change is bumpless; arming — after a disarm or an e-stop — starts from rest.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use controller::{Command, Controller};

/// What the loop takes at the start of its next tick: a law waiting to replace the running
/// one, and whether control is armed and the e-stop latched; and what the loop leaves there,
/// the time of the tick it ran last (an operator's change is stamped with it).
pub struct LawSlot {
    next: Mutex<Option<Box<dyn Controller + Send>>>,
    armed: AtomicBool,
    estopped: AtomicBool,
    /// `f64` bits of the latest tick's sample time (s).
    now_s: AtomicU64,
}

impl Default for LawSlot {
    /// Armed (a run's law is on from its start), no e-stop.
    fn default() -> Self {
        LawSlot {
            next: Mutex::new(None),
            armed: AtomicBool::new(true),
            estopped: AtomicBool::new(false),
            now_s: AtomicU64::new(0),
        }
    }
}

impl LawSlot {
    /// Offer `law` to the loop (replacing any not yet taken).
    pub fn offer(&self, law: Box<dyn Controller + Send>) {
        if let Ok(mut g) = self.next.lock() {
            *g = Some(law);
        }
    }

    /// Arm (`true`: the law runs from rest at the next tick) or disarm (0 V from the next tick).
    /// Arming while the e-stop is latched is refused.
    pub fn set_armed(&self, armed: bool) -> Result<(), &'static str> {
        if armed && self.estopped() {
            return Err("e-stop latched: clear it (estop = false) first");
        }
        self.armed.store(armed, Ordering::SeqCst);
        Ok(())
    }

    /// Latch the e-stop (`true`: 0 V from the next tick, disarmed) or clear it (`false`:
    /// control stays off until armed).
    pub fn set_estop(&self, on: bool) {
        if on {
            self.armed.store(false, Ordering::SeqCst);
        }
        self.estopped.store(on, Ordering::SeqCst);
    }

    /// Control armed.
    pub fn armed(&self) -> bool {
        self.armed.load(Ordering::SeqCst)
    }

    /// E-stop latched.
    pub fn estopped(&self) -> bool {
        self.estopped.load(Ordering::SeqCst)
    }

    /// The sample time of the latest tick the loop has run (s; 0 before the first). A change
    /// made now takes effect at the tick after it — or the one after that, when it lands while
    /// a tick is being computed (that tick had already read the slot).
    pub fn now_s(&self) -> f64 {
        f64::from_bits(self.now_s.load(Ordering::Relaxed))
    }

    fn on(&self) -> bool {
        self.armed() && !self.estopped()
    }
}

/// The running law behind a [`LawSlot`]: swapped at a tick boundary (the new law carrying the
/// old one's state), 0 V while off, reset when it comes back on.
pub struct LiveLaw {
    law: Box<dyn Controller + Send>,
    slot: Option<Arc<LawSlot>>,
    was_on: bool,
}

impl LiveLaw {
    /// `law`, changed through `slot` (`None`: nothing changes it).
    pub fn new(law: Box<dyn Controller + Send>, slot: Option<Arc<LawSlot>>) -> Self {
        LiveLaw {
            law,
            slot,
            was_on: true,
        }
    }
}

impl Controller for LiveLaw {
    fn name(&self) -> &str {
        self.law.name()
    }
    fn step(&mut self, sample: &controller::Sample, dt_s: f64) -> Command {
        let Some(slot) = &self.slot else {
            return self.law.step(sample, dt_s);
        };
        if let Some(mut new) = slot.next.try_lock().ok().and_then(|mut g| g.take()) {
            // Bumpless: the retuned law goes on from the running one's state. While off there
            // is nothing to carry: arming resets it anyway.
            if self.was_on {
                new.carry_state(self.law.as_ref());
            }
            self.law = new;
        }
        let command = if !slot.on() {
            self.was_on = false;
            Command { dac_v: 0.0 }
        } else {
            if !self.was_on {
                self.law.reset();
                self.was_on = true;
            }
            self.law.step(sample, dt_s)
        };
        // Left once the tick has read the slot: a change stamped with this time is taken at a
        // later tick, never at this one.
        slot.now_s.store(sample.time_s.to_bits(), Ordering::Relaxed);
        command
    }
    fn reset(&mut self) {
        self.law.reset();
    }
    fn internals(&self) -> controller::Internals {
        self.law.internals()
    }
    fn linear_model(&self) -> Option<controller::analysis::Siso> {
        self.law.linear_model()
    }
    fn law_model(&self) -> Option<controller::analysis::LawModel> {
        self.law.law_model()
    }
    fn running(&self) -> Option<&dyn std::any::Any> {
        self.law.running()
    }
    fn carry_state(&mut self, old: &dyn Controller) {
        self.law.carry_state(old)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::{OpenLoop, Sample};

    /// A law that answers the number of steps since its last reset, in volts.
    struct Count(usize);
    impl Controller for Count {
        fn name(&self) -> &str {
            "count"
        }
        fn step(&mut self, _: &Sample, _: f64) -> Command {
            self.0 += 1;
            Command {
                dac_v: self.0 as f64,
            }
        }
        fn reset(&mut self) {
            self.0 = 0;
        }
    }

    #[test]
    fn disarm_and_e_stop_give_0_v_from_the_next_tick_and_e_stop_blocks_arming_until_cleared() {
        let slot = Arc::new(LawSlot::default());
        let mut law = LiveLaw::new(Box::new(Count(0)), Some(slot.clone()));
        let s = Sample::default();
        let v = |l: &mut LiveLaw| l.step(&s, 0.002).dac_v;
        assert_eq!((v(&mut law), v(&mut law)), (1.0, 2.0));
        slot.set_armed(false).unwrap();
        assert_eq!(v(&mut law), 0.0);
        slot.set_armed(true).unwrap();
        assert_eq!(v(&mut law), 1.0, "armed again, the law starts from rest");
        slot.set_estop(true);
        assert_eq!(v(&mut law), 0.0);
        assert!(slot.set_armed(true).is_err());
        assert_eq!(v(&mut law), 0.0);
        slot.set_estop(false);
        assert_eq!(v(&mut law), 0.0, "clearing the e-stop does not arm");
        slot.set_armed(true).unwrap();
        assert_eq!(v(&mut law), 1.0);
        // A new law replaces the running one at the next tick.
        slot.offer(Box::new(OpenLoop));
        assert_eq!(v(&mut law), 0.0);
        assert_eq!(law.name(), OpenLoop.name());
    }

    fn apf(gain: f64) -> Box<dyn Controller + Send> {
        let mut c = crate::config::resolve("apf").unwrap().unwrap().config;
        c.apf.as_mut().unwrap().gain_v_per_v = gain;
        c.build(0.002).unwrap()
    }

    #[test]
    fn a_retuned_law_carries_the_running_state_and_arming_starts_from_rest() {
        let slot = Arc::new(LawSlot::default());
        let mut law = LiveLaw::new(apf(2.0), Some(slot.clone()));
        let s = |k: usize| Sample {
            time_s: k as f64 * 0.002,
            accel_v: 0.4 + 0.2 * (0.05 * k as f64).sin(),
            pzt_sensor_v: 0.0,
        };
        let mut k = 0;
        let mut step = |l: &mut LiveLaw| {
            k += 1;
            l.step(&s(k), 0.002).dac_v
        };
        for _ in 0..200 {
            step(&mut law);
        }
        // Twice the gain from the next tick: twice the command, never 0 V for a delay.
        let before = step(&mut law);
        slot.offer(apf(4.0));
        let after = step(&mut law);
        assert!(before.abs() > 0.5, "{before}");
        assert!(
            (after / before - 2.0).abs() < 0.1,
            "no drop to 0 V: {before} → {after}"
        );
        // After a disarm, arming again starts from rest (APF's delay: 0 V at first).
        slot.set_armed(false).unwrap();
        assert_eq!(step(&mut law), 0.0);
        slot.set_armed(true).unwrap();
        assert_eq!(step(&mut law), 0.0, "from rest: the delay line is empty");
        // A change taken while off carries nothing: armed, it still starts from rest.
        slot.set_estop(true);
        step(&mut law);
        slot.offer(apf(3.0));
        step(&mut law);
        slot.set_estop(false);
        slot.set_armed(true).unwrap();
        assert_eq!(step(&mut law), 0.0);
    }
}
