//! The FMU's variables, one table: name, value reference, causality, type, unit and start. Both
//! `modelDescription.xml` versions are written from it and the ABI looks value references up in
//! it, so the two cannot disagree.

/// A variable's role for the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// The simulation time (s).
    Independent,
    /// Set by the host before each step.
    Input,
    /// Read by the host after each step.
    Output,
    /// Set by the host before initialisation, fixed after.
    Parameter,
}

/// A variable's type (FMI 2.0 name / FMI 3.0 name).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `Real` / `Float64`.
    Real,
    /// `Integer` / `Int32`.
    Integer,
    /// `Boolean`.
    Boolean,
    /// `String`.
    String,
}

/// One variable of the FMU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variable {
    /// Its name in the host.
    pub name: &'static str,
    /// Its value reference.
    pub vr: u32,
    /// Its role.
    pub causality: Causality,
    /// Its type.
    pub kind: Kind,
    /// Its unit (a name of the unit table, [`UNITS`]), where it has one.
    pub unit: Option<&'static str>,
    /// What it is.
    pub description: &'static str,
}

/// Value reference of the time.
pub const VR_TIME: u32 = 0;
/// Value reference of the D/A command input (V).
pub const VR_DAC_V: u32 = 1;
/// Value reference of the tip force input (N).
pub const VR_TIP_FORCE_N: u32 = 2;
/// Value reference of the accelerometer channel at the A/D (V).
pub const VR_ACCEL_V: u32 = 10;
/// Value reference of the PZT-sensor channel at the A/D (V).
pub const VR_PZT_SENSOR_V: u32 = 11;
/// Value reference of the true deflection at the accelerometer (m).
pub const VR_TIP_DEFLECTION_M: u32 = 12;
/// Value reference of the true acceleration at the accelerometer (m/s²).
pub const VR_TIP_ACCEL_MPS2: u32 = 13;
/// Value reference of the amplifier output (V).
pub const VR_AMP_V: u32 = 14;
/// Value reference of the excitation's signal-generator voltage (V).
pub const VR_GENERATOR_V: u32 = 15;
/// Value reference of the D/A voltage written after the loop's clamp (V).
pub const VR_DAC_APPLIED_V: u32 = 16;
/// Value reference of the beam-model parameter (`rapier`, `linear`, `linear:K`).
pub const VR_MODEL: u32 = 100;
/// Value reference of the excitation parameter (`simulate --excite`'s grammar).
pub const VR_EXCITATION: u32 = 101;
/// Value reference of the noise seed parameter.
pub const VR_SEED: u32 = 102;
/// Value reference of the sensor-noise switch.
pub const VR_NOISE: u32 = 103;
/// Value reference of the converters' quantisation switch.
pub const VR_QUANTISE: u32 = 104;

const fn var(
    name: &'static str,
    vr: u32,
    causality: Causality,
    kind: Kind,
    unit: Option<&'static str>,
    description: &'static str,
) -> Variable {
    Variable {
        name,
        vr,
        causality,
        kind,
        unit,
        description,
    }
}

/// Every variable of the FMU, in the order of `modelDescription.xml` (FMI 2.0 indexes them
/// from 1 in this order).
pub const VARIABLES: &[Variable] = &[
    var("time", VR_TIME, Causality::Independent, Kind::Real, Some("s"), "Simulation time"),
    var(
        "dac_v",
        VR_DAC_V,
        Causality::Input,
        Kind::Real,
        Some("V"),
        "D/A command (the controller's output), clamped to the D/A range, quantised when quantise is on",
    ),
    var(
        "tip_force_n",
        VR_TIP_FORCE_N,
        Causality::Input,
        Kind::Real,
        Some("N"),
        "Force on the beam's tip, held over each tick, on top of the excitation",
    ),
    var(
        "accel_v",
        VR_ACCEL_V,
        Causality::Output,
        Kind::Real,
        Some("V"),
        "Accelerometer channel at the A/D (as the controller sees it)",
    ),
    var(
        "pzt_sensor_v",
        VR_PZT_SENSOR_V,
        Causality::Output,
        Kind::Real,
        Some("V"),
        "PZT-sensor channel at the A/D (as the controller sees it)",
    ),
    var(
        "tip_deflection_m",
        VR_TIP_DEFLECTION_M,
        Causality::Output,
        Kind::Real,
        Some("m"),
        "True deflection at the accelerometer",
    ),
    var(
        "tip_accel_mps2",
        VR_TIP_ACCEL_MPS2,
        Causality::Output,
        Kind::Real,
        Some("m/s2"),
        "True acceleration at the accelerometer",
    ),
    var(
        "amp_v",
        VR_AMP_V,
        Causality::Output,
        Kind::Real,
        Some("V"),
        "Amplifier output driving the actuator patch",
    ),
    var(
        "generator_v",
        VR_GENERATOR_V,
        Causality::Output,
        Kind::Real,
        Some("V"),
        "The excitation's signal-generator voltage (added after the D/A)",
    ),
    var(
        "dac_applied_v",
        VR_DAC_APPLIED_V,
        Causality::Output,
        Kind::Real,
        Some("V"),
        "The D/A voltage written in the last tick, after the loop's clamp",
    ),
    var(
        "model",
        VR_MODEL,
        Causality::Parameter,
        Kind::String,
        None,
        "Beam model: rapier (the multibody chain), linear (its linearisation) or linear:K",
    ),
    var(
        "excitation",
        VR_EXCITATION,
        Causality::Parameter,
        Kind::String,
        None,
        "Excitation played by the twin: tap[:N_S] | release[:M] | sine:HZ[:V] | chirp[:F0:F1[:V]] | random[:V_RMS] | none",
    ),
    var(
        "seed",
        VR_SEED,
        Causality::Parameter,
        Kind::Integer,
        None,
        "Sensor-noise seed (0 to 2147483647)",
    ),
    var(
        "noise",
        VR_NOISE,
        Causality::Parameter,
        Kind::Boolean,
        None,
        "Sensor noise as the rig config sets it (false: none)",
    ),
    var(
        "quantise",
        VR_QUANTISE,
        Causality::Parameter,
        Kind::Boolean,
        None,
        "A/D and D/A quantisation as the rig config sets it (false: 24-bit converters)",
    ),
];

/// The units the variables use: name and SI base-unit exponents (kg, m, s, A).
pub const UNITS: &[(&str, [i32; 4])] = &[
    ("s", [0, 0, 1, 0]),
    ("V", [1, 2, -3, -1]),
    ("N", [1, 1, -2, 0]),
    ("m", [0, 1, 0, 0]),
    ("m/s2", [0, 1, -2, 0]),
];

/// The variable of value reference `vr`.
pub fn by_vr(vr: u32) -> Option<&'static Variable> {
    VARIABLES.iter().find(|v| v.vr == vr)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_value_references_are_unique_and_units_are_declared() {
        for (i, a) in VARIABLES.iter().enumerate() {
            for b in &VARIABLES[i + 1..] {
                assert_ne!(a.name, b.name);
                assert_ne!(a.vr, b.vr, "{} and {}", a.name, b.name);
            }
            if let Some(u) = a.unit {
                assert!(UNITS.iter().any(|(n, _)| *n == u), "{}: {u}", a.name);
            }
            assert_eq!(by_vr(a.vr), Some(a));
        }
    }
}
