//! `beamtwin train`: operator training on the twin, with the console or headless.

use std::io::IsTerminal as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use twin::train::{debrief, run_headless_until, Scenario, Script, Session, SCENARIOS};

use crate::args::{create_parent, stop_flag, RigArg};

/// Operator training on the twin: a scenario in real time with a live console (or headless with a
/// script), faults, scoring, a recorded session and a debrief against the reference.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  beamtwin train --scenario stabilise_mode2\n  beamtwin train --scenario tune_apf --speed 0.25\n  beamtwin train --scenario my.toml --script demo.txt --headless --json\n  beamtwin train --list\n\nScript lines: T_S ACTION ARGS, e.g. `3.0 set dt_ms 28.8`; actions: tap [N_S], arm, disarm, estop, reset, controller NAME, set gain|dt_ms|q|k_r|sigma VALUE, report f1_hz|f2_hz VALUE, hint."
)]
pub struct Args {
    /// A shipped scenario (see --list) or a scenario TOML file.
    #[arg(long, default_value = "tune_apf")]
    scenario: String,
    /// Timed operator actions, one `T_S ACTION ARGS` per line (`#` comments).
    #[arg(long)]
    script: Option<PathBuf>,
    /// No console: run as fast as the machine allows, same scoring.
    #[arg(long)]
    headless: bool,
    /// Console pace: simulated seconds per wall second (0.25 = slow motion), 0.01–100.
    #[arg(long, default_value_t = 1.0, value_parser = crate::args::speed)]
    speed: f64,
    /// The session's MCAP log.
    #[arg(short, long, default_value = "out/train/session.mcap")]
    output: PathBuf,
    #[command(flatten)]
    rig: RigArg,
    /// Print the score card and the debrief as JSON.
    #[arg(long)]
    json: bool,
    /// Skip the debrief (which replays the reference solution headless).
    #[arg(long)]
    no_debrief: bool,
    /// List the shipped scenarios and exit.
    #[arg(long)]
    list: bool,
    /// Beam model: `rapier`, `linear` or `linear:K` (as `simulate --model`).
    #[arg(long, default_value = "rapier")]
    model: String,
    /// Stream the session live to Foxglove on HOST:PORT (default 127.0.0.1:8765), for an
    /// instructor watching the trainee: the run's channels and the session's own —
    /// /operator/action (what the trainee did), /scenario/event (taps, faults, hints), /score —
    /// as the log gets them (the trainee's changes are made on the console).
    #[arg(long, num_args = 0..=1, default_missing_value = "127.0.0.1:8765", conflicts_with = "headless")]
    live: Option<String>,
    /// Who may reach the live server (off loopback only with --live-remote; viewing only).
    #[command(flatten)]
    live_reach: crate::watch::LiveReachArgs,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    if a.list {
        for (name, text) in SCENARIOS {
            let sc = Scenario::from_toml_str(text)?;
            println!("{name:<18} {} — {}", sc.name, sc.objective.text);
        }
        return Ok(());
    }
    let sc =
        Scenario::load(&a.scenario).with_context(|| format!("loading scenario {}", a.scenario))?;
    let script = match &a.script {
        Some(p) => {
            Script::from_file(p).with_context(|| format!("loading script {}", p.display()))?
        }
        None => Script::default(),
    };
    let cfg = a.rig.load()?;
    let params = twin::model::tuned_params(&cfg)?;
    let model = twin::model::TwinModel::parse(&a.model)?;
    let scenario_file = std::path::Path::new(&a.scenario);
    crate::args::refuse_overwrite(
        &a.output,
        "-o",
        [scenario_file]
            .into_iter()
            .chain(a.script.as_deref())
            .chain(a.rig.beam.as_deref()),
    )?;
    create_parent(&a.output)?;
    let stop = stop_flag()?;
    let phase = crate::args::run_phase()?;
    let card = if a.headless {
        let card = run_headless_until(
            &cfg,
            &params,
            model,
            &sc,
            script,
            Some(&a.output),
            Some(&stop),
        )?;
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            drop(phase);
            anyhow::bail!(
                "stopped by a signal: actuator 0 V, session log {} finalised (scored as it stood)",
                a.output.display()
            );
        }
        card
    } else {
        if !std::io::stdout().is_terminal() {
            anyhow::bail!(
                "the console needs a terminal: run with --headless (and --script) instead"
            );
        }
        let mut session = Session::new(&cfg, &params, model, sc.clone(), script, Some(&a.output))?;
        if let Some(addr) = &a.live {
            // The session's ticks and its own messages (actions, events, score), as its log
            // gets them.
            let live = crate::live::Live::for_rig(
                addr,
                &cfg,
                crate::live::Feed::Training,
                0.0,
                None,
                &a.live_reach.access(None)?,
            )?;
            session.set_watch(Box::new(live));
        }
        // SIGTERM/SIGINT end the session like `q`: terminal restored, 0 V, log finalised.
        crate::console::run(session, a.speed, &stop)?
    };
    drop(phase);
    let debrief = if a.no_debrief {
        None
    } else {
        Some(debrief(&cfg, &params, model, &sc, card.clone())?)
    };
    let doc = serde_json::json!({
        "score_card": card,
        "debrief": debrief,
        "log": a.output.display().to_string(),
    });
    crate::args::print_json_or(a.json, &doc, || {
        let mut s = card.text();
        if let Some(d) = &debrief {
            s += "\n";
            s += &d.text();
        }
        s + &format!("session log: {}\n", a.output.display())
    })
}
