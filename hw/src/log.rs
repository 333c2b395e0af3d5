//! MCAP run logs: one schema for twin and rig runs, JSON messages with `jsonschema` schemas
//! generated from the message structs (schemars; Foxglove plots them directly), chunked and
//! zstd-compressed.
//!
//! Channels: `/daq/sample`, `/daq/command`, `/controller/state`, `/twin/shape` (twin runs),
//! `/loop/timing` (paced runs), `/run/meta` (one message at t = 0), and the channels of any
//! other crate's [`Message`] types (the training engine's). `log_time` is the sample time in ns.
//! A metadata record named `beamtwin` holds the full rig and controller configs, versions and
//! seed.
//!
//! Reading is split into an I/O-free core ([`decode_log`], bytes in, typed records out) and a
//! file adapter ([`read_log`]). A file cut short (crash, full disk) decodes up to the last
//! complete chunk: the error carries that readable prefix.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::HwError;

/// Topic names.
pub mod topic {
    /// Sampled inputs.
    pub const SAMPLE: &str = "/daq/sample";
    /// Actuator commands.
    pub const COMMAND: &str = "/daq/command";
    /// Law internals.
    pub const CONTROLLER: &str = "/controller/state";
    /// Beam shape (twin runs).
    pub const SHAPE: &str = "/twin/shape";
    /// Run description.
    pub const META: &str = "/run/meta";
    /// Real-time loop timing (rig and paced runs).
    pub const TIMING: &str = "/loop/timing";
}

/// A message type with a channel of its own. The channel's JSON schema is generated from the
/// struct (so it cannot drift from the fields); other crates log their own messages through
/// [`Recorder::message`] and read them back with [`RunLog::messages`] (the training messages
/// live with the training engine).
pub trait Message: Serialize + serde::de::DeserializeOwned + JsonSchema {
    /// The channel's topic.
    const TOPIC: &'static str;
    /// The schema's name (`beamtwin.DaqSample`).
    const SCHEMA: &'static str;
    /// The message's time (its MCAP log time).
    fn t_s(&self) -> f64;
}

/// `impl_message!(Type, TOPIC, "beamtwin.Type")`: [`Message`] for a struct whose time is its
/// `t_s` field — the one way every crate gives its messages a channel.
#[macro_export]
macro_rules! impl_message {
    ($ty:ty, $topic:expr, $name:literal) => {
        impl $crate::log::Message for $ty {
            const TOPIC: &'static str = $topic;
            const SCHEMA: &'static str = $name;
            fn t_s(&self) -> f64 {
                self.t_s
            }
        }
    };
}
impl_message!(DaqSample, topic::SAMPLE, "beamtwin.DaqSample");
impl_message!(DaqCommand, topic::COMMAND, "beamtwin.DaqCommand");
impl_message!(
    ControllerState,
    topic::CONTROLLER,
    "beamtwin.ControllerState"
);
impl_message!(TwinShape, topic::SHAPE, "beamtwin.TwinShape");
impl_message!(LoopTiming, topic::TIMING, "beamtwin.LoopTiming");

impl Message for RunMeta {
    const TOPIC: &'static str = topic::META;
    const SCHEMA: &'static str = "beamtwin.RunMeta";
    fn t_s(&self) -> f64 {
        0.0
    }
}

/// The JSON schema (draft 2020-12, sub-schemas inlined so a viewer needs no `$ref`) of a message
/// type, titled with its schema name.
pub fn schema_of<M: Message>() -> String {
    let mut schema = schemars::generate::SchemaSettings::draft2020_12()
        .with(|s| s.inline_subschemas = true)
        .into_generator()
        .into_root_schema_for::<M>();
    schema.insert("title".into(), M::SCHEMA.into());
    let mut v = schema.to_value();
    without_null_types(&mut v);
    v.to_string()
}

/// Drop `null` from every type in a schema (#26): the JSON-schema parser of Foxglove Studio 1.x
/// and Lichtblick rejects a type union (`"type": ["number", "null"]`) and marks the channel
/// unusable. An absent value is an absent field instead (every `Option` field of a message is
/// skipped when `None`, and optional fields are not `required`).
fn without_null_types(v: &mut serde_json::Value) {
    use serde_json::Value;
    match v {
        Value::Object(o) => {
            if let Some(Value::Array(types)) = o.get_mut("type") {
                types.retain(|t| t != "null");
                if types.len() == 1 {
                    let t = types.remove(0);
                    o.insert("type".into(), t);
                }
            }
            for key in ["anyOf", "oneOf"] {
                if let Some(Value::Array(alts)) = o.get_mut(key) {
                    alts.retain(|a| a.get("type").is_none_or(|t| t != "null"));
                    if alts.len() == 1 {
                        if let Some(Value::Object(only)) = alts.pop() {
                            o.remove(key);
                            for (k, x) in only {
                                o.entry(k).or_insert(x);
                            }
                        }
                    }
                }
            }
            o.values_mut().for_each(without_null_types);
        }
        Value::Array(a) => a.iter_mut().for_each(without_null_types),
        _ => {}
    }
}

/// One `/loop/timing` message.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LoopTiming {
    /// Sample time.
    pub t_s: f64,
    /// Lateness of the wake-up or the sample's arrival against the tick grid (µs).
    pub jitter_us: f64,
    /// Sample in → command out (µs).
    pub latency_us: f64,
    /// Deadline missed or samples missing.
    pub missed: bool,
}

/// One `/daq/sample` message.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct DaqSample {
    /// Sample time.
    pub t_s: f64,
    /// Accelerometer channel (A/D volts).
    pub accel_v: f64,
    /// PZT-sensor channel (A/D volts).
    pub pzt_sensor_v: f64,
    /// True tip acceleration (twin only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip_accel_mps2: Option<f64>,
    /// True tip deflection (twin only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip_deflection_m: Option<f64>,
    /// The D/A voltage the device held over the period that ended at this sample (its
    /// readback), when it reports one: it differs from the command written the tick before when
    /// that command came too late for its deadline or the watchdog zeroed the output.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dac_held_v: Option<f64>,
    /// The device's number of the sample this tick used, when a network DAQ numbers them: a
    /// tick run on a held sample repeats the last, a lost sample skips one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device_seq: Option<u64>,
}

/// One `/daq/command` message.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct DaqCommand {
    /// Time the command was written.
    pub t_s: f64,
    /// What the law asked the D/A for.
    pub dac_v: f64,
    /// Amplifier output reaching the PZT actuator, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amp_v: Option<f64>,
    /// Signal-generator voltage added at the amplifier input, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator_v: Option<f64>,
}

/// One `/controller/state` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ControllerState {
    /// Time.
    pub t_s: f64,
    /// Law name.
    pub law: String,
    /// Delayed, filtered acceleration a_c.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filtered_v: Option<f64>,
    /// Sliding variable s_a.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sliding_v: Option<f64>,
    /// PPF filter outputs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ppf_v: Option<[f64; 2]>,
    /// A state-space law: the Euclidean norm of its state x[k+1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_norm: Option<f64>,
    /// A state-space law: gain·(C x + D y) before the D/A clamp (V).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_v: Option<f64>,
}

/// One segment's pose in the bending plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Pose {
    /// Centre x.
    pub x_m: f64,
    /// Centre z (deflection).
    pub z_m: f64,
    /// Absolute rotation about the bending axis.
    pub angle_rad: f64,
}

/// One `/twin/shape` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TwinShape {
    /// Time.
    pub t_s: f64,
    /// Segment length.
    pub segment_length_m: f64,
    /// Actuator voltage at this time.
    pub actuator_v: f64,
    /// Segment poses, clamp to tip.
    pub poses: Vec<Pose>,
}

/// The beam's shape as a backend knows it (segment length and poses, clamp to tip).
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    /// Segment length.
    pub segment_length_m: f64,
    /// Segment poses, clamp to tip.
    pub poses: Vec<Pose>,
}

/// One tick's log messages, built in one place from what the loop saw ([`TickMessages::new`]) and
/// written by [`Recorder::tick`] — inline, or on a writer thread for real-time runs.
#[derive(Debug, Clone, PartialEq)]
pub struct TickMessages {
    /// `/daq/sample`.
    pub sample: DaqSample,
    /// `/loop/timing` (paced and rig runs).
    pub timing: Option<LoopTiming>,
    /// `/daq/command`.
    pub command: DaqCommand,
    /// `/twin/shape` (at its own rate).
    pub shape: Option<TwinShape>,
    /// `/controller/state`.
    pub state: ControllerState,
    /// Messages a stage on the writer thread derived from the tick (shadow mode's
    /// `/shadow/*`, [`crate::writer::TickStage`]), written and streamed after the tick's own.
    pub extra: Vec<Encoded>,
}

impl TickMessages {
    /// The messages of one tick: the exchange, what the backend knows beyond it, the law's
    /// internals; `timing` adds `/loop/timing`, `shape` adds `/twin/shape`.
    pub fn new(
        tick: &crate::exchange::Tick,
        probes: &crate::exchange::Probes,
        law: &str,
        internals: &controller::Internals,
        timing: bool,
        shape: Option<Shape>,
    ) -> Self {
        let t_s = tick.sample.time_s;
        TickMessages {
            sample: DaqSample {
                t_s,
                accel_v: tick.sample.accel_v,
                pzt_sensor_v: tick.sample.pzt_sensor_v,
                tip_accel_mps2: probes.tip_accel_mps2,
                tip_deflection_m: probes.tip_deflection_m,
                dac_held_v: probes.dac_held_v,
                device_seq: probes.device_seq,
            },
            command: DaqCommand {
                t_s,
                dac_v: tick.command.dac_v,
                amp_v: probes.amp_v,
                generator_v: probes.generator_v,
            },
            state: ControllerState {
                t_s,
                law: law.to_string(),
                filtered_v: internals.filtered_v,
                sliding_v: internals.sliding_v,
                ppf_v: internals.ppf_v,
                state_norm: internals.state_norm,
                output_v: internals.output_v,
            },
            timing: timing.then(|| LoopTiming {
                t_s,
                jitter_us: tick.timing.jitter_ns as f64 / 1e3,
                latency_us: tick.timing.latency_ns as f64 / 1e3,
                missed: tick.timing.missed,
            }),
            shape: shape.map(|sh| TwinShape {
                t_s,
                segment_length_m: sh.segment_length_m,
                actuator_v: probes.amp_v.unwrap_or(0.0),
                poses: sh.poses,
            }),
            extra: Vec::new(),
        }
    }
}

/// The recorded time series of a run, one trace type for every run: the DAQ's channels and
/// commands every tick, and what the backend knows beyond them (columns left empty where it does
/// not).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// Sample times.
    pub t_s: Vec<f64>,
    /// Accelerometer channel as the DAQ read it.
    pub accel_v: Vec<f64>,
    /// PZT-sensor channel.
    pub pzt_sensor_v: Vec<f64>,
    /// D/A commands written.
    pub dac_v: Vec<f64>,
    /// Actuator volts (the backend's, or the D/A command times the nominal amplifier gain).
    pub amp_v: Vec<f64>,
    /// Signal generator at the amplifier input (empty when unknown).
    pub generator_v: Vec<f64>,
    /// True tip acceleration (empty when unknown).
    pub tip_accel_mps2: Vec<f64>,
    /// True tip deflection (empty when unknown).
    pub tip_deflection_m: Vec<f64>,
}

impl Trace {
    /// Append one tick; `amp_gain` turns a D/A command into actuator volts when the backend does
    /// not say.
    pub fn push(
        &mut self,
        tick: &crate::exchange::Tick,
        probes: &crate::exchange::Probes,
        amp_gain: f64,
    ) {
        self.t_s.push(tick.sample.time_s);
        self.accel_v.push(tick.sample.accel_v);
        self.pzt_sensor_v.push(tick.sample.pzt_sensor_v);
        self.dac_v.push(tick.command.dac_v);
        self.amp_v
            .push(probes.amp_v.unwrap_or(tick.command.dac_v * amp_gain));
        for (col, v) in [
            (&mut self.generator_v, probes.generator_v),
            (&mut self.tip_accel_mps2, probes.tip_accel_mps2),
            (&mut self.tip_deflection_m, probes.tip_deflection_m),
        ] {
            if let Some(v) = v {
                col.push(v);
            }
        }
    }

    /// The trace as an in-memory run log (samples and commands; no controller state or
    /// shapes), for identification and comparison without a file.
    pub fn to_log(&self, meta: RunMeta) -> RunLog {
        let n = self.t_s.len();
        RunLog {
            meta: Some(meta),
            samples: (0..n)
                .map(|k| DaqSample {
                    t_s: self.t_s[k],
                    accel_v: self.accel_v[k],
                    pzt_sensor_v: self.pzt_sensor_v[k],
                    tip_accel_mps2: self.tip_accel_mps2.get(k).copied(),
                    tip_deflection_m: self.tip_deflection_m.get(k).copied(),
                    dac_held_v: None,
                    device_seq: None,
                })
                .collect(),
            commands: (0..n)
                .map(|k| DaqCommand {
                    t_s: self.t_s[k],
                    dac_v: self.dac_v[k],
                    amp_v: Some(self.amp_v[k]),
                    generator_v: self.generator_v.get(k).copied(),
                })
                .collect(),
            ..RunLog::default()
        }
    }
}

/// The `/run/meta` message and the `beamtwin` metadata record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RunMeta {
    /// beamtwin version.
    pub beamtwin_version: String,
    /// `twin`, `udp://…`, `comedi://…`, `import:…`.
    pub backend: String,
    /// Law name.
    pub law: String,
    /// Excitation label.
    pub excitation: String,
    /// Sample period.
    pub sample_period_s: f64,
    /// Noise / generator seed.
    pub seed: u64,
    /// Full rig config (TOML).
    pub rig_toml: String,
    /// Full controller config (TOML), empty for open loop.
    pub controller_toml: String,
}

fn log_msg(path: &Path, message: impl std::fmt::Display) -> HwError {
    HwError::Log {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

/// An error and its causes; a full disk (ENOSPC, in whichever layer the OS error came through)
/// said as such (#24 item 14: the MCAP writer's "I/O error from writing" hid it).
fn log_err(path: &Path, e: impl std::error::Error) -> HwError {
    let mut message = e.to_string();
    let mut cause = e.source();
    let mut full = false;
    while let Some(c) = cause {
        if let Some(io) = c.downcast_ref::<std::io::Error>() {
            full |= io.raw_os_error() == Some(nix::libc::ENOSPC);
        }
        let text = c.to_string();
        if !message.contains(&text) {
            message = format!("{message}: {text}");
        }
        cause = c.source();
    }
    let direct = std::error::Error::source(&e).is_none() && message.contains("(os error 28)");
    if full || direct {
        message = format!("the disk is full (no space left on the device): {message}");
    }
    log_msg(path, message)
}

/// `t_s` rounded to whole nanoseconds.
fn on_ns_grid(t_s: f64) -> f64 {
    (t_s * 1e9).round() / 1e9
}

fn nanos(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e9).round() as u64
}

/// A message of any [`Message`] type, serialised and ready for [`Recorder::encoded`]: what the
/// log writer thread is handed for the channels it does not know the type of.
#[derive(Debug, Clone)]
pub struct Encoded {
    topic: &'static str,
    schema_name: &'static str,
    schema: fn() -> String,
    t_s: f64,
    data: Vec<u8>,
}

impl Encoded {
    /// Serialise `msg` (its schema is generated only if its channel is new).
    pub fn of<M: Message>(msg: &M) -> Result<Self, serde_json::Error> {
        Ok(Encoded {
            topic: M::TOPIC,
            schema_name: M::SCHEMA,
            schema: schema_of::<M>,
            t_s: msg.t_s(),
            data: serde_json::to_vec(msg)?,
        })
    }

    /// Its channel's topic.
    pub fn topic(&self) -> &'static str {
        self.topic
    }

    /// Its schema's name.
    pub fn schema_name(&self) -> &'static str {
        self.schema_name
    }

    /// Its channel's JSON schema ([`schema_of`]).
    pub fn schema(&self) -> String {
        (self.schema)()
    }

    /// Its time.
    pub fn t_s(&self) -> f64 {
        self.t_s
    }

    /// The message, as JSON.
    pub fn data(&self) -> &[u8] {
        &self.data
    }
}

impl PartialEq for Encoded {
    fn eq(&self, other: &Self) -> bool {
        (self.topic, self.t_s, &self.data) == (other.topic, other.t_s, &other.data)
    }
}

/// Writes one run's MCAP log. Dropping an unfinished recorder finishes it, so a log is
/// finalised on every exit path.
pub struct Recorder {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
}

impl Recorder {
    /// Create `path`, write the metadata and the `/run/meta` message; each channel is registered
    /// with its first message.
    pub fn create(path: &Path, meta: &RunMeta) -> Result<Self, HwError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| log_err(path, e))?;
        }
        // Claimed (never over an input of this process, nor a FIFO or device), but written in
        // place: a killed run leaves its readable prefix under its own name.
        crate::files::check_output(path)?;
        let file = File::create(path).map_err(|e| log_msg(path, crate::files::io_message(&e)))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(256 * 1024))
            .profile("")
            .library(format!("beamtwin {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| log_err(path, e))?;
        let mut md = BTreeMap::new();
        let value = serde_json::to_value(meta).map_err(|e| log_err(path, e))?;
        if let serde_json::Value::Object(m) = value {
            for (k, v) in m {
                let s = match v {
                    serde_json::Value::String(s) => s,
                    other => other.to_string(),
                };
                md.insert(k, s);
            }
        }
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "beamtwin".into(),
                metadata: md,
            })
            .map_err(|e| log_err(path, e))?;
        let mut rec = Recorder {
            path: path.to_path_buf(),
            writer: Some(writer),
            channels: BTreeMap::new(),
            sequence: 0,
        };
        rec.message(meta)?;
        Ok(rec)
    }

    /// Log one message on its own channel (registered, with its schema, by its first message).
    pub fn message<M: Message>(&mut self, msg: &M) -> Result<(), HwError> {
        let e = Encoded::of(msg).map_err(|e| log_err(&self.path, e))?;
        self.encoded(&e)
    }

    /// Log a message encoded beforehand ([`Encoded::of`]: on another thread, say).
    pub fn encoded(&mut self, e: &Encoded) -> Result<(), HwError> {
        let w = self
            .writer
            .as_mut()
            .ok_or_else(|| log_msg(&self.path, "recorder already finished"))?;
        // A channel is registered with its first message, so a log lists only the channels
        // it has data on.
        let channel_id = match self.channels.get(e.topic) {
            Some(id) => *id,
            None => {
                let sid = w
                    .add_schema(e.schema_name, "jsonschema", (e.schema)().as_bytes())
                    .map_err(|e| log_err(&self.path, e))?;
                let cid = w
                    .add_channel(sid, e.topic, "json", &BTreeMap::new())
                    .map_err(|e| log_err(&self.path, e))?;
                self.channels.insert(e.topic, cid);
                cid
            }
        };
        self.sequence = self.sequence.wrapping_add(1);
        let t = nanos(e.t_s);
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time: t,
                publish_time: t,
            },
            &e.data,
        )
        .map_err(|e| log_err(&self.path, e))
    }

    /// Log one input sample.
    /// Its time is written on the nanosecond grid of the MCAP log time, so `t_s` and
    /// `log_time` agree exactly and the JSON stays short (0.30000000000000004 → 0.3).
    pub fn sample(&mut self, m: &DaqSample) -> Result<(), HwError> {
        let m = DaqSample {
            t_s: on_ns_grid(m.t_s),
            ..*m
        };
        self.message(&m)
    }
    /// Log one command (time on the nanosecond grid, as for samples).
    pub fn command(&mut self, m: &DaqCommand) -> Result<(), HwError> {
        let m = DaqCommand {
            t_s: on_ns_grid(m.t_s),
            ..*m
        };
        self.message(&m)
    }
    /// Log one tick's messages.
    pub fn tick(&mut self, m: &TickMessages) -> Result<(), HwError> {
        self.sample(&m.sample)?;
        self.command(&m.command)?;
        self.message(&m.state)?;
        if let Some(t) = &m.timing {
            self.message(t)?;
        }
        if let Some(sh) = &m.shape {
            self.message(sh)?;
        }
        for e in &m.extra {
            self.encoded(e)?;
        }
        Ok(())
    }

    /// Add a metadata record (e.g. link statistics at the end of a rig run).
    pub fn metadata(
        &mut self,
        name: &str,
        values: BTreeMap<String, String>,
    ) -> Result<(), HwError> {
        let w = self
            .writer
            .as_mut()
            .ok_or_else(|| log_msg(&self.path, "recorder already finished"))?;
        w.write_metadata(&mcap::records::Metadata {
            name: name.into(),
            metadata: values,
        })
        .map_err(|e| log_err(&self.path, e))
    }

    /// The file it writes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Write the summary and close the file.
    pub fn finish(mut self) -> Result<(), HwError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<(), HwError> {
        if let Some(mut w) = self.writer.take() {
            w.finish().map_err(|e| log_err(&self.path, e))?;
            let mut inner = w.into_inner();
            std::io::Write::flush(&mut inner).map_err(|e| log_err(&self.path, e))?;
        }
        Ok(())
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.finish_inner();
    }
}

/// A run log loaded back into typed records.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunLog {
    /// The run description (from `/run/meta`).
    pub meta: Option<RunMeta>,
    /// Metadata records, by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// `/daq/sample`, in time order.
    pub samples: Vec<DaqSample>,
    /// `/daq/command`.
    pub commands: Vec<DaqCommand>,
    /// `/controller/state`.
    pub controller: Vec<ControllerState>,
    /// `/twin/shape`.
    pub shapes: Vec<TwinShape>,
    /// `/loop/timing`.
    pub timing: Vec<LoopTiming>,
    /// Messages on the other channels (as written, by topic), for their owners to read with
    /// [`RunLog::messages`].
    pub other: BTreeMap<String, Vec<Vec<u8>>>,
}

impl RunLog {
    /// Sample period from the meta, else from the samples' spacing.
    pub fn sample_period_s(&self) -> Option<f64> {
        if let Some(m) = &self.meta {
            return Some(m.sample_period_s);
        }
        let n = self.samples.len();
        (n >= 2).then(|| (self.samples[n - 1].t_s - self.samples[0].t_s) / (n - 1) as f64)
    }

    fn push(&mut self, topic: &str, data: &[u8]) -> Result<(), String> {
        let bad = |e: serde_json::Error| format!("{topic}: {e}");
        match topic {
            topic::SAMPLE => self.samples.push(match flat::sample(data) {
                Some(m) => m,
                None => serde_json::from_slice(data).map_err(bad)?,
            }),
            topic::COMMAND => self.commands.push(match flat::command(data) {
                Some(m) => m,
                None => serde_json::from_slice(data).map_err(bad)?,
            }),
            topic::CONTROLLER => self
                .controller
                .push(serde_json::from_slice(data).map_err(bad)?),
            topic::SHAPE => self.shapes.push(serde_json::from_slice(data).map_err(bad)?),
            topic::TIMING => self.timing.push(serde_json::from_slice(data).map_err(bad)?),
            topic::META => self.meta = Some(serde_json::from_slice(data).map_err(bad)?),
            other => self
                .other
                .entry(other.to_string())
                .or_default()
                .push(data.to_vec()),
        }
        Ok(())
    }

    /// The messages of type `M` (on its topic), decoded; an error names the topic and message.
    pub fn messages<M: Message>(&self) -> Result<Vec<M>, HwError> {
        let Some(raw) = self.other.get(M::TOPIC) else {
            return Ok(Vec::new());
        };
        raw.iter()
            .enumerate()
            .map(|(i, d)| {
                serde_json::from_slice(d).map_err(|e| HwError::Log {
                    path: M::TOPIC.to_string(),
                    message: format!("message {}: {e}", i + 1),
                })
            })
            .collect()
    }
}

/// A fast path for the two high-rate messages (one of each per tick: 3.6 million in an hour's
/// log), which are flat objects of numbers: `{"key":number|null,...}`. Anything else — other
/// keys, duplicates, strings, numbers outside JSON's grammar or f64's range — returns `None`
/// and the message goes through serde_json, so the result never differs from serde's except
/// that numbers are parsed correctly rounded (Rust's `f64::from_str`). Halves the decode time of
/// long logs (`beamtwin bench`).
mod flat {
    use super::{DaqCommand, DaqSample};

    /// Is `t` a JSON number (RFC 8259 §6)?
    fn json_number(t: &[u8]) -> bool {
        let mut i = 0;
        if t.get(i) == Some(&b'-') {
            i += 1;
        }
        match t.get(i) {
            Some(b'0') => i += 1,
            Some(b'1'..=b'9') => {
                while t.get(i).is_some_and(u8::is_ascii_digit) {
                    i += 1;
                }
            }
            _ => return false,
        }
        if t.get(i) == Some(&b'.') {
            i += 1;
            let s = i;
            while t.get(i).is_some_and(u8::is_ascii_digit) {
                i += 1;
            }
            if i == s {
                return false;
            }
        }
        if matches!(t.get(i), Some(b'e' | b'E')) {
            i += 1;
            if matches!(t.get(i), Some(b'+' | b'-')) {
                i += 1;
            }
            let s = i;
            while t.get(i).is_some_and(u8::is_ascii_digit) {
                i += 1;
            }
            if i == s {
                return false;
            }
        }
        i == t.len()
    }

    /// Parse `{"k":v,...}` with keys from `keys` into `out` (each at most once).
    /// `out[i]` = Some(Some(x)) for a number, Some(None) for null, None if absent.
    fn fields<const N: usize>(d: &[u8], keys: [&[u8]; N]) -> Option<[Option<Option<f64>>; N]> {
        let mut out = [None; N];
        let ws = |d: &[u8], mut i: usize| {
            while d
                .get(i)
                .is_some_and(|c| matches!(c, b' ' | b'\t' | b'\n' | b'\r'))
            {
                i += 1;
            }
            i
        };
        let mut i = ws(d, 0);
        if d.get(i) != Some(&b'{') {
            return None;
        }
        i = ws(d, i + 1);
        if d.get(i) == Some(&b'}') {
            return (ws(d, i + 1) == d.len()).then_some(out);
        }
        loop {
            if d.get(i) != Some(&b'"') {
                return None;
            }
            let start = i + 1;
            let len = d.get(start..)?.iter().position(|c| *c == b'"')?;
            let key = &d[start..start + len];
            let slot = keys.iter().position(|k| *k == key)?;
            if out[slot].is_some() {
                return None;
            }
            i = ws(d, start + len + 1);
            if d.get(i) != Some(&b':') {
                return None;
            }
            i = ws(d, i + 1);
            let vs = i;
            while d
                .get(i)
                .is_some_and(|c| !matches!(c, b',' | b'}' | b' ' | b'\t' | b'\n' | b'\r'))
            {
                i += 1;
            }
            let tok = &d[vs..i];
            out[slot] = Some(if tok == b"null" {
                None
            } else {
                if !json_number(tok) {
                    return None;
                }
                let x: f64 = std::str::from_utf8(tok).ok()?.parse().ok()?;
                if !x.is_finite() {
                    return None;
                }
                Some(x)
            });
            i = ws(d, i);
            match d.get(i) {
                Some(b',') => i = ws(d, i + 1),
                Some(b'}') => return (ws(d, i + 1) == d.len()).then_some(out),
                _ => return None,
            }
        }
    }

    pub(super) fn sample(d: &[u8]) -> Option<DaqSample> {
        let [t, a, p, ta, td] = fields(
            d,
            [
                b"t_s",
                b"accel_v",
                b"pzt_sensor_v",
                b"tip_accel_mps2",
                b"tip_deflection_m",
            ],
        )?;
        Some(DaqSample {
            t_s: t??,
            accel_v: a??,
            pzt_sensor_v: p??,
            tip_accel_mps2: ta.flatten(),
            tip_deflection_m: td.flatten(),
            dac_held_v: None,
            device_seq: None,
        })
    }

    pub(super) fn command(d: &[u8]) -> Option<DaqCommand> {
        let [t, dac, amp, generator] = fields(d, [b"t_s", b"dac_v", b"amp_v", b"generator_v"])?;
        Some(DaqCommand {
            t_s: t??,
            dac_v: dac??,
            amp_v: amp.flatten(),
            generator_v: generator.flatten(),
        })
    }

    #[cfg(test)]
    mod tests {
        use super::*;
        use proptest::prelude::*;

        fn opt() -> impl Strategy<Value = Option<f64>> {
            prop_oneof![
                Just(None),
                any::<f64>()
                    .prop_filter("finite", |x| x.is_finite())
                    .prop_map(Some)
            ]
        }

        proptest! {
            #[test]
            fn fast_path_reads_back_what_serde_wrote_exactly(
                t in -1e6f64..1e6, a in any::<f64>().prop_filter("finite", |x| x.is_finite()),
                p in -10.0f64..10.0, ta in opt(), td in opt(), amp in opt(), generator in opt(),
            ) {
                let s = DaqSample { t_s: t, accel_v: a, pzt_sensor_v: p, tip_accel_mps2: ta, tip_deflection_m: td, dac_held_v: None, device_seq: None };
                let bytes = serde_json::to_vec(&s).unwrap();
                prop_assert_eq!(sample(&bytes), Some(s));
                let c = DaqCommand { t_s: t, dac_v: p, amp_v: amp, generator_v: generator };
                let bytes = serde_json::to_vec(&c).unwrap();
                prop_assert_eq!(command(&bytes), Some(c));
            }

            #[test]
            fn on_any_bytes_the_fast_path_agrees_with_serde_or_defers_to_it(data in proptest::collection::vec(any::<u8>(), 0..80)) {
                if let Some(s) = sample(&data) {
                    let via_serde: DaqSample = serde_json::from_slice(&data).unwrap();
                    prop_assert_eq!(s.tip_accel_mps2.is_some(), via_serde.tip_accel_mps2.is_some());
                    prop_assert!((s.t_s - via_serde.t_s).abs() <= 1e-15 * s.t_s.abs());
                }
            }
        }

        #[test]
        fn what_is_not_plain_json_numbers_goes_to_serde() {
            for bad in [
                &br#"{"t_s":1,"dac_v":.5}"#[..],
                br#"{"t_s":1,"dac_v":+5}"#,
                br#"{"t_s":1,"dac_v":1e999}"#,
                br#"{"t_s":1,"dac_v":NaN}"#,
                br#"{"t_s":1,"t_s":2,"dac_v":0}"#,
                br#"{"t_s":1,"dac_v":"0"}"#,
                br#"{"t_s":1,"dac_v":0,"other":1}"#,
                br#"{"t_s":1,"dac_v":0} x"#,
                br#"{"t_s":1}"#,
            ] {
                assert_eq!(command(bad), None, "{}", String::from_utf8_lossy(bad));
            }
            let c = command(br#" { "t_s" : 0.5 , "dac_v":-1.25e-3,"amp_v":null } "#).unwrap();
            assert_eq!((c.t_s, c.dac_v, c.amp_v), (0.5, -1.25e-3, None));
        }
    }
}

/// Why a log could not be decoded in full.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodeFailure {
    /// What went wrong.
    pub message: String,
    /// Whatever was readable before it.
    pub prefix: RunLog,
}

/// Decode MCAP bytes (I/O-free). A file without a footer or with a damaged record gives a
/// [`DecodeFailure`] holding everything readable before the damage.
///
/// The sans-I/O reader walks the file's top-level records; chunks are unpacked here, with their
/// claimed uncompressed size checked against [`record_length_limit`] and their CRC checked, so
/// that no damaged length field can make the decoder allocate or spin without bound (mcap
/// 0.24's own chunk decompression loops forever on a chunk that claims more than it holds).
pub fn decode_log(bytes: &[u8]) -> Result<RunLog, Box<DecodeFailure>> {
    use mcap::records::Record;
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut log = Decoded::default();
    let fail = |log: &Decoded, message: String| {
        Box::new(DecodeFailure {
            message,
            prefix: log.log.clone(),
        })
    };
    if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
        return Err(fail(
            &log,
            "not an MCAP file: no MCAP magic at the start".into(),
        ));
    }
    let limit = record_length_limit(bytes.len());
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_emit_chunks(true)
            .with_record_length_limit(limit),
    );
    let mut rest = bytes;
    let mut saw_footer = false;
    while let Some(event) = reader.next_event() {
        let event = event.map_err(|e| fail(&log, format!("damaged or truncated: {e}")))?;
        let need = match event {
            LinearReadEvent::ReadRequest(need) => need,
            LinearReadEvent::Record { data, opcode } => {
                let rec = mcap::read::parse_record(opcode, data)
                    .map_err(|e| fail(&log, format!("damaged record: {e}")))?;
                match rec {
                    Record::Chunk { header, data } => {
                        let inner = unpack_chunk(&header, &data, limit)
                            .map_err(|m| fail(&log, format!("damaged chunk: {m}")))?;
                        let mut at = 0;
                        while at < inner.len() {
                            let (opcode, body) = split_record(&inner[at..]).ok_or_else(|| {
                                fail(&log, "damaged chunk: a record runs past its end".into())
                            })?;
                            at += 9 + body.len();
                            let rec = mcap::read::parse_record(opcode, body)
                                .map_err(|e| fail(&log, format!("damaged record: {e}")))?;
                            log.take(rec).map_err(|m| fail(&log, m))?;
                        }
                    }
                    Record::Footer(_) => saw_footer = true,
                    rec => log.take(rec).map_err(|m| fail(&log, m))?,
                }
                continue;
            }
        };
        if rest.is_empty() {
            break;
        }
        let len = need.min(rest.len());
        reader.insert(len).copy_from_slice(&rest[..len]);
        reader.notify_read(len);
        rest = &rest[len..];
    }
    if !saw_footer {
        return Err(fail(
            &log,
            "truncated: the file ends before its footer".into(),
        ));
    }
    Ok(log.log)
}

/// A log being decoded: what has been read and the channel ids seen so far.
#[derive(Default)]
struct Decoded {
    log: RunLog,
    topics: BTreeMap<u16, String>,
}

impl Decoded {
    /// Take one record that is not a chunk or the footer.
    fn take(&mut self, rec: mcap::records::Record<'_>) -> Result<(), String> {
        use mcap::records::Record;
        match rec {
            Record::Channel(c) => {
                self.topics.insert(c.id, c.topic.clone());
            }
            Record::Message { header, data } => {
                let t = self
                    .topics
                    .get(&header.channel_id)
                    .ok_or_else(|| format!("message on unknown channel {}", header.channel_id))?;
                self.log.push(t, &data)?;
            }
            Record::Metadata(m) => {
                self.log.metadata.insert(m.name.clone(), m.metadata.clone());
            }
            _ => {}
        }
        Ok(())
    }
}

/// One record at the start of `bytes`: its opcode and body, or `None` if it runs past the end.
fn split_record(bytes: &[u8]) -> Option<(u8, &[u8])> {
    let len = u64::from_le_bytes(bytes.get(1..9)?.try_into().ok()?);
    let end = usize::try_from(len).ok()?.checked_add(9)?;
    Some((bytes[0], bytes.get(9..end)?))
}

/// A chunk's records, decompressed, after checking the claimed size and the CRC.
fn unpack_chunk(
    header: &mcap::records::ChunkHeader,
    data: &[u8],
    limit: usize,
) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let size = usize::try_from(header.uncompressed_size)
        .ok()
        .filter(|&n| n <= limit)
        .ok_or_else(|| {
            format!(
                "it claims {} bytes uncompressed, more than the {limit} bytes a log this size can hold",
                header.uncompressed_size
            )
        })?;
    let out = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, size).map_err(|e| format!("zstd: {e}"))?,
        "lz4" => {
            let mut out = Vec::with_capacity(size);
            lz4::Decoder::new(data)
                .and_then(|d| d.take(size as u64 + 1).read_to_end(&mut out))
                .map_err(|e| format!("lz4: {e}"))?;
            out
        }
        other => return Err(format!("unknown compression `{other}`")),
    };
    if out.len() != size {
        return Err(format!(
            "it holds {} bytes uncompressed, not the {size} its header claims",
            out.len()
        ));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(&out) != header.uncompressed_crc {
        return Err("its CRC does not match its contents".into());
    }
    Ok(out)
}

/// The largest record (or chunk, compressed or not) [`decode_log`] accepts from `file_len` bytes.
/// Our writer closes a chunk at 256 KiB, so real records are far smaller; the limit only stops a
/// damaged length field (a flipped bit in a chunk's `uncompressed_size`) from asking for exabytes.
/// It grows with the file (a chunk may expand ~100× when decompressed) between 16 MiB and 1 GiB.
pub fn record_length_limit(file_len: usize) -> usize {
    file_len.saturating_mul(128).clamp(16 << 20, 1 << 30)
}

/// The error of a truncated or damaged log: what happened and how much was readable.
fn truncated(path: &Path, f: &DecodeFailure) -> HwError {
    let last = f.prefix.samples.last().map_or(0.0, |s| s.t_s);
    HwError::TruncatedLog {
        path: path.display().to_string(),
        message: format!(
            "{}; {} samples readable (up to t = {last:.3} s)",
            f.message,
            f.prefix.samples.len()
        ),
        samples_readable: f.prefix.samples.len(),
    }
}

/// Read a log file. A truncated or damaged file gives [`HwError::TruncatedLog`], saying how
/// much of it was readable ([`read_log_recovering`] gives that prefix).
pub fn read_log(path: &Path) -> Result<RunLog, HwError> {
    // The one way to open an input: a regular file or a pipe, at most 2 GiB.
    let bytes = crate::files::read_input(path, crate::files::InputKind::Log)?;
    decode_log(&bytes).map_err(|f| truncated(path, &f))
}

/// Read a log, or — when it is truncated or damaged but holds at least two samples (a run that
/// was killed, a disk that filled) — its readable prefix, with the reason as a warning for the
/// user. Anything less readable is the error [`read_log`] gives.
pub fn read_log_recovering(path: &Path) -> Result<(RunLog, Option<String>), HwError> {
    let bytes = crate::files::read_input(path, crate::files::InputKind::Log)?;
    match decode_log(&bytes) {
        Ok(log) => Ok((log, None)),
        Err(f) if f.prefix.samples.len() >= 2 => {
            let warning = format!("{}; using its readable prefix", truncated(path, &f));
            Ok((f.prefix, Some(warning)))
        }
        Err(f) => Err(truncated(path, &f)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> RunMeta {
        RunMeta {
            beamtwin_version: "test".into(),
            backend: "twin".into(),
            law: "apf".into(),
            excitation: "tap:0.01".into(),
            sample_period_s: 0.002,
            seed: 3,
            rig_toml: "[beam]\nlength_m = 0.62\n".into(),
            controller_toml: "law = \"apf\"\n".into(),
        }
    }

    fn write_run(path: &Path, n: usize) {
        let mut r = Recorder::create(path, &meta()).unwrap();
        for k in 0..n {
            let t = k as f64 * 0.002;
            r.sample(&DaqSample {
                t_s: t,
                accel_v: (t * 10.0).sin(),
                pzt_sensor_v: 0.5,
                tip_accel_mps2: Some(1.0),
                tip_deflection_m: None,
                dac_held_v: None,
                device_seq: None,
            })
            .unwrap();
            r.command(&DaqCommand {
                t_s: t,
                dac_v: -0.1 * k as f64,
                amp_v: Some(1.0),
                generator_v: None,
            })
            .unwrap();
        }
        r.finish().unwrap();
    }

    #[test]
    fn a_written_log_reads_back_with_its_samples_commands_and_configs() {
        let dir = std::env::temp_dir().join(format!("hwlog-{}", std::process::id()));
        let path = dir.join("run.mcap");
        write_run(&path, 5000);
        let log = read_log(&path).unwrap();
        assert_eq!(log.samples.len(), 5000);
        assert_eq!(log.commands.len(), 5000);
        assert_eq!(log.meta.as_ref().unwrap(), &meta());
        assert_eq!(log.metadata["beamtwin"]["law"], "apf");
        assert_eq!(log.metadata["beamtwin"]["seed"], "3");
        assert!((log.samples[1234].accel_v - (1234.0f64 * 0.002 * 10.0).sin()).abs() < 1e-12);
        assert_eq!(log.commands[10].dac_v, -1.0);
        assert_eq!(log.sample_period_s(), Some(0.002));
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn a_truncated_log_gives_a_clear_error_and_its_readable_prefix() {
        let dir = std::env::temp_dir().join(format!("hwlog-trunc-{}", std::process::id()));
        let path = dir.join("run.mcap");
        // Large enough for several 256 KiB chunks.
        write_run(&path, 60_000);
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
        match read_log(&cut) {
            Err(HwError::TruncatedLog {
                message,
                samples_readable,
                ..
            }) => {
                assert!(message.contains("samples readable"), "{message}");
                assert!(samples_readable > 0, "some chunks are complete");
                assert!(samples_readable < 60_000);
            }
            other => panic!("expected TruncatedLog, got {other:?}"),
        }
        let prefix = decode_log(&std::fs::read(&cut).unwrap())
            .unwrap_err()
            .prefix;
        assert!(prefix.meta.is_some());
        // The prefix is a true prefix: contiguous from t = 0.
        for (k, s) in prefix.samples.iter().enumerate() {
            assert!((s.t_s - k as f64 * 0.002).abs() < 1e-9);
        }
        // The recovering reader gives the same prefix, with a warning saying so.
        let (log, warning) = read_log_recovering(&cut).unwrap();
        assert!(log.samples.len() < 60_000 && log.samples.len() > 1);
        assert!(warning.unwrap().contains("readable prefix"));
        assert_eq!(read_log_recovering(&path).unwrap().1, None);
        let junk = dir.join("junk.mcap");
        std::fs::write(&junk, b"not an mcap file at all").unwrap();
        assert!(read_log(&junk).is_err());
        assert!(read_log_recovering(&junk).is_err());
        std::fs::remove_dir_all(dir).ok();
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// Any cut, any flipped bytes, any garbage: an error or a log, never a panic; a cut
        /// file is always an error.
        #[test]
        fn corrupt_or_truncated_bytes_never_panic_the_decoder(
            cut in 0usize..100_000,
            flips in proptest::collection::vec((0usize..100_000, 1u8..=255), 0..6),
            garbage in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..200),
        ) {
            let bytes = small_log_bytes();
            let n = bytes.len();
            let cut = cut % n;
            proptest::prop_assert!(decode_log(&bytes[..cut]).is_err());
            let mut flipped = bytes.to_vec();
            for (at, x) in &flips {
                flipped[at % n] ^= x;
            }
            let _ = decode_log(&flipped);
            let mut g = mcap::MAGIC.to_vec();
            g.extend_from_slice(&garbage);
            proptest::prop_assert!(decode_log(&g).is_err());
            proptest::prop_assert!(decode_log(&garbage).is_err());
        }
    }

    /// Whether any `type` in `v` is a list (a union, e.g. with `null`), or an `anyOf`/`oneOf`
    /// offers `null`: what the JSON-schema parser of older Foxglove viewers rejects.
    fn type_union_in(v: &serde_json::Value) -> bool {
        match v {
            serde_json::Value::Object(o) => {
                o.get("type").is_some_and(|t| t.is_array())
                    || ["anyOf", "oneOf"].iter().any(|k| {
                        o.get(*k).and_then(|a| a.as_array()).is_some_and(|a| {
                            a.iter().any(|x| x.get("type").is_some_and(|t| t == "null"))
                        })
                    })
                    || o.values().any(type_union_in)
            }
            serde_json::Value::Array(a) => a.iter().any(type_union_in),
            _ => false,
        }
    }

    #[test]
    fn no_channel_schema_holds_a_type_union_and_an_absent_value_is_an_absent_field() {
        for schema in [
            schema_of::<DaqSample>(),
            schema_of::<DaqCommand>(),
            schema_of::<ControllerState>(),
            schema_of::<TwinShape>(),
            schema_of::<LoopTiming>(),
            schema_of::<RunMeta>(),
        ] {
            let v: serde_json::Value = serde_json::from_str(&schema).unwrap();
            assert!(!type_union_in(&v), "{schema}");
            assert!(!schema.contains("null"), "{schema}");
        }
        // The walker finds what schemars wrote before (so the check could fail).
        let union: serde_json::Value =
            serde_json::from_str(r#"{"properties":{"a":{"type":["number","null"]}}}"#).unwrap();
        assert!(type_union_in(&union));
        let text = serde_json::to_string(&DaqCommand {
            t_s: 0.5,
            dac_v: 0.1,
            amp_v: None,
            generator_v: None,
        })
        .unwrap();
        assert_eq!(text, r#"{"t_s":0.5,"dac_v":0.1}"#);
    }

    /// The generated schema of `full` (every optional field set) lists exactly its fields, with
    /// the JSON type of each, and requires exactly the ones that are always written.
    fn schema_matches<M: Message>(full: M, always: &[&str]) {
        let schema: serde_json::Value = serde_json::from_str(&schema_of::<M>()).unwrap();
        assert_eq!(schema["title"], M::SCHEMA);
        assert!(!schema.to_string().contains("$ref"), "inlined: {schema}");
        let props = schema["properties"].as_object().unwrap();
        let value = serde_json::to_value(&full).unwrap();
        let fields = value.as_object().unwrap();
        let names = |m: &serde_json::Map<String, serde_json::Value>| {
            let mut k = m.keys().cloned().collect::<Vec<_>>();
            k.sort();
            k
        };
        assert_eq!(names(props), names(fields), "{}", M::SCHEMA);
        for (k, v) in fields {
            let ty = &props[k]["type"];
            let want = match v {
                serde_json::Value::Number(n) if n.is_f64() => "number",
                serde_json::Value::Number(_) => "integer",
                serde_json::Value::String(_) => "string",
                serde_json::Value::Bool(_) => "boolean",
                serde_json::Value::Array(_) => "array",
                _ => "object",
            };
            // One type, never a union with null (#26: Foxglove Studio 1.x and Lichtblick reject
            // a channel whose schema holds one).
            let ok = ty == want || (want == "integer" && ty == "number");
            assert!(ok, "{}.{k}: schema type {ty} for {v}", M::SCHEMA);
        }
        assert!(!type_union_in(&schema), "{}: {schema}", M::SCHEMA);
        let mut required: Vec<&str> = schema["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r.as_str().unwrap())
            .collect();
        required.sort_unstable();
        let mut always = always.to_vec();
        always.sort_unstable();
        assert_eq!(required, always, "{}", M::SCHEMA);
    }

    #[test]
    fn every_channel_schema_is_generated_from_its_struct_field_for_field() {
        schema_matches(
            DaqSample {
                t_s: 0.5,
                accel_v: 0.1,
                pzt_sensor_v: 0.2,
                tip_accel_mps2: Some(1.5),
                tip_deflection_m: Some(0.01),
                dac_held_v: Some(0.05),
                device_seq: Some(7),
            },
            &["t_s", "accel_v", "pzt_sensor_v"],
        );
        schema_matches(
            DaqCommand {
                t_s: 0.5,
                dac_v: 0.1,
                amp_v: Some(5.2),
                generator_v: Some(0.5),
            },
            &["t_s", "dac_v"],
        );
        schema_matches(
            ControllerState {
                t_s: 0.5,
                law: "apf".into(),
                filtered_v: Some(0.1),
                sliding_v: Some(0.2),
                ppf_v: Some([0.1, 0.2]),
                state_norm: Some(0.3),
                output_v: Some(0.4),
            },
            &["t_s", "law"],
        );
        schema_matches(
            TwinShape {
                t_s: 0.5,
                segment_length_m: 0.031,
                actuator_v: 1.5,
                poses: vec![Pose {
                    x_m: 0.1,
                    z_m: 0.2,
                    angle_rad: 0.3,
                }],
            },
            &["t_s", "segment_length_m", "actuator_v", "poses"],
        );
        let pose = serde_json::from_str::<serde_json::Value>(&schema_of::<TwinShape>()).unwrap()
            ["properties"]["poses"]["items"]["properties"]
            .as_object()
            .map(|m| {
                let mut k = m.keys().cloned().collect::<Vec<_>>();
                k.sort();
                k
            });
        assert_eq!(
            pose,
            Some(vec!["angle_rad".into(), "x_m".into(), "z_m".into()])
        );
        schema_matches(
            LoopTiming {
                t_s: 0.5,
                jitter_us: 3.5,
                latency_us: 20.5,
                missed: false,
            },
            &["t_s", "jitter_us", "latency_us", "missed"],
        );
        let m = meta();
        schema_matches(
            m,
            &[
                "beamtwin_version",
                "backend",
                "law",
                "excitation",
                "sample_period_s",
                "seed",
                "rig_toml",
                "controller_toml",
            ],
        );
    }

    /// Offsets of the top-level records after the magic: (opcode, offset of the opcode byte).
    fn records(bytes: &[u8]) -> Vec<(u8, usize)> {
        let mut at = 8;
        let mut out = Vec::new();
        while at + 9 <= bytes.len() {
            let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
            out.push((bytes[at], at));
            at += 9 + len;
        }
        out
    }

    #[test]
    fn a_chunk_claiming_an_absurd_uncompressed_size_is_an_error_not_an_abort() {
        // CI once aborted here: a random bit flip made a chunk claim 5.98e18 bytes, and the
        // reader tried to allocate them. Every chunk gets the same treatment on purpose.
        let bytes = small_log_bytes();
        let chunks: Vec<usize> = records(bytes)
            .into_iter()
            .filter(|(op, _)| *op == 0x06)
            .map(|(_, at)| at)
            .collect();
        assert!(!chunks.is_empty(), "the test log is chunked");
        for (claim, at) in [
            (u64::MAX / 3, chunks[0]),
            (1 << 40, *chunks.last().unwrap()),
        ] {
            let mut bad = bytes.to_vec();
            // opcode, record length, start time, end time, then uncompressed_size
            let field = at + 1 + 8 + 8 + 8;
            bad[field..field + 8].copy_from_slice(&claim.to_le_bytes());
            let err = decode_log(&bad).expect_err("an impossible chunk size is refused");
            assert!(
                err.message.contains("damaged chunk: it claims"),
                "{}",
                err.message
            );
        }
        // A claim within the limit but beyond what the chunk holds: refused, not awaited.
        let field = chunks[0] + 1 + 8 + 8 + 8;
        let real = u64::from_le_bytes(bytes[field..field + 8].try_into().unwrap());
        let mut bad = bytes.to_vec();
        bad[field..field + 8].copy_from_slice(&(real + 4096).to_le_bytes());
        let err = decode_log(&bad).expect_err("a chunk shorter than it claims is refused");
        assert!(err.message.contains("damaged chunk"), "{}", err.message);
        assert!(record_length_limit(bytes.len()) >= 16 << 20);
        assert_eq!(record_length_limit(usize::MAX), 1 << 30);
    }

    /// A 3000-sample log, written once per test process.
    fn small_log_bytes() -> &'static [u8] {
        static BYTES: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
        BYTES.get_or_init(|| {
            let dir = std::env::temp_dir().join(format!("hwlog-fuzz-{}", std::process::id()));
            let path = dir.join("run.mcap");
            write_run(&path, 3000);
            let b = std::fs::read(&path).unwrap();
            std::fs::remove_dir_all(dir).ok();
            b
        })
    }
}
