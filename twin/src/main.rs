//! `beamtwin`: the command-line application of the beam twin.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use twin::config::BeamConfig;

#[derive(Parser)]
#[command(
    name = "beamtwin",
    version,
    about = "Digital twin of the Qiu et al. 2009 piezo-actuated cantilever (rapier3d multibody chain)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Modal table: paper values, analytic Euler–Bernoulli, FE, untuned and tuned twin.
    #[command(after_help = "Example:\n  beamtwin modes\n  beamtwin modes --segments 40 --json")]
    Modes {
        /// Rig config (TOML); default: the embedded Qiu et al. 2009 rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// Override the number of segments N (any stored tuning is then redone).
        #[arg(long)]
        segments: Option<usize>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Tune the twin to the config's modal targets and write the config back with `[twin.tuning]`.
    #[command(after_help = "Example:\n  beamtwin tune -o my-rig-tuned.toml")]
    Tune {
        /// Rig config (TOML); default: the embedded rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// Override N before tuning.
        #[arg(long)]
        segments: Option<usize>,
        /// Where to write the tuned config.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// The paper's experiment set on the default rig: modal table, identification, all
    /// controllers from the same tap; MCAP logs, PNG plots and a comparison table under --out.
    #[command(after_help = "Example:\n  beamtwin demo\n  beamtwin demo --out /tmp/demo --json")]
    Demo {
        /// Rig config (TOML); default: the embedded rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Print the report as JSON instead of tables.
        #[arg(long)]
        json: bool,
        /// Skip the two videos (no graphics adapter needed).
        #[arg(long)]
        no_video: bool,
    },
    /// One closed-loop run on the twin, logged to MCAP, with a summary.
    #[command(
        after_help = "Examples:\n  beamtwin simulate --controller assets/controllers/vsc_saturated.toml --excite tap --duration 10 -o run.mcap\n  beamtwin simulate --controller none --excite sine:16.41 --duration 8 -o sine.mcap --json\n\n--controller takes a file, `none`, or a shipped preset name (apf, apf_no_delay,\nvsc_switching, vsc_saturated, apf_vsc, ppf).\n--excite: tap[:N_S] | release[:M] | sine:HZ[:V] | chirp[:F0:F1[:V]] | random[:V_RMS] | none"
    )]
    Simulate {
        /// Rig config (TOML); default: the embedded rig.
        #[arg(long)]
        beam: Option<PathBuf>,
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
        #[arg(long, default_value_t = 50.0)]
        shape_rate_hz: f64,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Identify f, ζ, the PZT→accelerometer phase lags (Eqs. 47–48) and Δt (Eqs. 49–51) from logs.
    #[command(
        after_help = "Example (the paper's two identification experiments):\n  beamtwin simulate --excite tap:0.004 --duration 20 -o tap.mcap\n  beamtwin simulate --excite sine:16.41 --duration 8 -o sine.mcap\n  beamtwin identify tap.mcap sine.mcap"
    )]
    Identify {
        /// One or more MCAP logs.
        #[arg(required = true)]
        logs: Vec<PathBuf>,
        /// Frequency separating mode 1's band from mode 2's.
        #[arg(long, default_value_t = 6.4)]
        split_hz: f64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Linear analysis of a law on the twin: closed-loop modes, the stable APF gain range,
    /// and the Hurwitz check of Eq. 20.
    #[command(
        after_help = "Example:\n  beamtwin analyse --controller apf\n  beamtwin analyse --controller assets/controllers/vsc_saturated.toml --json"
    )]
    Analyse {
        /// Rig config (TOML); default: the embedded rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// Controller file or preset name.
        #[arg(long, default_value = "apf")]
        controller: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Offscreen videos and stills (wgpu; Mesa lavapipe without a GPU): the twin's mode shapes,
    /// or a run log's deflection over time with its traces.
    #[command(
        after_help = "Examples:\n  beamtwin render modes --modes 1,2,3 -o out/modes.mp4\n  beamtwin render modes --still 0.25 -o mode1.png\n  beamtwin render out/runs/vsc_saturated.mcap -o run.mp4 --speed 0.25\n  beamtwin render run.mcap --still 1.5 -o frame.png --camera 3/4\n\nOutput by extension: .mp4 (H.264), .gif, .png (with --still), or a directory (PNG frames).\nBackend: BEAMTWIN_WGPU_BACKEND=auto|vulkan|gl|metal|dx12."
    )]
    Render {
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
        #[arg(long, default_value_t = 0.25)]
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
        /// Frames per second.
        #[arg(long, default_value_t = 30.0)]
        fps: f64,
        /// H.264 bitrate (bits/s).
        #[arg(long, default_value_t = 4_000_000)]
        bitrate_bps: u32,
        /// Video length (s): per mode for `modes` (default 3), at most this much for a log.
        #[arg(long)]
        duration: Option<f64>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Rig emulator: the twin behind the network-DAQ protocol (hw/PROTOCOL.md), in real time.
    #[command(
        after_help = "Example:\n  beamtwin serve --listen 127.0.0.1:47800\n  beamtwin serve --listen 127.0.0.1:47800 --inject loss=0.02,reorder=0.01,duplicate=0.01,corrupt=0.01"
    )]
    Serve {
        /// Address to listen on.
        #[arg(long, default_value = "127.0.0.1:47800")]
        listen: String,
        /// Rig config (TOML); default: the embedded rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// Periods without a command before the watchdog drives the actuator to 0 V.
        #[arg(long, default_value_t = 25)]
        watchdog_periods: u32,
        /// End a session after the client has been silent this long (s).
        #[arg(long, default_value_t = 2.0)]
        idle_timeout_s: f64,
        /// Exit after this many sessions.
        #[arg(long)]
        sessions: Option<u32>,
        /// Fault injection on the sample stream: loss=P,reorder=P,duplicate=P,corrupt=P,garbage=P,seed=N.
        #[arg(long, default_value = "")]
        inject: String,
    },
    /// The controller against a backend in real time: the same loop and log schema as `simulate`.
    #[command(
        after_help = "Examples:\n  beamtwin run --backend twin --controller vsc_saturated --duration 10 -o rig.mcap\n  beamtwin run --backend udp://127.0.0.1:47800 --controller vsc_saturated --excite tap --duration 10 -o rig.mcap\n  beamtwin run --backend comedi:///dev/comedi0 --controller apf --duration 30 -o rig.mcap"
    )]
    Run {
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
        /// Rig config (TOML); default: the embedded rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// D/A slew limit (V/s).
        #[arg(long, default_value_t = f64::INFINITY)]
        slew_v_per_s: f64,
        /// Network DAQ: periods a missing sample is held before inputs read 0 V.
        #[arg(long, default_value_t = 5)]
        hold_periods: u32,
        /// Network DAQ: periods of silence that end the run.
        #[arg(long, default_value_t = 250)]
        fail_after_periods: u32,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// A DAQ logger's CSV → a run log with the twin's MCAP schema (resampled to a uniform grid).
    #[command(
        after_help = "Example:\n  beamtwin import rig.csv -o rig.mcap --map time=t_s,accel_v=ai0,pzt_v=ai1,dac_v=ao0 --time-unit ms --scale pzt_v=counts:12:10 --excitation tap\n\n--scale CHANNEL=FACTOR or CHANNEL=counts:BITS:RANGE_V (bipolar offset-binary codes)."
    )]
    Import {
        /// The CSV (a header row, then numbers; `#` starts a comment).
        csv: PathBuf,
        /// MCAP log to write.
        #[arg(short, long)]
        output: PathBuf,
        /// Column map: time=COL,accel_v=COL,pzt_v=COL[,dac_v=COL], or an import TOML file
        /// ([map], time_unit, [scale], excitation) whose settings the other options override.
        #[arg(long)]
        map: String,
        /// Unit of the time column: s, ms or us (default s).
        #[arg(long)]
        time_unit: Option<String>,
        /// Channel scales (repeatable): accel_v=1.0 (m/s² at the charge amplifier's 1 V per
        /// m/s²), pzt_v=counts:12:10, dac_v=0.5.
        #[arg(long)]
        scale: Vec<String>,
        /// What excited the rig (`tap:0.01`, `sine:16.41`, `chirp:1:40:1`, …), for `identify`,
        /// `compare` and `calibrate` (default unknown).
        #[arg(long)]
        excitation: Option<String>,
    },
    /// How far two runs are apart (twin vs rig, or a run vs a reference): alignment, NRMSE and
    /// correlation per channel, identified f, ζ, φ, settling and peak drive of each and their
    /// differences; pictures, an HTML report and a Markdown summary with --out.
    #[command(
        after_help = "Example:\n  beamtwin compare twin.mcap rig.mcap --out cmp/ --fail-above accel_nrmse=0.2 --fail-above f1_diff_pct=0.5\n\nExit status: 0 when every threshold holds, 3 when one is exceeded (or its metric is not available), 1 on errors.\nMetrics: accel_nrmse, pzt_nrmse, drive_nrmse, accel_correlation_deficit, offset_s, f1_diff_pct, f2_diff_pct, zeta1_diff_pct, zeta2_diff_pct, phi1_diff_deg, phi2_diff_deg, settling_diff_s, peak_drive_diff_v."
    )]
    Compare {
        /// Reference log A (e.g. the twin).
        a: PathBuf,
        /// Log B (e.g. the rig), placed on A's time axis.
        b: PathBuf,
        /// Folder for the pictures, report.html, report.md and comparison.json.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the comparison as JSON.
        #[arg(long)]
        json: bool,
        /// `xcorr` (cross-correlation of the accelerometers), `onset` (the first time each
        /// accelerometer reaches half its peak: a tap marks both), `none`, or an offset in seconds.
        #[arg(long, default_value = "xcorr")]
        align: String,
        /// Largest offset the cross-correlation searches (s).
        #[arg(long, default_value_t = 5.0)]
        max_offset_s: f64,
        /// Frequency between modes 1 and 2 for identification (Hz).
        #[arg(long, default_value_t = 8.0)]
        split_hz: f64,
        /// Start the channel metrics this long into the overlap (s), e.g. 0.5 after a tap.
        #[arg(long, default_value_t = 0.0)]
        skip_s: f64,
        /// METRIC=VALUE: fail (exit 3) when |METRIC| > VALUE (repeatable).
        #[arg(long)]
        fail_above: Vec<String>,
    },
    /// Fit the twin to rig logs (a tap or release log and a chirp, random or sine log): modal
    /// targets f and ζ of modes 1–2, actuator gain, accelerometer-chain lag; writes the base rig
    /// file with the new values and prints the twin-vs-rig metrics before and after.
    #[command(
        after_help = "Example:\n  beamtwin calibrate rig-tap.mcap rig-chirp.mcap --beam assets/beams/qiu2009.toml -o my-rig.toml\n  beamtwin simulate --beam my-rig.toml --controller apf"
    )]
    Calibrate {
        /// Rig logs (MCAP; CSV logs go through `beamtwin import` first).
        #[arg(required = true)]
        logs: Vec<PathBuf>,
        /// Base rig config (TOML); default: the embedded rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// Where to write the calibrated rig config.
        #[arg(short, long)]
        output: PathBuf,
        /// Frequency between modes 1 and 2 (Hz).
        #[arg(long, default_value_t = 8.0)]
        split_hz: f64,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Operator training on the twin: a scenario in real time with a live console (or headless
    /// with a script), faults, scoring, a recorded session and a debrief against the reference.
    #[command(
        after_help = "Examples:\n  beamtwin train --scenario stabilise_mode2\n  beamtwin train --scenario tune_apf --speed 0.25\n  beamtwin train --scenario my.toml --script demo.txt --headless --json\n  beamtwin train --list\n\nScript lines: T_S ACTION ARGS, e.g. `3.0 set dt_ms 28.8`; actions: tap [N_S], arm, disarm, estop, reset, controller NAME, set gain|dt_ms|q|k_r|sigma VALUE, report f1_hz|f2_hz VALUE, hint."
    )]
    Train {
        /// A shipped scenario (see --list) or a scenario TOML file.
        #[arg(long, default_value = "tune_apf")]
        scenario: String,
        /// Timed operator actions, one `T_S ACTION ARGS` per line (`#` comments).
        #[arg(long)]
        script: Option<PathBuf>,
        /// No console: run as fast as the machine allows, same scoring.
        #[arg(long)]
        headless: bool,
        /// Console pace: simulated seconds per wall second (0.25 = slow motion).
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// The session's MCAP log.
        #[arg(short, long, default_value = "out/train/session.mcap")]
        output: PathBuf,
        /// Rig config (TOML); default: the embedded rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// Print the score card and the debrief as JSON.
        #[arg(long)]
        json: bool,
        /// Skip the debrief (which replays the reference solution headless).
        #[arg(long)]
        no_debrief: bool,
        /// List the shipped scenarios and exit.
        #[arg(long)]
        list: bool,
    },
    /// Real-time factor of the twin for N = 10, 20, 40 with the default physics settings.
    #[command(after_help = "Example:\n  beamtwin bench --json")]
    Bench {
        /// Rig config (TOML); default: the embedded rig.
        #[arg(long)]
        beam: Option<PathBuf>,
        /// Simulated seconds per run.
        #[arg(long, default_value_t = 10.0)]
        sim_s: f64,
        /// Segment counts to time.
        #[arg(long, value_delimiter = ',', default_values_t = vec![10, 20, 40])]
        segments: Vec<usize>,
        /// Frames for the render/encode measurement at 1280x720 (0 skips it).
        #[arg(long, default_value_t = 120)]
        render_frames: u64,
        /// Length of the two synthetic 500 Hz logs `compare` is timed on (hours; 0 skips it).
        #[arg(long, default_value_t = 1.0)]
        compare_hours: f64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

fn load(beam: &Option<PathBuf>, segments: Option<usize>) -> Result<BeamConfig> {
    let mut cfg = match beam {
        Some(p) => BeamConfig::from_file(p).with_context(|| format!("loading {}", p.display()))?,
        None => BeamConfig::qiu2009(),
    };
    if let Some(n) = segments {
        if n != cfg.twin.segments {
            cfg.twin.segments = n;
            cfg.twin.tuning = None;
        }
        cfg.validate()
            .with_context(|| "--segments gives an invalid twin.segments".to_string())?;
    }
    Ok(cfg)
}

/// A controller argument: `none`, a file, or a shipped preset name.
fn controller_arg(arg: &str) -> Result<Option<twin::run::ControllerSpec>> {
    if arg == "none" {
        return Ok(None);
    }
    let path = std::path::Path::new(arg);
    let text = if path.exists() {
        std::fs::read_to_string(path).with_context(|| format!("reading {arg}"))?
    } else if let Some(t) = twin::presets::controller(arg) {
        t.to_string()
    } else {
        let names: Vec<&str> = twin::presets::CONTROLLERS.iter().map(|(n, _)| *n).collect();
        anyhow::bail!(
            "--controller `{arg}`: no such file, and not a preset ({})",
            names.join(", ")
        );
    };
    Ok(Some(
        twin::run::ControllerSpec::from_toml(&text).with_context(|| format!("controller {arg}"))?,
    ))
}

/// `compare` found a threshold exceeded (exit status 3).
#[derive(Debug)]
struct ThresholdsExceeded(String);

impl std::fmt::Display for ThresholdsExceeded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "thresholds exceeded: {}", self.0)
    }
}

impl std::error::Error for ThresholdsExceeded {}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train {
            scenario,
            script,
            headless,
            speed,
            output,
            beam,
            json,
            no_debrief,
            list,
        } => {
            if list {
                for (name, text) in twin::train::SCENARIOS {
                    let sc = twin::train::Scenario::from_toml_str(text)?;
                    println!("{name:<18} {} — {}", sc.name, sc.objective.text);
                }
                return Ok(());
            }
            if !(speed.is_finite() && speed > 0.0 && speed <= 10.0) {
                anyhow::bail!("--speed must be in (0, 10], got {speed}");
            }
            let sc = twin::train::Scenario::load(&scenario)
                .with_context(|| format!("loading scenario {scenario}"))?;
            let script = match &script {
                Some(p) => twin::train::Script::from_file(p)
                    .with_context(|| format!("loading script {}", p.display()))?,
                None => twin::train::Script::default(),
            };
            let cfg = load(&beam, None)?;
            let params = twin::run::tuned_params(&cfg)?;
            if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            let card = if headless {
                twin::train::run_headless(&cfg, &params, &sc, script, Some(&output))?
            } else {
                use std::io::IsTerminal as _;
                if !std::io::stdout().is_terminal() {
                    anyhow::bail!(
                        "the console needs a terminal: run with --headless (and --script) instead"
                    );
                }
                let session =
                    twin::train::Session::new(&cfg, &params, sc.clone(), script, Some(&output))?;
                // SIGTERM/SIGINT end the session like `q`: terminal restored, 0 V, log finalised.
                let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
                let flag = stop.clone();
                ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::Relaxed))
                    .context("installing the SIGINT/SIGTERM handler")?;
                twin::train_console::run(session, speed, &stop)?
            };
            let debrief = if no_debrief {
                None
            } else {
                Some(twin::train::debrief(&cfg, &params, &sc, card.clone())?)
            };
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&serde_json::json!({
                        "score_card": card,
                        "debrief": debrief,
                        "log": output.display().to_string(),
                    }))?
                );
            } else {
                print!("{}", card.text());
                if let Some(d) = &debrief {
                    println!();
                    print!("{}", d.text());
                }
                println!("session log: {}", output.display());
            }
        }
        Command::Calibrate {
            logs,
            beam,
            output,
            split_hz,
            json,
        } => {
            if !(split_hz.is_finite() && split_hz > 0.0) {
                anyhow::bail!("--split-hz must be > 0, got {split_hz}");
            }
            let base_text = match &beam {
                Some(p) => std::fs::read_to_string(p)
                    .with_context(|| format!("reading {}", p.display()))?,
                None => twin::config::QIU2009_TOML.to_string(),
            };
            let base = BeamConfig::from_toml_str(&base_text).with_context(|| {
                format!(
                    "loading {}",
                    beam.as_ref()
                        .map_or("the embedded rig".into(), |p| p.display().to_string())
                )
            })?;
            let mut rig_logs = Vec::new();
            for p in &logs {
                let log =
                    hw::log::read_log(p).with_context(|| format!("reading {}", p.display()))?;
                rig_logs.push((p.display().to_string(), log));
            }
            let (report, _) = twin::calibrate::calibrate(
                &base,
                &rig_logs,
                &twin::calibrate::CalibrationOptions { split_hz },
            )?;
            let text = twin::calibrate::calibrated_toml(&base_text, &report)?;
            std::fs::write(&output, text)
                .with_context(|| format!("writing {}", output.display()))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.table());
                println!("wrote {}", output.display());
            }
        }
        Command::Compare {
            a,
            b,
            out,
            json,
            align,
            max_offset_s,
            split_hz,
            skip_s,
            fail_above,
        } => {
            if !(skip_s.is_finite() && skip_s >= 0.0) {
                anyhow::bail!("--skip-s must be >= 0, got {skip_s}");
            }
            if !(max_offset_s.is_finite() && max_offset_s > 0.0) {
                anyhow::bail!("--max-offset-s must be > 0, got {max_offset_s}");
            }
            if !(split_hz.is_finite() && split_hz > 0.0) {
                anyhow::bail!("--split-hz must be > 0, got {split_hz}");
            }
            let opts = twin::compare::CompareOptions {
                align: twin::compare::Align::parse(&align)?,
                max_offset_s,
                split_hz,
                skip_s,
                thresholds: fail_above
                    .iter()
                    .map(|t| twin::compare::Threshold::parse(t))
                    .collect::<Result<_, _>>()?,
                ..twin::compare::CompareOptions::default()
            };
            let (la, lb) = twin::compare::read_pair(&a, &b)?;
            let (an, bn) = (a.display().to_string(), b.display().to_string());
            let (cmp, aligned) = twin::compare::compare_logs(&la, &an, &lb, &bn, &opts)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&cmp)?);
            } else {
                print!("{}", cmp.table());
            }
            if let Some(dir) = &out {
                let files = twin::compare::write_report(dir, &cmp, &aligned, &la, &lb)?;
                if !json {
                    println!(
                        "report: {} ({} pictures), {}, {}",
                        files.html.display(),
                        files.pictures.len(),
                        files.markdown.display(),
                        files.json.display()
                    );
                }
            }
            if !cmp.passed {
                let failed: Vec<&str> = cmp
                    .thresholds
                    .iter()
                    .filter(|t| t.exceeded)
                    .map(|t| t.metric.as_str())
                    .collect();
                return Err(ThresholdsExceeded(failed.join(", ")).into());
            }
        }
        Command::Import {
            csv,
            output,
            map,
            time_unit,
            scale,
            excitation,
        } => {
            let spec = twin::import::ImportSpec::from_args(
                &map,
                time_unit.as_deref(),
                &scale,
                excitation.as_deref(),
            )?;
            let r = twin::import::import_csv(&csv, &output, &spec)
                .with_context(|| format!("importing {}", csv.display()))?;
            println!(
                "imported {} rows → {} samples at {:.6} s (largest time-stamp offset {:.2e} s): {}",
                r.rows,
                r.samples,
                r.sample_period_s,
                r.max_time_jitter_s,
                output.display()
            );
        }
        Command::Serve {
            listen,
            beam,
            watchdog_periods,
            idle_timeout_s,
            sessions,
            inject,
        } => {
            let cfg = load(&beam, None)?;
            let params = twin::run::tuned_params(&cfg)?;
            let rt = hw::realtime::try_realtime(80);
            eprintln!("serve: {}", rt.note());
            let opts = twin::serve::ServeOptions {
                listen,
                watchdog_periods,
                idle_timeout_s,
                sessions,
                inject: twin::serve::Inject::parse(&inject)?,
            };
            twin::serve::serve(&cfg, &params, &opts, |m| eprintln!("serve: {m}"))?;
        }
        Command::Run {
            backend,
            controller,
            excite,
            duration,
            output,
            beam,
            slew_v_per_s,
            hold_periods,
            fail_after_periods,
            json,
        } => {
            let cfg = load(&beam, None)?;
            let spec = twin::rig_run::RigRunSpec {
                backend: twin::rig_run::BackendUrl::parse(&backend)?,
                backend_url: backend.clone(),
                controller: controller_arg(&controller)?,
                excitation: twin::excitation::Excitation::parse(&excite, &cfg.excitation)?,
                duration_s: duration,
                log_path: output.clone(),
                slew_v_per_s,
                udp: hw::udp::UdpOptions {
                    hold_periods,
                    fail_after_periods,
                    ..Default::default()
                },
            };
            if slew_v_per_s.is_nan() || slew_v_per_s <= 0.0 {
                anyhow::bail!("--slew-v-per-s must be > 0, got {slew_v_per_s}");
            }
            let params = twin::run::tuned_params(&cfg)?;
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            let flag = stop.clone();
            ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::Relaxed))
                .context("installing the Ctrl-C/SIGTERM handler")?;
            let rt = hw::realtime::try_realtime(80);
            eprintln!("run: {}", rt.note());
            let r = twin::rig_run::run_rig(&cfg, &params, &spec, stop, rt).with_context(|| {
                format!("run on {backend} (log {} finalised)", output.display())
            })?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                print!("{}", twin::demo::table(std::slice::from_ref(&r.summary)));
                println!(
                    "ticks {}  jitter p50/p99/max {:.0}/{:.0}/{:.0} us  latency p50/p99 {:.0}/{:.0} us  missed {}  clamped {}",
                    r.ticks, r.jitter.p50_us, r.jitter.p99_us, r.jitter.max_us,
                    r.latency.p50_us, r.latency.p99_us, r.missed_ticks, r.clamped
                );
                if let Some(l) = &r.link {
                    println!("link: {}", serde_json::to_string(l)?);
                }
                if r.stopped_by_signal {
                    println!("stopped by signal: actuator 0 V, log finalised");
                }
                println!("log: {}", output.display());
            }
        }
        Command::Render {
            target,
            output,
            modes,
            beam,
            speed,
            still,
            camera,
            width,
            height,
            fps,
            bitrate_bps,
            duration,
            quiet,
        } => {
            let spec = twin::video::VideoSpec {
                width,
                height,
                video: render::video::VideoOptions { fps, bitrate_bps },
                camera: camera.parse()?,
                progress: !quiet,
                duration_s: duration,
            };
            if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            let report = if target == "modes" {
                let cfg = load(&beam, None)?;
                let params = twin::run::tuned_params(&cfg)?;
                let mut b = twin::chain::Beam::with_params(&cfg, cfg.twin.segments, params)?;
                let n = modes.iter().copied().max().unwrap_or(1).max(1);
                let m = twin::modal::twin_modes(&mut b, n)?;
                twin::video::render_modes(&cfg, &m, &modes, &output, &spec, still)?
            } else {
                let log = hw::log::read_log(std::path::Path::new(&target))?;
                let rig = log
                    .meta
                    .as_ref()
                    .map(|m| m.rig_toml.clone())
                    .filter(|t| !t.is_empty());
                let cfg = match (&beam, rig) {
                    (Some(_), _) => load(&beam, None)?,
                    (None, Some(t)) => BeamConfig::from_toml_str(&t)
                        .with_context(|| format!("the rig config stored in {target}"))?,
                    (None, None) => BeamConfig::qiu2009(),
                };
                twin::video::render_log(&log, &cfg, &output, &spec, speed, still)?
            };
            eprintln!(
                "wrote {} ({} frames, {:.1} s of video) in {:.1} s on {}",
                output.display(),
                report.frames,
                report.duration_s,
                report.wall_s,
                report.adapter
            );
        }
        Command::Demo {
            beam,
            out,
            json,
            no_video,
        } => {
            let cfg = load(&beam, None)?;
            let report = twin::report::ModesReport::compute(&cfg)?;
            if !json {
                println!("== Modes (beamtwin modes)\n{}", report.table());
            }
            let t0 = std::time::Instant::now();
            let demo = twin::demo::run_demo(&cfg, &out, !no_video, |i, n, what| {
                eprintln!("[{i}/{n}] {what} ({:.1} s)", t0.elapsed().as_secs_f64());
            })?;
            if let Some(why) = &demo.video_skipped {
                eprintln!("warning: videos skipped: {why}");
            }
            let summary_path = out.join("summary.json");
            std::fs::write(&summary_path, serde_json::to_string_pretty(&demo)?)
                .with_context(|| format!("writing {}", summary_path.display()))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&demo)?);
            } else {
                println!(
                    "== Identification from the twin's logs (paper: f = 2.50 / 16.41 Hz, zeta1 = 0.0052,\n   phi1 = -53.28 deg, phi2 = -170.2 deg, dt1 = -59.2 ms, dt2 = -28.8 ms, Eq. 51: -27.36 deg)\n{}",
                    twin::demo::identification_table(&demo.identification)
                );
                println!(
                    "== Control runs, same tap ({} N s), {} s each\n{}",
                    twin::demo::CONTROL_TAP_N_S,
                    twin::demo::CONTROL_DURATION_S,
                    twin::demo::table(&demo.runs)
                );
                println!(
                    "wrote {} files under {} (logs in runs/, plots in plots/, videos in videos/, summary.json) in {:.1} s",
                    demo.files.len() + 1,
                    out.display(),
                    t0.elapsed().as_secs_f64()
                );
            }
        }
        Command::Simulate {
            beam,
            controller,
            excite,
            duration,
            output,
            seed,
            shape_rate_hz,
            json,
        } => {
            let mut cfg = load(&beam, None)?;
            if let Some(s) = seed {
                cfg.signal_chain.seed = s;
            }
            let spec = twin::run::RunSpec {
                controller: controller_arg(&controller)?,
                excitation: twin::excitation::Excitation::parse(&excite, &cfg.excitation)?,
                duration_s: duration,
                shape_rate_hz,
                log_path: Some(output.clone()),
            };
            if !(shape_rate_hz.is_finite() && shape_rate_hz >= 0.0) {
                anyhow::bail!("--shape-rate-hz must be >= 0, got {shape_rate_hz}");
            }
            let params = twin::run::tuned_params(&cfg)?;
            let r = twin::run::simulate(&cfg, &params, &spec)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r.summary)?);
            } else {
                print!("{}", twin::demo::table(std::slice::from_ref(&r.summary)));
                println!("log: {}", output.display());
            }
        }
        Command::Identify {
            logs,
            split_hz,
            json,
        } => {
            if !(split_hz.is_finite() && split_hz > 0.0) {
                anyhow::bail!("--split-hz must be > 0, got {split_hz}");
            }
            let mut all = Vec::new();
            for p in &logs {
                let log = hw::log::read_log(p)?;
                all.extend(
                    twin::log_identify::identify_log(&log, split_hz)
                        .with_context(|| format!("identifying {}", p.display()))?,
                );
            }
            let id = twin::log_identify::combine(all);
            if json {
                println!("{}", serde_json::to_string_pretty(&id)?);
            } else {
                print!("{}", twin::demo::identification_table(&id));
            }
        }
        Command::Analyse {
            beam,
            controller,
            json,
        } => {
            let cfg = load(&beam, None)?;
            let spec = controller_arg(&controller)?
                .ok_or_else(|| anyhow::anyhow!("--controller none has nothing to analyse"))?;
            let a = twin::analysis_report::analyse(&cfg, &spec.config)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&a)?);
            } else {
                print!("{}", a.table());
            }
        }
        Command::Modes {
            beam,
            segments,
            json,
        } => {
            let cfg = load(&beam, segments)?;
            let report = twin::report::ModesReport::compute(&cfg)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.table());
            }
        }
        Command::Tune {
            beam,
            segments,
            output,
        } => {
            let mut cfg = load(&beam, segments)?;
            let r = twin::tuning::tune(&cfg)?;
            cfg.twin.tuning = Some(r.params.clone());
            let text = cfg.to_toml_string()?;
            std::fs::write(&output, text)
                .with_context(|| format!("writing {}", output.display()))?;
            println!(
                "tuned in {} iterations: f = {:.4} / {:.4} Hz, zeta = {:.5} / {:.5}; wrote {}",
                r.iterations,
                r.modes[0].frequency_hz,
                r.modes[1].frequency_hz,
                r.modes[0].damping_ratio,
                r.modes[1].damping_ratio,
                output.display()
            );
        }
        Command::Bench {
            beam,
            sim_s,
            segments,
            render_frames,
            compare_hours,
            json,
        } => {
            if !(compare_hours.is_finite() && compare_hours >= 0.0) {
                anyhow::bail!("--compare-hours must be >= 0, got {compare_hours}");
            }
            if !(sim_s.is_finite() && sim_s > 0.0) {
                anyhow::bail!("--sim-s must be a positive number of seconds, got {sim_s}");
            }
            let cfg = load(&beam, None)?;
            let mut report = twin::bench::run(&cfg, &segments, sim_s)?;
            if render_frames > 0 {
                twin::bench::add_render(&mut report, &cfg, render_frames);
            }
            if compare_hours > 0.0 {
                let dir =
                    std::env::temp_dir().join(format!("beamtwin-bench-{}", std::process::id()));
                let r = twin::bench::compare_bench(&dir, compare_hours);
                std::fs::remove_dir_all(&dir).ok();
                report.compare = Some(r?);
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!(
                    "{:>8} {:>12} {:>12} {:>10}",
                    "segments", "substep_s", "real_time_x", "tick_us"
                );
                for r in &report.runs {
                    println!(
                        "{:>8} {:>12} {:>12.2} {:>10.1}",
                        r.segments, r.substep_s, r.real_time_factor, r.tick_us
                    );
                }
                match (&report.render_adapter, &report.render_error) {
                    (Some(a), _) => println!(
                        "render 1280x720 on {a}: render {:.1} fps, encode {:.1} fps, render+encode {:.1} fps",
                        report.render_fps.unwrap_or(0.0),
                        report.encode_fps.unwrap_or(0.0),
                        report.render_encode_fps.unwrap_or(0.0)
                    ),
                    (None, Some(e)) => println!("render: not measured: {e}"),
                    _ => {}
                }
                if let Some(c) = &report.compare {
                    println!(
                        "compare of two {} h 500 Hz logs ({} samples each): {:.2} s (read {:.2} s, analyse {:.2} s, report {:.2} s)",
                        c.hours, c.samples, c.total_s, c.read_s, c.analyse_s, c.report_s
                    );
                }
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.is::<ThresholdsExceeded>() => {
            eprintln!("{e}");
            ExitCode::from(3)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
