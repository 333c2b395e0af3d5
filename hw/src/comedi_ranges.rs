//! Comedi's raw ↔ physical conversion for the paper's cards, I/O-free (always compiled, so it is
//! tested in CI without a card): the PCL-818HD analogue input (driver `pcl818`, board
//! `pcl818hd`, 12 bits) and the PCL-727 analogue output (driver `pcl726`, board `pcl727`,
//! 12 bits), with the range tables those drivers register.
//!
//! The conversion is comedi's linear one (`comedi_to_phys` / `comedi_from_phys`): for a range
//! [min, max] and maxdata M, volts = min + raw·(max − min)/M and raw = round((v − min)·M/(max −
//! min)), clipped to [0, M]; out-of-range inputs saturate as the card does.

/// Where the rig's signals sit on the cards: the rig file's `[comedi]` table.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComediChannels {
    /// Output card's device node when separate from the input card's (PCL-727).
    pub ao_device: Option<String>,
    /// PCL-818HD analogue-input subdevice.
    pub ai_subdevice: u32,
    /// Accelerometer input channel.
    pub accel_channel: u32,
    /// PZT-sensor input channel.
    pub pzt_channel: u32,
    /// Input range index (PCL-818HD table; 8 = ±10 V).
    pub ai_range: usize,
    /// PCL-727 analogue-output subdevice.
    pub ao_subdevice: u32,
    /// Actuator output channel.
    pub ao_channel: u32,
    /// Output range index (PCL-727 table; 2 = ±5 V).
    pub ao_range: usize,
    /// Analogue reference: 0 ground, 1 common, 2 differential, 3 other.
    pub aref: u32,
}

impl ComediChannels {
    /// Check the ranges and reference; `Err((key, message))` names the offending field.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if self.ai_range >= PCL818HD_AI.len() {
            return Err(("ai_range", "the PCL-818HD has ranges 0..8".into()));
        }
        if self.ao_range >= PCL727_AO.len() || PCL727_AO[self.ao_range].unit != "V" {
            return Err(("ao_range", "the PCL-727 voltage ranges are 0..2".into()));
        }
        if self.aref > 3 {
            return Err(("aref", "0 ground, 1 common, 2 differential, 3 other".into()));
        }
        Ok(())
    }
}

/// One range of a comedi subdevice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower end (V, or mA for current ranges).
    pub min: f64,
    /// Upper end.
    pub max: f64,
    /// Unit label.
    pub unit: &'static str,
}

const fn bip(v: f64) -> Range {
    Range {
        min: -v,
        max: v,
        unit: "V",
    }
}

const fn uni(v: f64) -> Range {
    Range {
        min: 0.0,
        max: v,
        unit: "V",
    }
}

/// `range_pcl818h_ai` (pcl818.c), used by the PCL-818H and PCL-818HD: index → range.
pub const PCL818HD_AI: [Range; 9] = [
    bip(5.0),
    bip(2.5),
    bip(1.25),
    bip(0.625),
    uni(10.0),
    uni(5.0),
    uni(2.5),
    uni(1.25),
    bip(10.0),
];

/// `rangelist_727` (pcl726.c): the PCL-727's analogue-output ranges.
pub const PCL727_AO: [Range; 4] = [
    uni(5.0),
    uni(10.0),
    bip(5.0),
    Range {
        min: 4.0,
        max: 20.0,
        unit: "mA",
    },
];

/// maxdata of both cards' converters (12 bits).
pub const MAXDATA_12BIT: u32 = 0x0fff;

/// The paper's settings: AI ±10 V is PCL-818HD range 8; AO ±5 V is PCL-727 range 2.
pub const PAPER_AI_RANGE: usize = 8;
/// See [`PAPER_AI_RANGE`].
pub const PAPER_AO_RANGE: usize = 2;

impl Range {
    /// Raw code → physical value.
    pub fn to_phys(&self, raw: u32, maxdata: u32) -> f64 {
        let raw = raw.min(maxdata);
        self.min + raw as f64 * (self.max - self.min) / maxdata as f64
    }

    /// Physical value → nearest raw code, saturating at 0 and maxdata (NaN → the code nearest
    /// 0 V, the safe output).
    pub fn from_phys(&self, value: f64, maxdata: u32) -> u32 {
        let v = if value.is_nan() {
            0.0f64.clamp(self.min, self.max)
        } else {
            value
        };
        let x = ((v - self.min) * maxdata as f64 / (self.max - self.min)).round();
        x.clamp(0.0, maxdata as f64) as u32
    }

    /// One code step.
    pub fn lsb(&self, maxdata: u32) -> f64 {
        (self.max - self.min) / maxdata as f64
    }
}

/// A range by index, or an error naming the table.
pub fn range(table: &'static [Range], index: usize, name: &str) -> Result<Range, String> {
    table.get(index).copied().ok_or_else(|| {
        format!(
            "range {index} does not exist on the {name} ({} ranges: 0..{})",
            table.len(),
            table.len() - 1
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_to_volts_round_trips_on_every_pcl818hd_and_pcl727_voltage_range() {
        for (name, table) in [("PCL-818HD", &PCL818HD_AI[..]), ("PCL-727", &PCL727_AO[..])] {
            for r in table {
                for raw in 0..=MAXDATA_12BIT {
                    let v = r.to_phys(raw, MAXDATA_12BIT);
                    assert_eq!(r.from_phys(v, MAXDATA_12BIT), raw, "{name} {r:?} raw {raw}");
                }
                // Physical → raw → physical stays within half a code.
                for k in 0..=1000 {
                    let v = r.min + (r.max - r.min) * k as f64 / 1000.0;
                    let back = r.to_phys(r.from_phys(v, MAXDATA_12BIT), MAXDATA_12BIT);
                    assert!((back - v).abs() <= 0.5 * r.lsb(MAXDATA_12BIT) + 1e-12);
                }
            }
        }
    }

    #[test]
    fn the_papers_ranges_and_saturation() {
        let ai = PCL818HD_AI[PAPER_AI_RANGE];
        assert_eq!((ai.min, ai.max), (-10.0, 10.0));
        let ao = PCL727_AO[PAPER_AO_RANGE];
        assert_eq!((ao.min, ao.max), (-5.0, 5.0));
        assert_eq!(ao.from_phys(99.0, MAXDATA_12BIT), MAXDATA_12BIT);
        assert_eq!(ao.from_phys(-99.0, MAXDATA_12BIT), 0);
        // 0 V on a bipolar 12-bit range is code 2047.5 → 2048 (nearest), within half a code.
        let z = ao.from_phys(f64::NAN, MAXDATA_12BIT);
        assert!(ao.to_phys(z, MAXDATA_12BIT).abs() <= 0.5 * ao.lsb(MAXDATA_12BIT) + 1e-12);
        assert!(range(&PCL727_AO, 7, "PCL-727")
            .unwrap_err()
            .contains("0..3"));
    }
}
