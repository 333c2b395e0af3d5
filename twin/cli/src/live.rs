//! The live view (#15): a Foxglove WebSocket server — Foxglove's own SDK, so the
//! Foxglove app connects as it is — streaming a run's tick messages on the log's channels with
//! the log's JSON schemas (`/daq/sample`, `/daq/command`, `/controller/state`, `/twin/shape`,
//! `/loop/timing`), and the beam as a 3D scene (`/twin/scene`, `foxglove.SceneUpdate`: the
//! segments with the deflection magnified, the actuator patches coloured by voltage, the
//! accelerometer), and a training session's own channels (`/operator/action`, `/scenario/event`,
//! `/score`) as its log gets them ([`hw::writer::Watch`]). A slow viewer never delays a tick:
//! the SDK queues per client and drops.

use std::collections::{HashMap, HashSet};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result};
use foxglove::messages::{
    Color, CubePrimitive, Pose as FgPose, Quaternion, SceneEntity, SceneUpdate, Vector3,
};
use foxglove::websocket::{
    AnyClient, ChannelView, Client, GetParametersResponder, Parameter, ParameterHandler,
    ParameterValue, ServerListener, SetParametersResponder,
};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use hw::log::{
    schema_of, ControllerState, DaqCommand, DaqSample, Encoded, LoopTiming, Message, Recorder,
    TickMessages, TwinShape,
};
use twin::train::{OperatorAction, ScenarioEvent, ScoreState};

use crate::control::{Control, Source, Value};

/// Where the actuator patches lie and how far the drive goes (the scene's colours).
#[derive(Debug, Clone, Copy)]
pub struct SceneSpec {
    /// Actuator patch ends (m from the clamp).
    pub actuator_x_m: [f64; 2],
    /// Accelerometer position (m).
    pub accelerometer_x_m: f64,
    /// Beam width and thickness (m).
    pub width_m: f64,
    /// Beam thickness (m).
    pub thickness_m: f64,
    /// Actuator voltage at full colour (V).
    pub full_scale_v: f64,
    /// Deflection magnification in the scene.
    pub magnification: f64,
}

/// What a live server streams, beside every run's channels (`/daq/sample`, `/daq/command`,
/// `/controller/state`, and the beam, `/twin/shape` and `/twin/scene`, where the backend knows
/// it): each advertises exactly what it sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feed {
    /// `simulate`, `run`: the loop's timing and the operator's actions; the beam when the
    /// backend has its shape (the twin; a network DAQ or a card does not); shadow mode's
    /// `/shadow/state`, `/shadow/residual` and `/shadow/alarm` with `--shadow`.
    Run {
        /// The backend reports the beam's shape.
        shape: bool,
        /// Shadow mode runs (its stage adds `/shadow/*` to each tick).
        shadow: bool,
    },
    /// `serve`: the emulator's own timing.
    Emulator,
    /// `train`: the session's own channels (`/operator/action`, `/scenario/event`, `/score`).
    Training,
}

/// Who may reach the live port and who may steer through it (#24) — the rule the UDP link has
/// (`hw::udp::resolve_link_addr`): on loopback anything goes; off loopback the server listens
/// only with the explicit `--live-remote`, streams to anyone who can reach it (said on the
/// terminal), and takes a change only from a viewer that first presented the live token of a
/// rig key (the string parameter `token`, [`hw::protocol::Key::live_token`]).
#[derive(Clone, Debug, Default)]
pub struct Access {
    /// `--live-remote`: listening on an address other than loopback is allowed.
    pub remote: bool,
    /// The key whose live token a viewer off loopback must present before it may steer
    /// (`--live-key-file`, or `run`'s `--key-file`).
    pub key: Option<hw::protocol::Key>,
}

/// The name of the parameter a viewer off loopback sets to the live token.
pub const TOKEN_PARAMETER: &str = "token";

/// How long a viewer's channel subscriptions stay unchanged before a run that waits for it
/// (`--live-wait-s`) starts: a viewer subscribes panel by panel, a moment apart.
pub const SETTLE: Duration = Duration::from_millis(500);

/// How long a stopping server gives its viewers' queues to drain before it closes them (the
/// SDK drops what is still queued when it stops).
const DRAIN: Duration = Duration::from_millis(500);

/// Messages queued per viewer before the SDK drops its oldest: about 3 s of a run's channels
/// (2 500 messages a second), so a viewer that falls behind for a moment loses nothing.
const BACKLOG: usize = 8192;

/// When a viewer last subscribed to a channel (the wait for a viewer watches it).
#[derive(Default)]
struct Subscriptions {
    last: Mutex<Option<Instant>>,
}

impl ServerListener for Subscriptions {
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        if let Ok(mut last) = self.last.lock() {
            *last = Some(Instant::now());
        }
    }
}

impl Subscriptions {
    fn last(&self) -> Option<Instant> {
        self.last.lock().ok().and_then(|l| *l)
    }
}

/// The operator's [`Control`] as WebSocket parameters (source `live`), behind the token gate
/// when the server listens off loopback.
struct Steering {
    control: Arc<Control>,
    /// Off loopback: the key whose token a viewer presents, and the viewers that did.
    gate: Option<(hw::protocol::Key, Mutex<HashSet<u32>>)>,
}

impl ParameterHandler for Steering {
    fn get(
        &self,
        _client: AnyClient,
        names: Vec<String>,
        _request_id: Option<String>,
        responder: GetParametersResponder,
    ) {
        responder.respond(self.parameters(&names));
    }

    fn set(
        &self,
        client: AnyClient,
        params: Vec<Parameter>,
        _request_id: Option<String>,
        responder: SetParametersResponder,
    ) {
        let names: Vec<String> = params.iter().map(|p| p.name.clone()).collect();
        for p in &params {
            let value = match &p.value {
                Some(ParameterValue::Float64(v)) => Value::Number(*v),
                Some(ParameterValue::Integer(i)) => Value::Number(*i as f64),
                Some(ParameterValue::Bool(b)) => Value::Bool(*b),
                Some(ParameterValue::String(s)) => Value::Other(s.clone()),
                other => Value::Other(format!("{other:?}")),
            };
            let id: u32 = client.id().into();
            if let Some((key, allowed)) = &self.gate {
                // `Token`, ` token `: a token attempt too (never recorded as a value).
                if p.name.trim().eq_ignore_ascii_case(TOKEN_PARAMETER) {
                    let ok = p.name == TOKEN_PARAMETER
                        && matches!(&value, Value::Other(t) if key.is_live_token(t));
                    if let Ok(mut a) = allowed.lock() {
                        // A wrong token revokes what a right one gave.
                        if ok {
                            a.insert(id);
                        } else {
                            a.remove(&id);
                        }
                    }
                    // The token itself is never on record.
                    self.control.note(
                        &format!("present {TOKEN_PARAMETER}"),
                        Source::Live,
                        if ok {
                            Ok(format!("viewer {id} may steer"))
                        } else {
                            Err(format!("viewer {id}: wrong token"))
                        },
                    );
                    continue;
                }
                if !allowed.lock().is_ok_and(|a| a.contains(&id)) {
                    // Its value is not on record (a stream-only watcher sees the record, and
                    // a mistyped parameter could hold the token).
                    self.control.note(
                        &format!("set {}", hw::text::printable(&p.name, 64)),
                        Source::Live,
                        Err(format!(
                            "viewer {id} has not presented the live token (set the string parameter `{TOKEN_PARAMETER}` first)"
                        )),
                    );
                    continue;
                }
            }
            // Accepted or refused, the change is on record (`Control::set`).
            let _ = self.control.set(&p.name, value, Source::Live);
        }
        responder.respond(self.parameters(&names));
    }
}

impl Steering {
    /// The parameters asked for (all when `names` is empty); the token is never shown.
    fn parameters(&self, names: &[String]) -> Vec<Parameter> {
        let mut all: Vec<Parameter> = self
            .control
            .values()
            .into_iter()
            .map(|(n, v)| match v {
                Value::Number(x) => Parameter::float64(n, x),
                Value::Bool(b) => Parameter::bool(n, b),
                Value::Other(s) => Parameter::string(n, s),
            })
            .collect();
        if self.gate.is_some() {
            all.push(Parameter::string(TOKEN_PARAMETER, ""));
        }
        if !names.is_empty() {
            all.retain(|p| names.contains(&p.name));
        }
        all
    }
}

/// Where the live server may listen: `addr` resolved once (the server binds exactly this),
/// refused off loopback without `--live-remote`, and off loopback with control without a key.
fn resolve_live_addr(addr: &str, access: &Access, steering: bool) -> Result<(SocketAddr, bool)> {
    let (addrs, loopback) = hw::udp::resolve_addr(addr)
        .map_err(|e| anyhow::anyhow!("invalid --live `{addr}` (expected HOST:PORT): {e}"))?;
    let Some(first) = addrs.first().copied() else {
        anyhow::bail!("invalid --live `{addr}`: the host resolves to no address");
    };
    if !loopback && !access.remote {
        anyhow::bail!(
            "--live {addr} is not a loopback address: anyone who can reach it could watch the run{}. \
             Pass --live-remote to listen there, or keep 127.0.0.1 and reach it over `ssh -L 8765:127.0.0.1:8765 HOST`",
            if steering { " and, with --live-control, steer the amplifier" } else { "" }
        );
    }
    if !loopback && steering && access.key.is_none() {
        anyhow::bail!(
            "--live-control on {addr} (not loopback) needs a key whose live token viewers present: \
             --live-key-file rig.key (on `run` the link's --key-file serves); `beamtwin keygen --live-token rig.key` prints the token"
        );
    }
    Ok((first, loopback))
}

/// A running live server.
pub struct Live {
    server: Option<foxglove::WebSocketServerHandle>,
    ctx: Arc<Context>,
    channels: HashMap<&'static str, Arc<RawChannel>>,
    /// `/twin/scene`, where the feed has the beam.
    scene: Option<foxglove::Channel<SceneUpdate>>,
    /// The law's parameters, when the run has them: pushed to subscribed viewers on a change.
    steering: Option<Arc<Steering>>,
    subscriptions: Arc<Subscriptions>,
    spec: SceneSpec,
    published: u64,
    host: String,
    /// The port it listens on.
    pub port: u16,
}

fn nanos(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e9).round() as u64
}

impl Live {
    /// Listen on `addr` (`HOST:PORT`; port 0 picks one) as `access` allows, for `feed`, with
    /// the law's parameters when `control` is given.
    pub fn start(
        addr: &str,
        spec: SceneSpec,
        feed: Feed,
        control: Option<Arc<Control>>,
        access: &Access,
    ) -> Result<Live> {
        let (shown_host, _) = addr
            .rsplit_once(':')
            .with_context(|| format!("invalid --live `{addr}`: expected HOST:PORT"))?;
        let steers = control.as_ref().is_some_and(|c| c.live_enabled());
        let (bind, loopback) = resolve_live_addr(addr, access, steers)?;
        let ctx = Context::new();
        let subscriptions = Arc::new(Subscriptions::default());
        let mut server = WebSocketServer::new()
            .name("beamtwin")
            .bind(bind.ip().to_string(), bind.port())
            .message_backlog_size(BACKLOG)
            .listener(subscriptions.clone())
            .context(&ctx);
        let steering = control.as_ref().map(|c| {
            let gate = match (loopback, &access.key) {
                (false, Some(k)) => Some((k.clone(), Mutex::new(HashSet::new()))),
                _ => None,
            };
            Arc::new(Steering {
                control: c.clone(),
                gate,
            })
        });
        if let Some(st) = &steering {
            server = server.parameter_handler(st.clone());
        }
        let server = server
            .start_blocking()
            .with_context(|| format!("--live {addr}: cannot start the server"))?;
        if !loopback {
            eprintln!(
                "live: {addr} is reachable from the network: anyone who can reach it can watch this run; {}",
                match (steers, &access.key) {
                    (true, Some(_)) => "only viewers that present the key's live token (parameter `token`) can steer it",
                    _ => "nobody can steer it from there",
                }
            );
        }
        let port = server.port();
        let shape = !matches!(feed, Feed::Run { shape: false, .. });
        let scene = shape.then(|| {
            ChannelBuilder::new("/twin/scene")
                .context(&ctx)
                .build::<SceneUpdate>()
        });
        let mut live = Live {
            server: Some(server),
            ctx,
            channels: HashMap::new(),
            scene,
            steering,
            subscriptions,
            spec,
            published: 0,
            host: shown_host.to_string(),
            port,
        };
        // Advertised at once, so a viewer can subscribe before the first tick.
        live.advertise::<DaqSample>()?;
        live.advertise::<DaqCommand>()?;
        live.advertise::<ControllerState>()?;
        if shape {
            live.advertise::<TwinShape>()?;
        }
        match feed {
            Feed::Run { shadow, .. } => {
                live.advertise::<LoopTiming>()?;
                live.advertise::<OperatorAction>()?;
                if shadow {
                    live.advertise::<twin::shadow::ShadowState>()?;
                    live.advertise::<twin::shadow::ShadowResidual>()?;
                    live.advertise::<twin::shadow::ShadowAlarm>()?;
                    live.advertise::<twin::shadow::ShadowModes>()?;
                }
            }
            Feed::Emulator => live.advertise::<LoopTiming>()?,
            Feed::Training => {
                live.advertise::<OperatorAction>()?;
                live.advertise::<ScenarioEvent>()?;
                live.advertise::<ScoreState>()?;
            }
        }
        Ok(live)
    }

    /// Advertise `M`'s channel now (before its first message), so a viewer can subscribe to it
    /// from the start.
    pub fn advertise<M: Message>(&mut self) -> Result<()> {
        self.channel(M::TOPIC, M::SCHEMA, schema_of::<M>).map(drop)
    }

    /// The channel on `topic` (JSON, with the log's schema), advertised with its first use.
    fn channel(
        &mut self,
        topic: &'static str,
        schema_name: &'static str,
        schema: impl FnOnce() -> String,
    ) -> Result<Arc<RawChannel>> {
        if let Some(c) = self.channels.get(topic) {
            return Ok(c.clone());
        }
        let c = ChannelBuilder::new(topic)
            .message_encoding("json")
            .schema(Schema::new(
                schema_name,
                "jsonschema",
                schema().into_bytes(),
            ))
            .context(&self.ctx)
            .build_raw()
            .with_context(|| format!("live channel {topic}"))?;
        self.channels.insert(topic, c.clone());
        Ok(c)
    }

    /// Stream `m` on its channel; encoded only when some viewer is subscribed to it.
    fn publish<M: Message>(&mut self, m: &M) {
        let Ok(c) = self.channel(M::TOPIC, M::SCHEMA, schema_of::<M>) else {
            return;
        };
        if c.has_sinks() {
            if let Ok(e) = Encoded::of(m) {
                self.send(&c, &e);
            }
        }
    }

    /// Stream a message encoded as the log has it (a training session's event, say) on its
    /// channel.
    pub fn encoded(&mut self, e: &Encoded) {
        let Ok(c) = self.channel(e.topic(), e.schema_name(), || e.schema()) else {
            return;
        };
        if c.has_sinks() {
            self.send(&c, e);
        }
    }

    fn send(&mut self, c: &RawChannel, e: &Encoded) {
        self.published += 1;
        c.log_with_meta(
            e.data(),
            PartialMetadata {
                log_time: Some(nanos(e.t_s())),
            },
        );
    }

    /// Stream one tick's messages, the operator's `actions` since the last tick, and the
    /// scene when the tick carries a shape.
    pub fn tick(&mut self, m: &TickMessages, actions: &[OperatorAction]) {
        for a in actions {
            self.publish(a);
        }
        // Every viewer subscribed to a parameter hears its new value, whoever changed it (a
        // viewer, another viewer, the console).
        if actions.iter().any(|a| a.accepted) {
            if let (Some(server), Some(st)) = (&self.server, &self.steering) {
                server.publish_parameter_values(st.parameters(&[]));
            }
        }
        self.publish(&m.sample);
        self.publish(&m.command);
        self.publish(&m.state);
        // What a writer-thread stage added to the tick (shadow mode's `/shadow/*`).
        for e in &m.extra {
            self.encoded(e);
        }
        if let Some(t) = &m.timing {
            self.publish(t);
        }
        if let Some(s) = &m.shape {
            self.publish(s);
            if let Some(channel) = self.scene.as_ref().filter(|c| c.has_sinks()) {
                self.published += 1;
                channel.log_with_meta(
                    &scene(s, &self.spec),
                    PartialMetadata {
                        log_time: Some(nanos(s.t_s)),
                    },
                );
            }
        }
    }

    /// Messages published while some viewer was subscribed to their channel.
    pub fn published(&self) -> u64 {
        self.published
    }

    /// The live view of a run on `cfg`'s rig at `addr` for `feed`: the address printed, and a
    /// wait of up to `wait_s` for a viewer (0: none; [`Live::wait_for_viewer`]) — what every
    /// `--live` shares.
    pub fn for_rig(
        addr: &str,
        cfg: &twin::config::BeamConfig,
        feed: Feed,
        wait_s: f64,
        control: Option<Arc<Control>>,
        access: &Access,
    ) -> Result<Live> {
        let live = Live::start(
            addr,
            SceneSpec {
                actuator_x_m: [cfg.actuator.x1_m, cfg.actuator.x2_m],
                accelerometer_x_m: cfg.accelerometer.position_m,
                width_m: cfg.beam.width_m,
                thickness_m: cfg.beam.thickness_m,
                full_scale_v: cfg.signal_chain.dac.range_v * cfg.signal_chain.amplifier.gain,
                magnification: 20.0,
            },
            feed,
            control,
            access,
        )?;
        eprintln!("live: {} (Foxglove: Open connection)", live.url());
        if wait_s > 0.0 && !live.wait_for_viewer(Duration::from_secs_f64(wait_s)) {
            eprintln!("live: no viewer after {wait_s} s; running anyway");
        }
        Ok(live)
    }

    /// Where a viewer connects (`ws://HOST:PORT`, the port it got).
    pub fn url(&self) -> String {
        format!("ws://{}:{}", self.host, self.port)
    }

    /// Wait until a viewer's channel subscriptions settle — its first subscription to any
    /// channel, then [`SETTLE`] without a new one — at most `timeout`; whether a viewer
    /// subscribed at all.
    pub fn wait_for_viewer(&self, timeout: Duration) -> bool {
        let t0 = Instant::now();
        loop {
            let last = self.subscriptions.last();
            if last.is_some_and(|t| t.elapsed() >= SETTLE) || t0.elapsed() >= timeout {
                return last.is_some();
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// A training session's live view: what its log gets ([`Live::tick`] for the ticks, with no
/// actions of the run's own: the session's actions come as messages, [`Live::encoded`]).
impl hw::writer::Watch for Live {
    fn tick(&mut self, m: &TickMessages, _rec: Option<&mut Recorder>) {
        Live::tick(self, m, &[]);
    }

    fn message(&mut self, m: &Encoded) {
        self.encoded(m);
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        if let Some(s) = self.server.take() {
            // What the viewers have queued reaches them before the close frame.
            if s.client_count() > 0 {
                std::thread::sleep(DRAIN);
            }
            s.stop().wait_blocking();
        }
    }
}

/// The beam as a scene: one box per segment (deflection × magnification), the actuator's
/// segments red/blue by the sign of the voltage, the accelerometer a dark box.
fn scene(s: &TwinShape, spec: &SceneSpec) -> SceneUpdate {
    let k = spec.magnification;
    let drive = (s.actuator_v / spec.full_scale_v.max(1e-9)).clamp(-1.0, 1.0);
    let mut cubes: Vec<CubePrimitive> = s
        .poses
        .iter()
        .map(|p| {
            let on_patch = p.x_m >= spec.actuator_x_m[0] && p.x_m <= spec.actuator_x_m[1];
            let color = if on_patch {
                let a = drive.abs();
                if drive >= 0.0 {
                    Color {
                        r: 0.6 + 0.4 * a,
                        g: 0.6 - 0.5 * a,
                        b: 0.6 - 0.5 * a,
                        a: 1.0,
                    }
                } else {
                    Color {
                        r: 0.6 - 0.5 * a,
                        g: 0.6 - 0.5 * a,
                        b: 0.6 + 0.4 * a,
                        a: 1.0,
                    }
                }
            } else {
                Color {
                    r: 0.75,
                    g: 0.75,
                    b: 0.7,
                    a: 1.0,
                }
            };
            // Rotation about −y by the (magnified) segment angle, as in the twin's frame.
            let half = -0.5 * (p.angle_rad * k).atan();
            CubePrimitive {
                pose: Some(FgPose {
                    position: Some(Vector3 {
                        x: p.x_m,
                        y: 0.0,
                        z: p.z_m * k,
                    }),
                    orientation: Some(Quaternion {
                        x: 0.0,
                        y: half.sin(),
                        z: 0.0,
                        w: half.cos(),
                    }),
                }),
                size: Some(Vector3 {
                    x: s.segment_length_m,
                    y: spec.width_m,
                    z: spec.thickness_m.max(0.002),
                }),
                color: Some(color),
            }
        })
        .collect();
    if let Some(p) = s.poses.iter().min_by(|a, b| {
        (a.x_m - spec.accelerometer_x_m)
            .abs()
            .total_cmp(&(b.x_m - spec.accelerometer_x_m).abs())
    }) {
        cubes.push(CubePrimitive {
            pose: Some(FgPose {
                position: Some(Vector3 {
                    x: spec.accelerometer_x_m,
                    y: 0.0,
                    z: p.z_m * k + 0.012,
                }),
                orientation: Some(Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                }),
            }),
            size: Some(Vector3 {
                x: 0.02,
                y: 0.02,
                z: 0.02,
            }),
            color: Some(Color {
                r: 0.15,
                g: 0.15,
                b: 0.15,
                a: 1.0,
            }),
        });
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            frame_id: "beam".into(),
            id: "beam".into(),
            frame_locked: true,
            cubes,
            metadata: vec![foxglove::messages::KeyValuePair {
                key: "magnification".into(),
                value: format!("{k}"),
            }],
            ..Default::default()
        }],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped layout (`assets/foxglove/beamtwin_live.json`) names only what a live server
    /// advertises: every plotted `/topic.field` is a channel with that field in its JSON
    /// schema, the 3D panel's and the message panel's topics are channels, and every panel the
    /// layout tree places is configured (and the other way round).
    #[test]
    fn the_shipped_foxglove_layout_plots_only_advertised_channels_and_fields() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../assets/foxglove/beamtwin_live.json"
        );
        let layout: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).expect("layout")).expect("JSON");
        let cfg = twin::config::BeamConfig::qiu2009();
        let live = Live::for_rig(
            "127.0.0.1:0",
            &cfg,
            Feed::Run {
                shape: true,
                shadow: true,
            },
            0.0,
            None,
            &Access::default(),
        )
        .expect("server");
        let field_of = |topic: &str, field: &str| -> bool {
            let c = live.ctx.get_channel_by_topic(topic).expect(topic);
            let schema: serde_json::Value =
                serde_json::from_slice(&c.schema().expect("schema").data).expect("schema JSON");
            schema["properties"].get(field).is_some()
        };
        let configs = layout["configById"].as_object().expect("configById");
        let mut plotted = 0;
        for (id, c) in configs {
            if id.starts_with("Plot!") {
                for p in c["paths"].as_array().expect("paths") {
                    let v = p["value"].as_str().expect("path");
                    let (topic, field) = v.split_once('.').expect("topic.field");
                    assert!(field_of(topic, field), "{id}: {v}");
                    plotted += 1;
                }
            }
        }
        assert!(
            plotted >= 5,
            "accel, PZT, actuator and D/A, the law's internals"
        );
        for t in configs["3D!beam"]["topics"]
            .as_object()
            .expect("3D topics")
            .keys()
        {
            assert!(live.ctx.get_channel_by_topic(t).is_some(), "3D: {t}");
        }
        let raw = configs["RawMessages!actions"]["topicPath"]
            .as_str()
            .expect("topic");
        assert!(live.ctx.get_channel_by_topic(raw).is_some(), "{raw}");
        fn leaves(n: &serde_json::Value, out: &mut Vec<String>) {
            match n {
                serde_json::Value::String(s) => out.push(s.clone()),
                _ => {
                    leaves(&n["first"], out);
                    leaves(&n["second"], out);
                }
            }
        }
        let mut placed = Vec::new();
        leaves(&layout["layout"], &mut placed);
        placed.sort();
        let mut configured: Vec<String> = configs.keys().cloned().collect();
        configured.sort();
        assert_eq!(placed, configured);
        assert!(configs.keys().any(|k| k.starts_with("Parameters!")));
    }
}
