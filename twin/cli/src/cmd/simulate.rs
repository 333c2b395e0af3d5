//! `beamtwin simulate`: one closed-loop run on the twin, logged.

use std::path::PathBuf;

use anyhow::Result;

use crate::args::{non_negative, print_json_or, RigArg};

/// One closed-loop run on the twin, logged to MCAP, with a summary.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  beamtwin simulate --controller assets/controllers/vsc_saturated.toml --excite tap --duration 10 -o run.mcap\n  beamtwin simulate --controller none --excite sine:16.41 --duration 8 -o sine.mcap --json\n  beamtwin simulate --model linear --controller apf --excite tap:0.004 --duration 10 -o lin.mcap\n\n--controller takes a file, `none`, or a shipped preset name (apf, apf_no_delay,\nvsc_switching, vsc_saturated, apf_vsc, ppf).\n--excite: tap[:N_S] | release[:M] | sine:HZ[:V] | chirp[:F0:F1[:V]] | random[:V_RMS] | none"
)]
pub struct Args {
    #[command(flatten)]
    rig: RigArg,
    /// Controller file, `none`, or a preset name.
    #[arg(long, default_value = "none")]
    controller: String,
    /// Excitation.
    #[arg(long, default_value = "tap")]
    excite: String,
    /// Run length (s).
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// MCAP log to write.
    #[arg(short, long)]
    output: PathBuf,
    /// Override the sensor-noise seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Rate of the /twin/shape channel (Hz; 0 = none).
    #[arg(long, default_value_t = 50.0, value_parser = non_negative)]
    shape_rate_hz: f64,
    /// Beam model: `rapier` (the multibody chain), `linear` (its substep map linearised at
    /// rest: exact for small motion, ~100× faster) or `linear:K` (the K lowest modes only).
    #[arg(long, default_value = "rapier")]
    model: String,
    #[command(flatten)]
    watch: crate::watch::WatchArgs,
    #[command(flatten)]
    shadow: crate::shadow::ShadowArgs,
    /// Faults the twin plays on a schedule (comma-separated): stiffness=-2%@30s,
    /// tip_mass=+10%@30s (both need --model linear), sensor_gain=accel:0.8@20s, stuck=pzt@20s,
    /// amp_gain=0.5@20s.
    #[arg(long)]
    fault: Option<String>,
    /// With --live or --console: pace the run at this many times real time (0.25: slow motion,
    /// 4: fast forward; default 1; 0.01–100).
    #[arg(long, value_parser = crate::args::speed)]
    speed: Option<f64>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    // First, so a signal at any point ends the run cleanly (and its log finalised).
    let stop = crate::args::stop_flag()?;
    let controller = std::path::Path::new(&a.controller);
    crate::args::refuse_overwrite(
        &a.output,
        "-o",
        a.rig.beam.as_deref().into_iter().chain([controller]),
    )?;
    if a.speed.is_some() && !a.watch.any() {
        anyhow::bail!("--speed paces a watched run: give --live or --console with it");
    }
    let mut cfg = a.rig.load()?;
    if let Some(s) = a.seed {
        cfg.signal_chain.seed = s;
    }
    let spec = twin::runs::RunSpec {
        controller: crate::args::resolve_controller(&a.controller, cfg.twin.tick_s)?,
        excitation: twin::model::Excitation::parse(&a.excite, &cfg.excitation)?,
        duration_s: a.duration,
        shape_rate_hz: a.shape_rate_hz,
        log_path: Some(a.output.clone()),
        model: twin::model::TwinModel::parse(&a.model)?,
    };
    let faults = match &a.fault {
        Some(f) => twin::model::faults::parse_faults(f, "fault")?,
        None => Vec::new(),
    };
    let (stage, shadow) = a.shadow.start(&cfg)?.unzip();
    let params = twin::model::tuned_params(&cfg)?;
    let title = format!("simulate on the twin ({})", a.model);
    let law = spec.controller.as_ref();
    let feed = crate::live::Feed::Run {
        shape: true,
        shadow: stage.is_some(),
    };
    let (watchers, console) =
        a.watch
            .start(&cfg, feed, law, &title, a.duration, stop.clone(), None)?;
    if a.watch.any() {
        // Paced: the loop asks for real-time priority and locked memory, as `run` does (after
        // the watchers' threads started, so they stay ordinary; its log writer runs just
        // below it).
        let rt = hw::realtime::try_realtime(80);
        if console.is_none() {
            eprintln!("simulate: {}", rt.note());
        }
    }
    // The watchers go to the run's log writer thread, and end with it.
    let watch = watchers.map(|mut w| twin::runs::simulate::Watch {
        pace: Some(a.speed.unwrap_or(1.0)),
        law_slot: Some(w.law_slot()),
        on_tick: hw::writer::on_tick(move |m, rec| w.tick(m, rec)),
    });
    let phase = crate::args::run_phase()?;
    let extras = twin::runs::simulate::RunExtras { faults, stage };
    let r = twin::runs::simulate::simulate_with(&cfg, &params, &spec, Some(stop), watch, extras)?;
    drop(phase);
    let lost = console.and_then(|c| c.close());
    if let Some(e) = lost {
        eprintln!("simulate: the console's terminal went away ({e}); the run ended, log finalised");
    }
    for w in &r.warnings {
        eprintln!("simulate: warning: {w}");
    }
    if r.stopped_by_signal {
        eprintln!(
            "simulate: stopped early (a signal, or q on the console) after {:.3} s: log {} finalised",
            r.summary.duration_s,
            a.output.display()
        );
    }
    for f in &r.faults_started {
        eprintln!("simulate: fault started: {f}");
    }
    let report = shadow.as_ref().map(crate::shadow::ShadowRun::finish);
    let json = crate::shadow::json_with(&r.summary, report.as_ref())?;
    print_json_or(a.json, &json, || {
        let mut s = twin::text::table(std::slice::from_ref(&r.summary));
        if let Some(rep) = &report {
            s += &crate::shadow::text(rep);
        }
        if let Some(p) = &r.paced {
            s += &format!(
                "paced: ticks {}  jitter p50/p99/max {:.0}/{:.0}/{:.0} us  missed {}\n",
                p.ticks, p.jitter.p50_us, p.jitter.p99_us, p.jitter.max_us, p.missed_ticks
            );
        }
        s + &format!("log: {}\n", a.output.display())
    })
}
