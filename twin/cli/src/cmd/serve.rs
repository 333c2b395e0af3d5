//! `beamtwin serve`: the rig emulator behind the network-DAQ protocol.

use anyhow::Result;

use crate::args::{positive, LinkKeyArg, RigArg};

/// Rig emulator: the twin behind the network-DAQ protocol (hw/PROTOCOL.md), in real time.
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  beamtwin serve --listen 127.0.0.1:47800\n  beamtwin keygen -o rig.key && beamtwin serve --listen 0.0.0.0:47800 --key-file rig.key\n  beamtwin serve --listen 127.0.0.1:47800 --inject loss=0.02,reorder=0.01,duplicate=0.01,corrupt=0.01\n  beamtwin serve --live    # the emulator's truth for Foxglove on ws://127.0.0.1:8766"
)]
pub struct Args {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:47800")]
    listen: String,
    #[command(flatten)]
    rig: RigArg,
    #[command(flatten)]
    key: LinkKeyArg,
    /// Periods without a command before the watchdog drives the actuator to 0 V.
    #[arg(long, default_value_t = 25, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    watchdog_periods: u32,
    /// End a session after the client has been silent this long (s).
    #[arg(long, default_value_t = 2.0, value_parser = positive)]
    idle_timeout_s: f64,
    /// Exit after this many sessions.
    #[arg(long)]
    sessions: Option<u32>,
    /// Fault injection on the sample stream: loss=P,reorder=P,duplicate=P,corrupt=P,garbage=P,seed=N;
    /// and on the rig, at a time from each session's start: stiffness=-2%@30s, tip_mass=+10%@30s
    /// (both need --model linear), sensor_gain=accel:0.8@20s, stuck=pzt@20s, amp_gain=0.5@20s.
    #[arg(long, default_value = "")]
    inject: String,
    /// Beam model the emulator steps: `rapier` or `linear` (`linear:K`).
    #[arg(long, default_value = "rapier")]
    model: String,
    /// Stream the emulator's truth live to Foxglove on HOST:PORT (default 127.0.0.1:8766, beside
    /// a client's `--live` on 8765): the sensors and the tip as the twin has them, the command
    /// it applied, the actuator voltage and the beam — what the client cannot see — and the
    /// emulator's own timing (/loop/timing: wake-up lateness, sample out → command in, missed
    /// periods). Fed from its own thread; a lagging viewer never delays the emulator.
    #[arg(long, num_args = 0..=1, default_missing_value = "127.0.0.1:8766")]
    live: Option<String>,
    /// Who may reach the live server (off loopback only with --live-remote; viewing only).
    #[command(flatten)]
    live_reach: crate::watch::LiveReachArgs,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let key = a.key.key()?;
    let cfg = a.rig.load()?;
    let (inject, faults) = twin::runs::serve::parse_inject(&a.inject)?;
    let model = twin::model::TwinModel::parse(&a.model)?;
    if let Some(f) = faults
        .iter()
        .find(|f| f.is_physical() && model == twin::model::TwinModel::Rapier)
    {
        anyhow::bail!(
            "invalid --inject: `{}` changes the beam, which only the linear twin can do on a \
             schedule: give --model linear",
            f.label()
        );
    }
    let params = twin::model::tuned_params(&cfg)?;
    let rt = hw::realtime::try_realtime(80);
    eprintln!("serve: {}", rt.note());
    let (truth, viewer) = match &a.live {
        Some(addr) => {
            let mut live = crate::live::Live::for_rig(
                addr,
                &cfg,
                crate::live::Feed::Emulator,
                0.0,
                None,
                &a.live_reach.access(None)?,
            )?;
            let (tx, rx) = std::sync::mpsc::sync_channel::<hw::log::TickMessages>(4096);
            // Streams until the emulator ends (the sender dropped), then stops the server:
            // what is queued reaches the viewers, then a close frame.
            let viewer = std::thread::spawn(move || {
                for m in rx {
                    live.tick(&m, &[]);
                }
            });
            (Some(tx), Some(viewer))
        }
        None => (None, None),
    };
    let opts = twin::runs::serve::ServeOptions {
        listen: a.listen,
        watchdog_periods: a.watchdog_periods,
        idle_timeout_s: a.idle_timeout_s,
        sessions: a.sessions,
        inject,
        faults,
        model,
        key,
        insecure: a.key.insecure,
        truth,
    };
    let served = twin::runs::serve::serve(&cfg, &params, &opts, |m| eprintln!("serve: {m}"));
    drop(opts);
    if let Some(v) = viewer {
        // A panic on the viewer's thread has said so on stderr already; the sessions went on.
        let _ = v.join();
    }
    served?;
    Ok(())
}
