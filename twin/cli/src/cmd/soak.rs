//! `beamtwin soak`: `serve` and `run` against each other for a long time through a hostile
//! network, beside a hostile second sender; every drop accounted for.

use std::path::PathBuf;

use anyhow::Result;

use crate::args::{positive, print_json_or, stop_flag, RigArg};

/// Soak test of the network-DAQ link: the emulator and an APF run on a random excitation, with
/// faults on the samples (emulator) and on the commands (a relay that also replays captures),
/// and a second sender sending garbage, captured frames, forged STOPs and HELLOs. Exits 1
/// unless every drop the device counted matches what was injected and the second sender
/// changed nothing.
#[derive(clap::Args)]
#[command(after_help = "Example:\n  beamtwin soak --duration-s 600 --json")]
pub struct Args {
    #[command(flatten)]
    rig: RigArg,
    /// Length of the run (s).
    #[arg(long, default_value_t = 600.0, value_parser = positive)]
    duration_s: f64,
    /// Faults the emulator injects into the samples.
    #[arg(
        long,
        default_value = "loss=0.01,reorder=0.01,duplicate=0.01,corrupt=0.01,garbage=0.01,seed=1"
    )]
    sample_faults: String,
    /// Faults the relay injects into the commands.
    #[arg(
        long,
        default_value = "loss=0.01,corrupt=0.01,reorder=0.01,duplicate=0.01,replay=0.01,seed=2"
    )]
    command_faults: String,
    /// Datagrams per second from the second sender.
    #[arg(long, default_value_t = 20.0, value_parser = positive)]
    attacker_rate_hz: f64,
    /// Keep the run's log here (default: a temporary file, removed).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let cfg = a.rig.load()?;
    let params = twin::model::tuned_params(&cfg)?;
    let temp = a.output.is_none();
    let log_path = a.output.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("beamtwin-soak-{}.mcap", std::process::id()))
    });
    let opts = twin::runs::soak::SoakOptions {
        duration_s: a.duration_s,
        sample_faults: twin::runs::serve::Inject::parse(&a.sample_faults)?,
        command_faults: twin::runs::soak::RelayFaults::parse(&a.command_faults)?,
        attacker_rate_hz: a.attacker_rate_hz,
        key: hw::protocol::Key::generate()?,
        log_path: log_path.clone(),
    };
    let rt = hw::realtime::try_realtime(80);
    eprintln!("soak: {}", rt.note());
    let phase = crate::args::run_phase()?;
    let r = twin::runs::soak::soak(&cfg, &params, &opts, stop_flag()?, rt, |m| {
        eprintln!("soak: {m}")
    });
    drop(phase);
    if temp {
        std::fs::remove_file(&log_path).ok();
    }
    let r = r?;
    print_json_or(a.json, &r, || {
        let mut s = format!(
            "ticks {}  missed {}  jitter p99 {:.0} us  latency p99 {:.0} us  stable {}\n",
            r.run.ticks,
            r.run.missed_ticks,
            r.run.jitter.p99_us,
            r.run.latency.p99_us,
            r.run.summary.stable
        );
        s += &format!(
            "client link: {}\n",
            serde_json::to_string(&r.run.link).unwrap_or_default()
        );
        s += &format!(
            "device: {}\n",
            twin::runs::serve::SessionReport::line(&r.device)
        );
        s += &format!(
            "relay: {}\n",
            serde_json::to_string(&r.relay).unwrap_or_default()
        );
        s += &format!(
            "second sender: {}\n",
            serde_json::to_string(&r.attacker).unwrap_or_default()
        );
        for c in &r.checks {
            s += &format!(
                "{} {}: device {} expected {}\n",
                if c.ok { "ok  " } else { "FAIL" },
                c.what,
                c.device,
                c.expected
            );
        }
        s
    })?;
    if !r.passed {
        let failed: Vec<&str> = r
            .checks
            .iter()
            .filter(|c| !c.ok)
            .map(|c| c.what.as_str())
            .collect();
        anyhow::bail!("soak failed: {}", failed.join("; "));
    }
    Ok(())
}
