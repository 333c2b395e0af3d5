//! `comedi:///dev/comediN` (cargo feature `comedi`): the paper's PCL-818HD analogue input and
//! PCL-727 analogue output through libcomedi. Software-timed: one `comedi_data_read` per input
//! channel and one `comedi_data_write` per tick, paced by the loop's absolute deadlines.
//! Raw ↔ volts uses the drivers' range tables ([`crate::comedi_ranges`]), so the conversion is
//! the same code that is tested without a card.
//!
//! This is the only module allowed `unsafe`: the FFI calls themselves.
#![allow(unsafe_code)]

use std::ffi::{c_char, c_int, c_uint, CStr, CString};

use controller::{Command, Sample};

use crate::comedi_ranges::{range, ComediChannels, Range, MAXDATA_12BIT, PCL727_AO, PCL818HD_AI};
use crate::{Backend, HwError};

#[repr(C)]
struct ComediT {
    _private: [u8; 0],
}

#[link(name = "comedi")]
extern "C" {
    fn comedi_open(filename: *const c_char) -> *mut ComediT;
    fn comedi_close(it: *mut ComediT) -> c_int;
    fn comedi_errno() -> c_int;
    fn comedi_strerror(errnum: c_int) -> *const c_char;
    fn comedi_get_board_name(it: *mut ComediT) -> *const c_char;
    fn comedi_get_maxdata(it: *mut ComediT, subdevice: c_uint, channel: c_uint) -> c_uint;
    fn comedi_data_read(
        it: *mut ComediT,
        subd: c_uint,
        chan: c_uint,
        range: c_uint,
        aref: c_uint,
        data: *mut c_uint,
    ) -> c_int;
    fn comedi_data_write(
        it: *mut ComediT,
        subd: c_uint,
        chan: c_uint,
        range: c_uint,
        aref: c_uint,
        data: c_uint,
    ) -> c_int;
}

/// Which cards, subdevices, channels, ranges and reference the rig uses.
#[derive(Debug, Clone, PartialEq)]
pub struct ComediConfig {
    /// Device node of the analogue-input card (PCL-818HD).
    pub device: String,
    /// Subdevices, channels, ranges (the rig file's `[comedi]`).
    pub channels: ComediChannels,
    /// Sample period.
    pub sample_period_s: f64,
}

/// The comedi backend.
pub struct ComediDaq {
    it: *mut ComediT,
    /// The output card's handle (`it` again when one device serves both).
    ao_it: *mut ComediT,
    cfg: ComediConfig,
    ai: Range,
    ao: Range,
    ai_max: u32,
    ao_max: u32,
    t_s: f64,
}

fn last_error() -> String {
    // SAFETY: comedi_errno and comedi_strerror are thread-safe libcomedi calls returning an
    // error code and a pointer to a static string (or NULL).
    unsafe {
        let p = comedi_strerror(comedi_errno());
        if p.is_null() {
            "unknown comedi error".into()
        } else {
            CStr::from_ptr(p).to_string_lossy().into_owned()
        }
    }
}

impl ComediDaq {
    /// Open the device and check the ranges exist.
    pub fn open(cfg: ComediConfig) -> Result<Self, HwError> {
        let backend = format!("comedi://{}", cfg.device);
        let err = |m: String| HwError::Backend {
            backend: backend.clone(),
            message: m,
        };
        let ai = range(&PCL818HD_AI, cfg.channels.ai_range, "PCL-818HD").map_err(err)?;
        let ao = range(&PCL727_AO, cfg.channels.ao_range, "PCL-727").map_err(err)?;
        if ao.unit != "V" {
            return Err(err(format!(
                "PCL-727 range {} is a current range",
                cfg.channels.ao_range
            )));
        }
        let path = CString::new(cfg.device.clone())
            .map_err(|_| err("the device path contains a NUL byte".into()))?;
        // SAFETY: path is a valid NUL-terminated string for the duration of the call.
        let it = unsafe { comedi_open(path.as_ptr()) };
        if it.is_null() {
            return Err(err(format!(
                "cannot open {}: {} (is the card attached with comedi_config?)",
                cfg.device,
                last_error()
            )));
        }
        let ao_it = match &cfg.channels.ao_device {
            None => it,
            Some(dev) => {
                let p = CString::new(dev.clone())
                    .map_err(|_| err("the output device path contains a NUL byte".into()))?;
                // SAFETY: as above.
                let h = unsafe { comedi_open(p.as_ptr()) };
                if h.is_null() {
                    let e = last_error();
                    // SAFETY: `it` is live and closed exactly once here.
                    unsafe {
                        comedi_close(it);
                    }
                    return Err(err(format!("cannot open the output card {dev}: {e}")));
                }
                h
            }
        };
        // SAFETY: `it` and `ao_it` are live handles from comedi_open.
        let (ai_max, ao_max, board) = unsafe {
            let b = comedi_get_board_name(it);
            let board = if b.is_null() {
                String::new()
            } else {
                CStr::from_ptr(b).to_string_lossy().into_owned()
            };
            (
                comedi_get_maxdata(it, cfg.channels.ai_subdevice, cfg.channels.accel_channel),
                comedi_get_maxdata(ao_it, cfg.channels.ao_subdevice, cfg.channels.ao_channel),
                board,
            )
        };
        let d = ComediDaq {
            it,
            ao_it,
            ai,
            ao,
            ai_max: if ai_max == 0 { MAXDATA_12BIT } else { ai_max },
            ao_max: if ao_max == 0 { MAXDATA_12BIT } else { ao_max },
            t_s: 0.0,
            cfg,
        };
        if !board.is_empty() && !board.starts_with("pcl8") && !board.starts_with("pcl72") {
            return Err(err(format!(
                "board `{board}`: the range tables here are the PCL-818HD's and PCL-727's"
            )));
        }
        Ok(d)
    }

    fn read(&mut self, chan: u32) -> Result<f64, HwError> {
        let mut raw: c_uint = 0;
        // SAFETY: `self.it` is live until Drop; `raw` outlives the call.
        let r = unsafe {
            comedi_data_read(
                self.it,
                self.cfg.channels.ai_subdevice,
                chan,
                self.cfg.channels.ai_range as c_uint,
                self.cfg.channels.aref,
                &mut raw,
            )
        };
        if r < 0 {
            return Err(HwError::Backend {
                backend: format!("comedi://{}", self.cfg.device),
                message: format!("reading channel {chan}: {}", last_error()),
            });
        }
        Ok(self.ai.to_phys(raw, self.ai_max))
    }
}

impl Drop for ComediDaq {
    fn drop(&mut self) {
        // SAFETY: the handles came from comedi_open and are closed exactly once each.
        unsafe {
            if self.ao_it != self.it {
                comedi_close(self.ao_it);
            }
            comedi_close(self.it);
        }
    }
}

impl Backend for ComediDaq {
    fn sample_period_s(&self) -> f64 {
        self.cfg.sample_period_s
    }

    fn read_sample(&mut self) -> Result<Sample, HwError> {
        let accel_v = self.read(self.cfg.channels.accel_channel)?;
        let pzt_sensor_v = self.read(self.cfg.channels.pzt_channel)?;
        Ok(Sample {
            time_s: self.t_s,
            accel_v,
            pzt_sensor_v,
        })
    }

    fn write_command(&mut self, command: &Command) -> Result<(), HwError> {
        let raw = self.ao.from_phys(command.dac_v, self.ao_max);
        // SAFETY: `self.it` is live until Drop.
        let r = unsafe {
            comedi_data_write(
                self.ao_it,
                self.cfg.channels.ao_subdevice,
                self.cfg.channels.ao_channel,
                self.cfg.channels.ao_range as c_uint,
                self.cfg.channels.aref,
                raw,
            )
        };
        if r < 0 {
            return Err(HwError::Backend {
                backend: format!("comedi://{}", self.cfg.device),
                message: format!("writing the actuator: {}", last_error()),
            });
        }
        Ok(())
    }

    fn tick(&mut self) -> Result<(), HwError> {
        self.t_s += self.cfg.sample_period_s;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channels(ao_range: usize) -> ComediChannels {
        ComediChannels {
            ao_device: None,
            ai_subdevice: 0,
            accel_channel: 0,
            pzt_channel: 1,
            ai_range: 8,
            ao_subdevice: 0,
            ao_channel: 0,
            ao_range,
            aref: 0,
        }
    }

    #[test]
    fn opening_a_missing_device_is_a_clear_error() {
        let open = |device: &str, ao_range| {
            ComediDaq::open(ComediConfig {
                device: device.into(),
                channels: channels(ao_range),
                sample_period_s: 0.002,
            })
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
        };
        let e = open("/dev/comedi-does-not-exist", 2);
        assert!(e.contains("cannot open /dev/comedi-does-not-exist"), "{e}");
        let e = open("/dev/comedi0", 3);
        assert!(e.contains("current range"), "{e}");
    }
}
