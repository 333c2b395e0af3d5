//! `bench --live-stall-s S` (#15): does a stalled viewer delay the loop? The same paced APF
//! run on the twin, streamed live, twice side by side — with no viewer, and with a viewer
//! that subscribes to every channel and then reads nothing for S seconds — and the loop's
//! tick timing of both, beside the machine's floor (an empty loop paced the same way).

use std::net::TcpStream;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context as _, Result};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

use crate::watch::WatchArgs;
use twin::bench::{LiveBench, ViewerMessages};

/// Connect to the live server on `port` as a Foxglove viewer and subscribe to every channel.
fn subscribe_all(port: u16) -> Result<WebSocket<MaybeTlsStream<TcpStream>>> {
    let mut req = format!("ws://127.0.0.1:{port}").into_client_request()?;
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse()?);
    let (mut ws, _) = tungstenite::connect(req).context("stalled viewer: connect")?;
    if let MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(5)))?;
    }
    // The server advertises its channels (all made before it listened) right after its info.
    let channels = loop {
        if let Message::Text(t) = ws.read().context("stalled viewer: advertise")? {
            let v: serde_json::Value = serde_json::from_str(&t)?;
            if v["op"] == "advertise" {
                break v["channels"].as_array().cloned().unwrap_or_default();
            }
        }
    };
    let subs: Vec<serde_json::Value> = channels
        .iter()
        .enumerate()
        .map(|(i, c)| serde_json::json!({"id": i + 1, "channelId": c["id"]}))
        .collect();
    let sub = serde_json::json!({"op": "subscribe", "subscriptions": subs});
    ws.send(Message::text(sub.to_string()))?;
    Ok(ws)
}

/// Read nothing for `stall`, then drain until the server closes; the data messages it got.
fn stall_then_drain(mut ws: WebSocket<MaybeTlsStream<TcpStream>>, stall: Duration) -> u64 {
    std::thread::sleep(stall);
    let mut got = 0;
    while let Ok(m) = ws.read() {
        if m.is_binary() {
            got += 1;
        }
    }
    got
}

/// Run the two paced runs on `cfg`'s rig, the viewer stalled for `stall_s`.
pub fn bench(cfg: &twin::config::BeamConfig, stall_s: f64) -> Result<LiveBench> {
    let params = twin::model::tuned_params(cfg)?;
    let dir = std::env::temp_dir().join(format!("beamtwin-bench-live-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut spec = twin::runs::RunSpec {
        controller: twin::config::resolve("apf")?,
        excitation: twin::model::Excitation::parse("tap", &cfg.excitation)?,
        duration_s: stall_s + 2.0,
        shape_rate_hz: 50.0,
        log_path: None,
        model: Default::default(),
    };
    let args = WatchArgs {
        live: Some("127.0.0.1:0".into()),
        ..Default::default()
    };
    // The floor first: the same ticks and priority, nothing in them.
    let ticks = (spec.duration_s / cfg.twin.tick_s).round() as u64;
    let period = Duration::from_secs_f64(cfg.twin.tick_s);
    let idle = std::thread::scope(|s| {
        s.spawn(|| {
            hw::realtime::try_realtime(80);
            hw::realtime::idle_loop(period, ticks)
        })
        .join()
    })
    .map_err(|_| anyhow::anyhow!("the idle loop panicked"))?;
    let mut timings = Vec::new();
    let (mut received, mut published) = (0, 0);
    for with_viewer in [false, true] {
        spec.log_path = Some(dir.join(format!("live-{with_viewer}.mcap")));
        let (watchers, _) = args.start(
            cfg,
            crate::live::Feed::Run {
                shape: true,
                shadow: false,
            },
            spec.controller.as_ref(),
            "",
            0.0,
            Default::default(),
            None,
        )?;
        let mut watchers = watchers.context("live server")?;
        let live = watchers.live().context("live server")?;
        let viewer = match with_viewer {
            true => {
                let ws = subscribe_all(live.port)?;
                if !live.wait_for_viewer(Duration::from_secs(5)) {
                    anyhow::bail!("the stalled viewer did not subscribe");
                }
                let stall = Duration::from_secs_f64(stall_s);
                Some(std::thread::spawn(move || stall_then_drain(ws, stall)))
            }
            false => None,
        };
        // The watchers go to the run's log writer thread, as on `simulate --live`; what they
        // published is read back from there.
        let sent = Arc::new(AtomicU64::new(0));
        let counted = sent.clone();
        let watch = twin::runs::simulate::Watch {
            pace: Some(1.0),
            law_slot: None,
            on_tick: hw::writer::on_tick(move |m, rec| {
                watchers.tick(m, rec);
                let n = watchers.live().map_or(0, |l| l.published());
                counted.store(n, Ordering::Relaxed);
            }),
        };
        // As `simulate --live` runs it: the loop at real-time priority (on a thread of its own
        // here, so the next run's server threads start ordinary).
        let (params, spec) = (&params, &spec);
        let r = std::thread::scope(|s| {
            s.spawn(move || {
                hw::realtime::try_realtime(80);
                twin::runs::simulate::simulate_until(cfg, params, spec, None, Some(watch))
            })
            .join()
        })
        .map_err(|_| anyhow::anyhow!("the paced run panicked"))??;
        if with_viewer {
            published = sent.load(Ordering::Relaxed);
        }
        if let Some(v) = viewer {
            received = v.join().unwrap_or(0);
        }
        timings.push(r.paced.context("a paced run has its timing")?);
    }
    std::fs::remove_dir_all(&dir).ok();
    Ok(LiveBench {
        stall_s,
        idle_loop: twin::runs::simulate::PacedTiming {
            jitter: idle.jitter(),
            latency: idle.latency(),
            ticks,
            missed_ticks: idle.missed,
        },
        without_viewer: timings[0],
        with_stalled_viewer: timings[1],
        p99_jitter_ratio: timings[1].jitter.p99_us / timings[0].jitter.p99_us.max(1e-9),
        stalled_viewer: ViewerMessages {
            published,
            received,
        },
    })
}
