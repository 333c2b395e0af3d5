//! Faults the twin backend plays on a schedule, for shadow mode to be tested against (#27):
//! physical ones — a crack (`stiffness=-2%@30s`: every mode's stiffness scaled, mass and shape
//! kept, the twin re-placed at that time), a tip mass (`tip_mass=+10%@30s`: the accelerometer's
//! mass, the twin rebuilt from the calibrated physical values) — and in the signal chain — a
//! sensor's gain (`sensor_gain=accel:0.8@20s`), a stuck sensor (`stuck=pzt@20s`: it holds
//! its value), the amplifier's gain (`amp_gain=0.5@20s`). One spec for `simulate --fault` and
//! `serve --inject`; the physical faults need the linear twin (they swap its model).

use std::sync::Arc;

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::linear_twin::{LinearModel, ModalPerturbation};
use crate::model::tuning::tuned_params;

/// A sensor channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// The accelerometer.
    Accel,
    /// The PZT sensor.
    Pzt,
}

impl Channel {
    fn parse(s: &str) -> Option<Self> {
        match s {
            "accel" | "accel_v" => Some(Channel::Accel),
            "pzt" | "pzt_sensor_v" => Some(Channel::Pzt),
            _ => None,
        }
    }

    /// Its name (`accel`, `pzt`).
    pub fn name(self) -> &'static str {
        match self {
            Channel::Accel => "accel",
            Channel::Pzt => "pzt",
        }
    }
}

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultKind {
    /// Every mode's stiffness × (1 + this) (−0.02: a crack).
    Stiffness(f64),
    /// The accelerometer's mass × (1 + this).
    TipMass(f64),
    /// A sensor's gain × this.
    SensorGain(Channel, f64),
    /// A sensor holds its value.
    Stuck(Channel),
    /// The amplifier's gain × this.
    AmpGain(f64),
}

/// One fault and when it starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// What.
    pub kind: FaultKind,
    /// From when (s).
    pub at_s: f64,
}

impl Fault {
    /// Whether it changes the beam (needs the linear twin).
    pub fn is_physical(&self) -> bool {
        matches!(self.kind, FaultKind::Stiffness(_) | FaultKind::TipMass(_))
    }

    /// The spec it was written as (`stiffness=-2%@30s`).
    pub fn label(&self) -> String {
        let what = match self.kind {
            FaultKind::Stiffness(r) => format!("stiffness={:+}%", r * 100.0),
            FaultKind::TipMass(r) => format!("tip_mass={:+}%", r * 100.0),
            FaultKind::SensorGain(c, g) => format!("sensor_gain={}:{g}", c.name()),
            FaultKind::Stuck(c) => format!("stuck={}", c.name()),
            FaultKind::AmpGain(g) => format!("amp_gain={g}"),
        };
        format!("{what}@{}s", self.at_s)
    }
}

/// The fault keys [`parse_faults`] knows.
pub const FAULT_KEYS: [&str; 5] = ["stiffness", "tip_mass", "sensor_gain", "stuck", "amp_gain"];

/// Whether `part` (`key=…`) is a fault of this module (the others of a `--inject` list are the
/// link's).
pub fn is_fault_part(part: &str) -> bool {
    part.split_once('=')
        .is_some_and(|(k, _)| FAULT_KEYS.contains(&k.trim()))
}

/// Parse `stiffness=-2%@30s,tip_mass=+10%@30s,sensor_gain=accel:0.8@20s,stuck=pzt@20s,
/// amp_gain=0.5@20s` (any of them, any order); errors name `name` and the part.
pub fn parse_faults(spec: &str, name: &'static str) -> Result<Vec<Fault>, TwinError> {
    let bad = |part: &str, m: &str| TwinError::Argument {
        name,
        message: format!("`{part}`: {m}"),
    };
    let mut out = Vec::new();
    for part in spec.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (k, rest) = part
            .split_once('=')
            .ok_or_else(|| bad(part, "expected key=value@TIMEs"))?;
        let (v, t) = rest
            .rsplit_once('@')
            .ok_or_else(|| bad(part, "give the time it starts: …@30s"))?;
        let at_s: f64 = t
            .strip_suffix('s')
            .unwrap_or(t)
            .parse()
            .ok()
            .filter(|x: &f64| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| bad(part, "the time after @ must be seconds ≥ 0 (30s)"))?;
        let percent = |v: &str| -> Result<f64, TwinError> {
            v.strip_suffix('%')
                .and_then(|p| p.parse::<f64>().ok())
                .filter(|p| p.is_finite() && *p > -100.0 && *p <= 1000.0)
                .map(|p| p / 100.0)
                .ok_or_else(|| bad(part, "a change in percent above −100 % (−2%, +10%)"))
        };
        let gain = |v: &str| -> Result<f64, TwinError> {
            v.parse::<f64>()
                .ok()
                .filter(|g| g.is_finite() && *g >= 0.0 && *g <= 100.0)
                .ok_or_else(|| bad(part, "a gain in [0, 100]"))
        };
        let channel =
            |v: &str| Channel::parse(v).ok_or_else(|| bad(part, "the channel is accel or pzt"));
        let kind = match k {
            "stiffness" => FaultKind::Stiffness(percent(v)?),
            "tip_mass" => FaultKind::TipMass(percent(v)?),
            "sensor_gain" => {
                let (c, g) = v
                    .split_once(':')
                    .ok_or_else(|| bad(part, "expected sensor_gain=CHANNEL:GAIN@Ts"))?;
                FaultKind::SensorGain(channel(c)?, gain(g)?)
            }
            "stuck" => FaultKind::Stuck(channel(v)?),
            "amp_gain" => FaultKind::AmpGain(gain(v)?),
            _ => return Err(bad(part, &format!("fault keys: {}", FAULT_KEYS.join(", ")))),
        };
        out.push(Fault { kind, at_s });
    }
    out.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    Ok(out)
}

/// The model a physical fault swaps in, built before the run (a swap is then a projection):
/// `base` with every mode's frequency × √(1 + r) for a stiffness change, or the twin rebuilt
/// from `cfg` (the calibrated values, the targets dropped so the change is not calibrated
/// away) with the heavier accelerometer, kept to as many modes as `base`.
pub fn faulted_model(
    cfg: &BeamConfig,
    base: &LinearModel,
    kind: FaultKind,
) -> Result<Option<Arc<LinearModel>>, TwinError> {
    match kind {
        FaultKind::Stiffness(r) => {
            let modes = base.blocks().iter().filter(|b| b.dim == 2).count();
            Ok(Some(Arc::new(base.perturbed(&ModalPerturbation {
                frequency_scale: vec![(1.0 + r).sqrt(); modes],
                ..ModalPerturbation::default()
            })?)))
        }
        FaultKind::TipMass(r) => {
            let mut c = cfg.clone();
            c.targets = None;
            c.accelerometer.mass_kg *= 1.0 + r;
            let params = tuned_params(&c)?;
            let full = LinearModel::of(&c, &params)?;
            let k = base.blocks().iter().filter(|b| b.dim == 2).count();
            let all = full.blocks().iter().filter(|b| b.dim == 2).count();
            Ok(Some(if k < all {
                Arc::new(full.truncated(k)?)
            } else {
                full
            }))
        }
        _ => Ok(None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_bad_ones_name_the_argument_and_part() {
        let f = parse_faults(
            "stiffness=-2%@30s,tip_mass=+10%@30,sensor_gain=accel:0.8@20s,stuck=pzt@20s,amp_gain=0.5@20s",
            "fault",
        )
        .expect("parses");
        assert_eq!(f.len(), 5);
        assert_eq!(f[0].kind, FaultKind::SensorGain(Channel::Accel, 0.8));
        assert!(f
            .iter()
            .any(|x| x.kind == FaultKind::Stiffness(-0.02) && x.at_s == 30.0));
        assert!(f.iter().any(|x| x.kind == FaultKind::TipMass(0.1)));
        assert_eq!(f[0].label(), "sensor_gain=accel:0.8@20s");
        for bad in [
            "stiffness=-2@30s",
            "stiffness=-2%",
            "stuck=tip@1s",
            "amp_gain=-1@1s",
            "crack=1%@1s",
            "stiffness=-200%@1s",
            "stuck=pzt@-1s",
        ] {
            match parse_faults(bad, "fault") {
                Err(TwinError::Argument { name, message }) => {
                    assert_eq!(name, "fault");
                    assert!(
                        message.contains(bad.split(',').next().unwrap()),
                        "{message}"
                    );
                }
                other => panic!("{bad}: {other:?}"),
            }
        }
    }
}
