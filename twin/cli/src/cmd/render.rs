//! `beamtwin render`: offscreen videos and stills of the twin's modes or of a run log.

use std::path::PathBuf;

use anyhow::{Context, Result};
use twin::config::BeamConfig;

use crate::args::{create_parent, load_rig, positive};
use crate::video::{render_log, render_modes, VideoSpec};

/// Offscreen videos and stills (wgpu; Mesa lavapipe without a GPU): the twin's mode shapes, or a
/// run log's deflection over time with its traces.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  beamtwin render modes --modes 1,2,3 -o out/modes.mp4\n  beamtwin render modes --still 0.25 -o mode1.png\n  beamtwin render out/runs/vsc_saturated.mcap -o run.mp4 --speed 0.25\n  beamtwin render run.mcap --still 1.5 -o frame.png --camera 3/4\n\nOutput by extension: .mp4 (H.264), .gif, .png (with --still), or a directory (PNG frames).\nBackend: BEAMTWIN_WGPU_BACKEND=auto|vulkan|gl|metal|dx12."
)]
pub struct Args {
    /// `modes`, or an MCAP run log.
    target: String,
    /// Output file or directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Modes to animate (with `modes`).
    #[arg(long, value_delimiter = ',', default_values_t = vec![1, 2, 3])]
    modes: Vec<usize>,
    /// Rig config for `modes` (a log carries its own).
    #[arg(long)]
    beam: Option<PathBuf>,
    /// Playback speed for a log: video seconds per simulated second.
    #[arg(long, default_value_t = 0.25, value_parser = positive)]
    speed: f64,
    /// Render one PNG still at this time (video time for modes, simulated time for a log).
    #[arg(long)]
    still: Option<f64>,
    /// Camera: side, 3/4, top.
    #[arg(long, default_value = "side")]
    camera: String,
    /// Frame width.
    #[arg(long, default_value_t = 1280)]
    width: u32,
    /// Frame height.
    #[arg(long, default_value_t = 720)]
    height: u32,
    /// Frames per second (1–240).
    #[arg(long, default_value_t = 30.0, value_parser = crate::args::ranged(1.0, 240.0))]
    fps: f64,
    /// H.264 bitrate (bits/s, 10 000–200 000 000).
    #[arg(long, default_value_t = 4_000_000, value_parser = clap::value_parser!(u32).range(10_000..=200_000_000))]
    bitrate_bps: u32,
    /// Video length (s): per mode for `modes` (default 3), at most this much for a log.
    #[arg(long)]
    duration: Option<f64>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let spec = VideoSpec {
        width: a.width,
        height: a.height,
        video: render::video::VideoOptions {
            fps: a.fps,
            bitrate_bps: a.bitrate_bps,
        },
        camera: a.camera.parse()?,
        progress: !a.quiet,
        duration_s: a.duration,
    };
    // Inputs first, then the output is claimed against them (#24 item 6: `render run.mcap
    // --still 0.5 -o run.mcap` and `render modes --beam b.toml -o b.toml` overwrote them).
    enum Source {
        Modes(BeamConfig, Vec<twin::model::TwinMode>),
        Log(BeamConfig, Box<hw::log::RunLog>),
    }
    let source = if a.target == "modes" {
        let cfg = load_rig(a.beam.as_deref(), None)?;
        let params = twin::model::tuned_params(&cfg)?;
        let mut b = twin::model::Beam::with_params(&cfg, cfg.twin.segments, params)?;
        let n = a.modes.iter().copied().max().unwrap_or(1).max(1);
        let m = twin::model::twin_modes(&mut b, n)?;
        Source::Modes(cfg, m)
    } else {
        let log = crate::args::read_log(std::path::Path::new(&a.target))?;
        let rig = log
            .meta
            .as_ref()
            .map(|m| m.rig_toml.clone())
            .filter(|t| !t.is_empty());
        let cfg = match (&a.beam, rig) {
            (Some(_), _) => load_rig(a.beam.as_deref(), None)?,
            (None, Some(t)) => BeamConfig::from_toml_str(&t)
                .with_context(|| format!("the rig config stored in {}", a.target))?,
            (None, None) => BeamConfig::qiu2009(),
        };
        Source::Log(cfg, Box::new(log))
    };
    // A file output (`.mp4`, `.gif`, `.png`) is written to a temporary file and renamed into
    // place; a folder of PNG frames is written in place, never over an input.
    let to_folder = a.output.is_dir() || a.output.extension().is_none();
    let claim = if to_folder {
        hw::files::check_output(&a.output).or_else(|e| {
            if a.output.is_dir() {
                Ok(())
            } else {
                Err(e)
            }
        })?;
        create_parent(&a.output)?;
        None
    } else {
        Some(hw::files::claim(&a.output).with_context(|| "-o".to_string())?)
    };
    let target = claim
        .as_ref()
        .map_or(a.output.clone(), |c| c.tmp_path().to_path_buf());
    let report = match &source {
        Source::Modes(cfg, m) => render_modes(cfg, m, &a.modes, &target, &spec, a.still)?,
        Source::Log(cfg, log) => render_log(log, cfg, &target, &spec, a.speed, a.still)?,
    };
    if let Some(c) = claim {
        c.commit()?;
    }
    eprintln!(
        "wrote {} ({} frames, {:.1} s of video) in {:.1} s on {}",
        a.output.display(),
        report.frames,
        report.duration_s,
        report.wall_s,
        report.adapter
    );
    Ok(())
}
