//! Everything that watches a run as it happens — the Foxglove live view (`--live`) and the run
//! console (`--console`) — and the operator's [`Control`] they share: one set of flags for
//! `simulate` and `run`, one per-tick hook that stamps and drains the operator's changes,
//! streams them with the tick, shows them on the console and writes them to the run's log.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use anyhow::{Context as _, Result};
use hw::log::{Recorder, TickMessages};
use twin::runs::live_law::LawSlot;

use crate::console::desk::{Console, DeskState};
use crate::control::Control;
use crate::live::Live;

/// The flags of a watched run.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct WatchArgs {
    /// Stream the run live to Foxglove (WebSocket, Foxglove's SDK) on HOST:PORT (default
    /// 127.0.0.1:8765; port 0 picks one). A simulation is then paced in real time; every run is
    /// streamed from its log writer thread, never from its loop.
    #[arg(long, num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<String>,
    /// With --live: wait up to this long for a viewer before starting (s). The run starts once
    /// a viewer's channel subscriptions settle — its first subscription, then 0.5 s without a
    /// new one (a viewer subscribes panel by panel) — or when the wait runs out.
    #[arg(long, default_value_t = 0.0, value_parser = crate::args::ranged(0.0, crate::args::MAX_WAIT_S))]
    pub live_wait_s: f64,
    /// With --live: let a viewer change the law's parameters (gain, dt_ms, q, k_r, sigma,
    /// ppf_gain_1, ppf_gain_2), arm, disarm and e-stop; each change is validated, applied at a
    /// tick boundary and logged on /operator/action. Without it every change from the network is
    /// refused (and logged).
    #[arg(long, requires = "live")]
    pub live_control: bool,
    /// The live port's reach (off loopback only with --live-remote) and the key whose token a
    /// viewer off loopback presents to steer.
    #[command(flatten)]
    pub reach: LiveReachArgs,
    /// Open the operator console in this terminal (scopes, beam, law and parameters, keys,
    /// e-stop; `h` lists the keys, `q` ends the run with the log finalised). A simulation is
    /// then paced in real time.
    #[arg(long)]
    pub console: bool,
}

impl WatchArgs {
    /// Anything watches.
    pub fn any(&self) -> bool {
        self.live.is_some() || self.console
    }

    /// Start what the flags ask for, for a run of `law` (`None`: open loop) on `cfg`'s rig
    /// (what the live view streams beside every run's channels: `feed`), called `title` on the console,
    /// planned for `duration_s`, whose stop flag the console's `q` sets; nothing when nothing
    /// watches.
    #[allow(clippy::too_many_arguments)]
    pub fn start(
        &self,
        cfg: &twin::config::BeamConfig,
        feed: crate::live::Feed,
        law: Option<&twin::config::ControllerSpec>,
        title: &str,
        duration_s: f64,
        stop: Arc<AtomicBool>,
        link_key: Option<&hw::protocol::Key>,
    ) -> Result<(Option<Watchers>, Option<Console>)> {
        if !self.any() {
            return Ok((None, None));
        }
        let control = Control::new(
            law.map(|c| c.config.clone()),
            cfg.twin.tick_s,
            self.live_control,
        );
        let live = match &self.live {
            Some(addr) => Some(Live::for_rig(
                addr,
                cfg,
                feed,
                self.live_wait_s,
                Some(control.clone()),
                &self.reach.access(link_key)?,
            )?),
            None => None,
        };
        let console = match self.console {
            true => Some(
                Console::open(
                    DeskState {
                        title: title.to_string(),
                        duration_s,
                        amp_gain: cfg.signal_chain.amplifier.gain,
                        live: live.as_ref().map(Live::url),
                        ..Default::default()
                    },
                    control.clone(),
                    stop,
                )
                .context("--console: cannot open the terminal")?,
            ),
            false => None,
        };
        let watchers = Watchers {
            desk: console.as_ref().map(|c| c.state()),
            control,
            live,
        };
        Ok((Some(watchers), console))
    }
}

/// Who may reach a live server and steer through it (#24), the flags every `--live` takes.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct LiveReachArgs {
    /// With --live: allow an address other than loopback (e.g. 0.0.0.0:8765). Anyone who can
    /// reach it can then watch the run (said on the terminal); with --live-control only a viewer
    /// that presents the key's live token (the string parameter `token`) can steer.
    #[arg(long)]
    pub live_remote: bool,
    /// With --live-remote and --live-control: the rig key (`beamtwin keygen`) whose live token
    /// a viewer must present (`beamtwin keygen --live-token FILE` prints it); on `run` the
    /// link's --key-file serves when this is not given.
    #[arg(long)]
    pub live_key_file: Option<std::path::PathBuf>,
}

impl LiveReachArgs {
    /// The access rule these flags give; `fallback` is the key the command already holds
    /// (`run --key-file`), used when --live-key-file is not given.
    pub fn access(&self, fallback: Option<&hw::protocol::Key>) -> Result<crate::live::Access> {
        let key = match &self.live_key_file {
            Some(p) => Some(hw::protocol::Key::load(p).context("--live-key-file")?),
            None => fallback.filter(|k| !k.is_none()).cloned(),
        };
        Ok(crate::live::Access {
            remote: self.live_remote,
            key,
        })
    }
}

/// The per-tick side of the watchers (moved onto the run's log writer thread, never its loop).
pub struct Watchers {
    control: Arc<Control>,
    live: Option<Live>,
    desk: Option<Arc<Mutex<DeskState>>>,
}

impl Watchers {
    /// Where the operator's changes reach the loop.
    pub fn law_slot(&self) -> Arc<LawSlot> {
        self.control.slot()
    }

    /// The live server, when one runs.
    pub fn live(&self) -> Option<&Live> {
        self.live.as_ref()
    }

    /// One tick: its messages and the operator's changes since the last tick, streamed, shown
    /// and (when the run logs) written to its log.
    pub fn tick(&mut self, m: &TickMessages, rec: Option<&mut Recorder>) {
        let actions = self.control.take_actions();
        if let Some(l) = self.live.as_mut() {
            l.tick(m, &actions);
        }
        if let Some(d) = &self.desk {
            if let Ok(mut d) = d.lock() {
                d.push(m, &actions);
            }
        }
        if let Some(rec) = rec {
            for a in &actions {
                // A write error shows at the end, when the log is finished.
                let _ = rec.message(a);
            }
        }
    }
}
