//! `beamtwin demo`: the paper's experiment set on the default rig (the library's
//! `twin::demo`), then the two videos, then the tables and `summary.json`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use twin::config::BeamConfig;
use twin::demo::{run_demo, CONTROL_DURATION_S, CONTROL_TAP_N_S};
use twin::model::{twin_modes, Beam, JointParams};

use crate::args::RigArg;
use crate::video::{render_log, render_modes, VideoSpec};

/// The paper's experiment set on the default rig: modal table, identification, all controllers
/// from the same tap; MCAP logs, PNG plots, two videos and a comparison table under --out.
#[derive(clap::Args)]
#[command(after_help = "Example:\n  beamtwin demo\n  beamtwin demo --out /tmp/demo --json")]
pub struct Args {
    #[command(flatten)]
    rig: RigArg,
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Print the report as JSON instead of tables.
    #[arg(long)]
    json: bool,
    /// Skip the two videos (no graphics adapter needed).
    #[arg(long)]
    no_video: bool,
}

/// Playback speed of the demo's run video.
const DEMO_VIDEO_SPEED: f64 = 0.5;

/// Run it.
pub fn run(a: Args) -> Result<()> {
    let cfg = a.rig.load()?;
    let report = twin::analysis::ModesReport::compute(&cfg)?;
    if !a.json {
        println!("== Modes (beamtwin modes)\n{}", report.table());
    }
    let t0 = std::time::Instant::now();
    let mut progress = |i: usize, n: usize, what: &str| {
        eprintln!("[{i}/{n}] {what} ({:.1} s)", t0.elapsed().as_secs_f64());
    };
    let video_steps = if a.no_video { 0 } else { 2 };
    let stop = crate::args::stop_flag()?;
    let phase = crate::args::run_phase()?;
    let mut demo = run_demo(&cfg, &a.out, video_steps, Some(stop.clone()), &mut progress)?;
    drop(phase);
    if !a.no_video && !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let params = twin::model::tuned_params(&cfg)?;
        match render_videos(&cfg, &params, &a.out, &mut progress) {
            Ok(v) => demo.files.extend(v),
            // No adapter is the machine, not the run: everything else is written; say so.
            Err(e) => match e.downcast_ref::<render::RenderError>() {
                Some(r @ render::RenderError::NoAdapter { .. }) => {
                    demo.video_skipped = Some(r.to_string())
                }
                _ => return Err(e),
            },
        }
    }
    if stop.load(std::sync::atomic::Ordering::Relaxed) {
        anyhow::bail!(
            "demo stopped by a signal after its runs; logs and plots under {} are complete, summary.json not written",
            a.out.display()
        );
    }
    if let Some(why) = &demo.video_skipped {
        eprintln!("warning: videos skipped: {why}");
    }
    let summary_path = a.out.join("summary.json");
    hw::files::write_output(
        &summary_path,
        serde_json::to_string_pretty(&demo)?.as_bytes(),
    )?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&demo)?);
    } else {
        println!(
            "== Identification from the twin's logs (paper: f = 2.50 / 16.41 Hz, zeta1 = 0.0052,\n   phi1 = -53.28 deg, phi2 = -170.2 deg, dt1 = -59.2 ms, dt2 = -28.8 ms, Eq. 51: -27.36 deg)\n{}",
            twin::text::identification_table(&demo.identification)
        );
        println!(
            "== Control runs, same tap ({CONTROL_TAP_N_S} N s), {CONTROL_DURATION_S} s each\n{}",
            twin::text::table(&demo.runs)
        );
        println!(
            "wrote {} files under {} (logs in runs/, plots in plots/, videos in videos/, summary.json) in {:.1} s",
            demo.files.len() + 1,
            a.out.display(),
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// The mode-shape video and the saturated-VSC run's video, into `out/videos/`.
fn render_videos(
    cfg: &BeamConfig,
    params: &JointParams,
    out: &Path,
    progress: &mut impl FnMut(usize, usize, &str),
) -> Result<Vec<PathBuf>> {
    let total = 2 + twin::demo::CONTROL_RUNS.len() + 2;
    let dir = out.join("videos");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let spec = VideoSpec {
        width: 1280,
        height: 720,
        video: render::video::VideoOptions::default(),
        camera: render::CameraPreset::Side,
        progress: false,
        duration_s: None,
    };
    progress(total - 1, total, "video: mode shapes 1-3");
    let mut beam = Beam::with_params(cfg, cfg.twin.segments, params.clone())?;
    let modes = twin_modes(&mut beam, 3)?;
    let p = dir.join("modes.mp4");
    render_modes(cfg, &modes, &[1, 2, 3], &p, &spec, None)?;
    let mut files = vec![p];
    progress(total, total, "video: saturated VSC run at half speed");
    let log = hw::log::read_log(&out.join("runs").join("vsc_saturated.mcap"))?;
    let p = dir.join("vsc_saturated.mp4");
    render_log(&log, cfg, &p, &spec, DEMO_VIDEO_SPEED, None)?;
    files.push(p);
    Ok(files)
}
