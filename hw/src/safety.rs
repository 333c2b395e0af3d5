//! Actuator safety applied to every command on the way out, on every backend: a clamp to the
//! D/A limit and a slew limit. (Non-finite commands never get here: the loop turns them into
//! 0 V and an error.)

/// Limits on what the loop may command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyLimits {
    /// |D/A command| ≤ this (V). The amplifier's ±260 V follows from the D/A's ±5 V × 52.
    pub dac_limit_v: f64,
    /// |Δ command| / Δt ≤ this (V/s); `f64::INFINITY` for none.
    pub slew_v_per_s: f64,
}

impl SafetyLimits {
    /// The paper's rig: ±5 V D/A, no slew limit beyond the amplifier's.
    pub const PAPER: SafetyLimits = SafetyLimits {
        dac_limit_v: 5.0,
        slew_v_per_s: f64::INFINITY,
    };
}

/// Counts of interventions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SafetyCounts {
    /// Commands clamped to the limit.
    pub clamped: u64,
    /// Commands slowed by the slew limit.
    pub slew_limited: u64,
}

/// The running limiter (remembers the last command for the slew limit).
#[derive(Debug, Clone, PartialEq)]
pub struct Safety {
    limits: SafetyLimits,
    last_v: f64,
    counts: SafetyCounts,
}

impl Safety {
    /// Start from 0 V.
    pub fn new(limits: SafetyLimits) -> Self {
        Safety {
            limits,
            last_v: 0.0,
            counts: SafetyCounts::default(),
        }
    }

    /// The limits.
    pub fn limits(&self) -> SafetyLimits {
        self.limits
    }

    /// The safe version of `dac_v` after `dt_s` since the last command.
    pub fn apply(&mut self, dac_v: f64, dt_s: f64) -> f64 {
        let lim = self.limits.dac_limit_v.abs();
        let want = if dac_v.is_finite() { dac_v } else { 0.0 };
        let mut v = want.clamp(-lim, lim);
        if v != want {
            self.counts.clamped += 1;
        }
        let step = self.limits.slew_v_per_s * dt_s.max(0.0);
        if step.is_finite() && (v - self.last_v).abs() > step {
            v = self.last_v + step * (v - self.last_v).signum();
            self.counts.slew_limited += 1;
        }
        self.last_v = v;
        v
    }

    /// What it did so far.
    pub fn counts(&self) -> SafetyCounts {
        self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        #[test]
        fn no_command_sequence_gets_past_the_clamp_or_the_slew_limit(
            cmds in proptest::collection::vec(proptest::num::f64::ANY, 1..300),
            limit in 0.1f64..10.0,
            slew in 1.0f64..5000.0,
        ) {
            let mut s = Safety::new(SafetyLimits { dac_limit_v: limit, slew_v_per_s: slew });
            let dt = 0.002;
            let mut last = 0.0;
            for c in cmds {
                let v = s.apply(c, dt);
                proptest::prop_assert!(v.is_finite());
                proptest::prop_assert!(v.abs() <= limit + 1e-12);
                proptest::prop_assert!((v - last).abs() <= slew * dt + 1e-9);
                last = v;
            }
        }
    }

    #[test]
    fn in_range_commands_pass_unchanged_and_interventions_are_counted() {
        let mut s = Safety::new(SafetyLimits::PAPER);
        assert_eq!(s.apply(1.25, 0.002), 1.25);
        assert_eq!(s.apply(-7.0, 0.002), -5.0);
        assert_eq!(s.counts().clamped, 1);
        let mut s = Safety::new(SafetyLimits {
            dac_limit_v: 5.0,
            slew_v_per_s: 100.0,
        });
        assert!((s.apply(5.0, 0.002) - 0.2).abs() < 1e-12);
        assert_eq!(s.counts().slew_limited, 1);
    }
}
