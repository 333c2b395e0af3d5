//! `beamtwin run`: the controller against a backend in real time.

use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::args::{positive_or_infinite, print_json_or, stop_flag, LinkKeyArg, RigArg};

/// The controller against a backend in real time: the same loop and log schema as `simulate`.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  beamtwin run --backend twin --controller vsc_saturated --duration 10 -o rig.mcap\n  beamtwin run --backend udp://127.0.0.1:47800 --controller vsc_saturated --excite tap --duration 10 -o rig.mcap\n  beamtwin run --backend comedi:///dev/comedi0 --controller apf --duration 30 -o rig.mcap"
)]
pub struct Args {
    /// twin | udp://HOST:PORT | comedi:///dev/comediN
    #[arg(long)]
    backend: String,
    /// Controller file, `none`, or a preset name.
    #[arg(long, default_value = "none")]
    controller: String,
    /// Excitation (in-process twin, or asked of the emulator).
    #[arg(long, default_value = "none")]
    excite: String,
    /// Run length (s).
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// MCAP log to write.
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    rig: RigArg,
    /// Network DAQ: the rig key and whether a keyless non-loopback link is allowed.
    #[command(flatten)]
    key: LinkKeyArg,
    /// D/A slew limit (V/s).
    #[arg(long, default_value_t = f64::INFINITY, value_parser = positive_or_infinite)]
    slew_v_per_s: f64,
    /// Network DAQ: periods a missing sample is held before inputs read 0 V.
    #[arg(long, default_value_t = 5)]
    hold_periods: u32,
    /// Network DAQ: periods of silence that end the run.
    #[arg(long, default_value_t = 250)]
    fail_after_periods: u32,
    #[command(flatten)]
    watch: crate::watch::WatchArgs,
    #[command(flatten)]
    shadow: crate::shadow::ShadowArgs,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let (controller, key) = (
        std::path::Path::new(&a.controller),
        a.key.key_file.as_deref(),
    );
    crate::args::refuse_overwrite(
        &a.output,
        "-o",
        a.rig
            .beam
            .as_deref()
            .into_iter()
            .chain([controller])
            .chain(key),
    )?;
    let cfg = a.rig.load()?;
    let spec = twin::runs::rig::RigRunSpec {
        backend: twin::runs::rig::BackendUrl::parse(&a.backend)?,
        backend_url: a.backend.clone(),
        controller: crate::args::resolve_controller(&a.controller, cfg.twin.tick_s)?,
        excitation: twin::model::Excitation::parse(&a.excite, &cfg.excitation)?,
        duration_s: a.duration,
        log_path: a.output.clone(),
        slew_v_per_s: a.slew_v_per_s,
        udp: hw::udp::UdpOptions {
            hold_periods: a.hold_periods,
            fail_after_periods: a.fail_after_periods,
            key: a.key.key()?,
            insecure: a.key.insecure,
            ..Default::default()
        },
    };
    let (stage, shadow) = a.shadow.start(&cfg)?.unzip();
    let params = twin::model::tuned_params(&cfg)?;
    let stop = stop_flag()?;
    let started = std::time::SystemTime::now();
    let (law, title) = (spec.controller.as_ref(), format!("run on {}", a.backend));
    // Only the in-process twin knows the beam's shape (a network DAQ or a card does not).
    let shape = matches!(spec.backend, twin::runs::rig::BackendUrl::Twin);
    let feed = crate::live::Feed::Run {
        shape,
        shadow: stage.is_some(),
    };
    let (watchers, console) = a.watch.start(
        &cfg,
        feed,
        law,
        &title,
        a.duration,
        stop.clone(),
        Some(&spec.udp.key),
    )?;
    // After the watchers' threads started, so they stay ordinary; the log writer the loop
    // starts runs one step below it.
    let rt = hw::realtime::try_realtime(80);
    if console.is_none() {
        eprintln!("run: {}", rt.note());
    }
    // The watchers go to the run's log writer thread, and end with it.
    let law_slot = watchers.as_ref().map(|w| w.law_slot());
    let on_tick = watchers.map(|mut w| hw::writer::on_tick(move |m, rec| w.tick(m, rec)));
    let watch = (on_tick.is_some() || stage.is_some()).then(|| twin::runs::rig::TickWatch {
        law_slot,
        on_tick,
        stage,
    });
    let phase = crate::args::run_phase()?;
    let r = twin::runs::rig::run_rig(&cfg, &params, &spec, stop, rt, watch);
    drop(phase);
    let r = r.with_context(|| {
        // Say "finalised" only of a log this run wrote (#16 item 9: a dead port or a refused
        // session made none).
        let written = std::fs::metadata(&a.output)
            .and_then(|m| m.modified())
            .is_ok_and(|t| t >= started);
        if written {
            format!(
                "run on {} (log {} finalised)",
                a.backend,
                a.output.display()
            )
        } else {
            format!("run on {} (no log written)", a.backend)
        }
    });
    // The run is over (or failed): the console gives the terminal back before anything prints.
    if let Some(e) = console.and_then(|c| c.close()) {
        eprintln!("run: the console's terminal went away ({e}); the run ended, log finalised");
    }
    let r = r?;
    let report = shadow.as_ref().map(crate::shadow::ShadowRun::finish);
    let json = crate::shadow::json_with(&r, report.as_ref())?;
    print_json_or(a.json, &json, || {
        let mut s = twin::text::table(std::slice::from_ref(&r.summary));
        if let Some(rep) = &report {
            s += &crate::shadow::text(rep);
        }
        s += &format!(
            "ticks {}  jitter p50/p99/max {:.0}/{:.0}/{:.0} us  latency p50/p99 {:.0}/{:.0} us  missed {}  clamped {}\n",
            r.ticks, r.jitter.p50_us, r.jitter.p99_us, r.jitter.max_us,
            r.latency.p50_us, r.latency.p99_us, r.missed_ticks, r.clamped
        );
        if let Some(l) = &r.link {
            s += &format!("link: {}\n", serde_json::to_string(l).unwrap_or_default());
        }
        if r.stopped_by_signal {
            s += "stopped early (a signal, or q on the console): actuator 0 V, log finalised\n";
        }
        s + &format!("log: {}\n", a.output.display())
    })
}
