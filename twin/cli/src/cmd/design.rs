//! `beamtwin design lqg`: an LQG (steady-state Kalman filter + LQR) on the twin's reduced plant,
//! written as a `state_space` controller file.

use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::args::{create_parent, non_negative, positive, print_json_or, refuse_overwrite, RigArg};
use twin::analysis::lqg::{design_lqg, Estimator, LqgSpec};

/// Design a controller on the twin.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    kind: Kind,
}

#[derive(clap::Subcommand)]
enum Kind {
    /// Steady-state Kalman filter + LQR on the reduced plant (the lag's delay states included),
    /// written as a `state_space` law.
    Lqg(LqgArgs),
}

/// `design lqg`.
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  beamtwin design lqg -o lqg.toml\n  beamtwin design lqg --beam my_rig.toml --q 400,100 --r 1 -o lqg.toml\n  beamtwin analyse --controller lqg.toml"
)]
struct LqgArgs {
    #[command(flatten)]
    rig: RigArg,
    /// Beam modes of the design plant (the lowest K band modes; those not weighted by --q are
    /// in it so the filter explains them instead of feeding them back).
    #[arg(long, default_value_t = 6)]
    modes: usize,
    /// The law's inputs: accel_v, pzt_sensor_v or both (comma-separated).
    #[arg(long, default_value = "accel_v")]
    sensors: String,
    /// Weights on each mode's tip velocity² (V² per (m/s)²), mode 1 first, comma-separated.
    #[arg(long, default_value = "200000,400000")]
    q: String,
    /// Weight on the command² (per V²).
    #[arg(long, default_value_t = 1.0, value_parser = positive)]
    r: f64,
    /// Tip-force process noise for the filter (N rms per tick).
    #[arg(long, default_value_t = 0.0003, value_parser = positive)]
    noise: f64,
    /// Fictitious process noise at the D/A for the filter (V rms per tick): robustness.
    #[arg(long, default_value_t = 1.0, value_parser = non_negative)]
    input_noise: f64,
    /// Scale on the rig's sensor noise (with quantisation) in the filter.
    #[arg(long, default_value_t = 1.0, value_parser = positive)]
    sensor_noise_scale: f64,
    /// Estimator: current (u[k] uses y[k], the loop's timing) or predictor.
    #[arg(long, default_value = "current")]
    estimator: String,
    /// The law's dac_limit_v.
    #[arg(long, default_value_t = 5.0, value_parser = positive)]
    dac_limit: f64,
    /// Robustness corners checked: frequency scale of modes 1 and 2 (±, 0–0.5).
    #[arg(long, default_value_t = 0.05, value_parser = crate::args::ranged(0.0, 0.5))]
    corner_f: f64,
    /// Robustness corners: the accelerometer lag's change (± s, 0–0.05).
    #[arg(long, default_value_t = 0.0025, value_parser = crate::args::ranged(0.0, 0.05))]
    corner_lag: f64,
    /// Robustness corners: the actuator gain's scale (±, 0–0.9: the gain stays positive).
    #[arg(long, default_value_t = 0.10, value_parser = crate::args::ranged(0.0, 0.9))]
    corner_gain: f64,
    /// The controller file to write (TOML).
    #[arg(short, long)]
    output: PathBuf,
    /// Print the design summary as JSON.
    #[arg(long)]
    json: bool,
}

/// Run it.
pub fn run(a: Args) -> Result<()> {
    match a.kind {
        Kind::Lqg(a) => lqg(a),
    }
}

fn lqg(a: LqgArgs) -> Result<()> {
    let q =
        a.q.split(',')
            .map(|s| {
                s.trim()
                    .parse::<f64>()
                    .map_err(|_| anyhow::anyhow!("invalid --q: `{}` is not a number", s.trim()))
            })
            .collect::<Result<Vec<_>>>()?;
    let estimator = match a.estimator.as_str() {
        "current" => Estimator::Current,
        "predictor" => Estimator::Predictor,
        other => anyhow::bail!("invalid --estimator: `{other}` (expected current or predictor)"),
    };
    if a.output.extension().and_then(|e| e.to_str()) != Some("toml") {
        anyhow::bail!(
            "invalid --output: {}: a controller file ends in .toml",
            a.output.display()
        );
    }
    refuse_overwrite(&a.output, "-o", a.rig.beam.as_deref())?;
    let cfg = a.rig.load()?;
    let spec = LqgSpec {
        modes: a.modes,
        sensors: a.sensors.split(',').map(|s| s.trim().to_string()).collect(),
        q,
        r: a.r,
        force_noise_n: a.noise,
        input_noise_v: a.input_noise,
        sensor_noise_scale: a.sensor_noise_scale,
        estimator,
        dac_limit_v: a.dac_limit,
    };
    let d = design_lqg(&cfg, &spec)?;
    let command: Vec<String> = std::env::args()
        .skip(1)
        .map(|s| if s.contains(' ') { format!("'{s}'") } else { s })
        .collect();
    let corners = twin::analysis::lqg::corners(&cfg, &d, a.corner_f, a.corner_lag, a.corner_gain)?;
    let stable = corners.iter().filter(|c| c.2 < 1.0).count();
    let worst = corners.iter().map(|c| c.2).fold(0.0, f64::max);
    let note = format!(
        "Robustness corners (f1, f2 x(1 +- {}), lag +- {} s, actuator gain x(1 +- {}), 16 rigs \
         on the linear twin): stable on {stable}/16, worst spectral radius {worst:.6}.",
        a.corner_f, a.corner_lag, a.corner_gain
    );
    let text = d.to_toml(
        &format!("beamtwin {}", command.join(" ")),
        std::slice::from_ref(&note),
    );
    create_parent(&a.output)?;
    std::fs::write(&a.output, text).with_context(|| format!("writing {}", a.output.display()))?;
    #[derive(serde::Serialize)]
    struct Summary<'a> {
        output: String,
        order: usize,
        band: &'a [twin::analysis::lqg::PredictedMode],
        closed_spectral_radius: f64,
        law_spectral_radius: f64,
        corners_stable: usize,
        corners_worst_spectral_radius: f64,
        /// The design plant and the Riccati equations' data, for an independent solver.
        riccati: Riccati,
    }
    #[derive(serde::Serialize)]
    struct Riccati {
        a: Vec<Vec<f64>>,
        b_u: Vec<Vec<f64>>,
        c: Vec<Vec<f64>>,
        q: Vec<Vec<f64>>,
        r: Vec<Vec<f64>>,
        g: Vec<Vec<f64>>,
        w: Vec<Vec<f64>>,
        v: Vec<Vec<f64>>,
        k: Vec<Vec<f64>>,
        m: Vec<Vec<f64>>,
    }
    use twin::analysis::plant::matrix_rows as rows;
    let s = Summary {
        output: a.output.display().to_string(),
        order: d.law_a.nrows(),
        band: &d.band,
        closed_spectral_radius: d.closed_spectral_radius,
        law_spectral_radius: d.law_spectral_radius,
        corners_stable: stable,
        corners_worst_spectral_radius: worst,
        riccati: Riccati {
            a: rows(&d.plant.a),
            b_u: rows(&d.plant.b.columns(0, 1).into_owned()),
            c: rows(&d.plant.c),
            q: rows(&d.q_weight),
            r: rows(&d.r_weight),
            g: rows(&d.noise_g),
            w: rows(&d.noise_w),
            v: rows(&d.noise_v),
            k: rows(&d.k),
            m: rows(&d.m),
        },
    };
    print_json_or(a.json, &s, || {
        let mut t = format!(
            "{}: state_space law of order {}; predicted closed loop (spectral radius {:.6}):\n",
            s.output, s.order, s.closed_spectral_radius
        );
        for l in d.band_table() {
            t += &format!("  {l}\n");
        }
        t + &note + "\n"
    })
}
