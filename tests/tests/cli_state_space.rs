//! `law = "state_space"` end to end (#25 items 1 and 4): matrices from NumPy's `np.savez`,
//! from `json.dump` and inline give the same commands, which equal NumPy stepping the same
//! matrices on the logged inputs; `analyse` covers it (an APF realised as A, B, C, D by hand in
//! NumPy has APF's closed-loop band); bad matrix files are refused naming the key; and a live
//! gain change is bumpless, on APF and on the state-space law.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Stdio};

use anyhow::Result;
use beamtwin_tests::{assert_exit_1, beamtwin_command, beamtwin_json, beamtwin_line, tmp_dir};

/// Run the tests' Python on `script` (with `args`); its stdout, which must be success.
fn python(script: &str, args: &[&str]) -> String {
    let out = beamtwin_tests::python3()
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "python: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A two-input, three-state law (stable, small enough never to reach the D/A limit), written
/// by NumPy as `law.npz` and `law.json` in `dir`; prints the inline TOML rows.
const WRITE_LAW: &str = r#"
import json, sys
import numpy as np
d = sys.argv[1]
A = np.array([[0.95, 0.05, 0.0], [-0.05, 0.9, 0.01], [0.0, 0.02, 0.7]])
B = np.array([[0.3, -0.1], [0.0, 0.2], [0.1, 0.05]])
C = np.array([[-0.4, 0.25, 0.1]])
D = np.array([[-0.05, 0.02]])
# A and B in Fortran order (as a transpose or MATLAB-born array is): the header says so.
np.savez(d + "/law.npz", A=np.asfortranarray(A), B=np.asfortranarray(B), C=C, D=D, Ts=0.002,
         inputs=np.array(["accel_v", "pzt_sensor_v"]))
json.dump({"A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "D": D.tolist(), "Ts": 0.002,
           "inputs": ["accel_v", "pzt_sensor_v"]}, open(d + "/law.json", "w"))
rows = lambda M: "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in r) + "]" for r in M) + "]"
print("a = %s\nb = %s\nc = %s\nd = %s" % (rows(A), rows(B), rows(C), rows(D)))
"#;

/// NumPy steps the law of `law.npz` on the inputs of `inputs.json`; prints the commands.
const STEP_LAW: &str = r#"
import json, sys
import numpy as np
m = np.load(sys.argv[1])
A, B, C, D, gain = m["A"], m["B"], m["C"], m["D"], float(sys.argv[3])
y = np.array(json.load(open(sys.argv[2])))
x = np.zeros(A.shape[0])
u = []
for k in range(len(y)):
    u.append(float(np.clip(gain * (C @ x + D @ y[k])[0], -5.0, 5.0)))
    x = A @ x + B @ y[k]
print(json.dumps(u))
"#;

const HEAD: &str = "law = \"state_space\"\ndac_limit_v = 5.0\n[state_space]\n";

/// NumPy stepping `d/law.npz` (gain 1.5) on the samples `back` logged: the commands it gives.
fn numpy_commands(d: &Path, back: &hw::log::RunLog) -> Result<Vec<f64>> {
    let y: Vec<[f64; 2]> = back
        .samples
        .iter()
        .map(|s| [s.accel_v, s.pzt_sensor_v])
        .collect();
    let inputs = beamtwin_tests::write_file(d, "inputs.json", serde_json::to_string(&y)?);
    let npz = d.join("law.npz");
    Ok(serde_json::from_str(&python(
        STEP_LAW,
        &[
            npz.to_str().expect("UTF-8"),
            inputs.to_str().expect("UTF-8"),
            "1.5",
        ],
    ))?)
}

fn commands(log: &Path) -> Result<Vec<f64>> {
    Ok(hw::log::read_log(log)?
        .commands
        .iter()
        .map(|c| c.dac_v)
        .collect())
}

fn simulate(dir: &Path, law: &Path, name: &str) -> std::path::PathBuf {
    let log = dir.join(name);
    beamtwin_tests::beamtwin_ok(
        "simulate --excite tap --duration 2 --seed 3 --controller",
        &[
            law.to_str().expect("UTF-8"),
            "-o",
            log.to_str().expect("UTF-8"),
        ],
    );
    log
}

#[test]
fn a_law_from_npz_json_and_inline_gives_the_same_commands_as_numpy_stepping_it() -> Result<()> {
    let d = tmp_dir("ss-formats");
    let inline = python(WRITE_LAW, &[d.to_str().expect("UTF-8")]);
    let gain = "gain = 1.5\nts_s = 0.002\n";
    let files = [
        ("npz.toml", format!("{HEAD}{gain}matrices = \"law.npz\"\n")),
        (
            "json.toml",
            format!("{HEAD}{gain}matrices = \"law.json\"\n"),
        ),
        (
            "inline.toml",
            format!("{HEAD}inputs = [\"accel_v\", \"pzt_sensor_v\"]\n{gain}{inline}"),
        ),
    ];
    let mut runs = Vec::new();
    for (name, text) in &files {
        let law = beamtwin_tests::write_file(&d, name, text);
        runs.push(simulate(&d, &law, &format!("{name}.mcap")));
    }
    let u = commands(&runs[0])?;
    assert!(u.iter().any(|v| v.abs() > 1e-3), "the law acts");
    for r in &runs[1..] {
        assert_eq!(commands(r)?, u, "{} vs the .npz law", r.display());
    }
    // NumPy on the logged inputs (the samples the law read): the same commands to 1e-9.
    let back = hw::log::read_log(&runs[0])?;
    let want = numpy_commands(&d, &back)?;
    assert_eq!(want.len(), u.len());
    let scale = u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (k, (a, b)) in u.iter().zip(&want).enumerate() {
        assert!(
            (a - b).abs() <= 1e-9 * scale,
            "tick {k}: beamtwin {a} vs NumPy {b}"
        );
    }
    // /controller/state carries the law's output (before the clamp) and its state norm.
    let st = &back.controller[10];
    assert!((st.output_v.expect("output_v") - u[10]).abs() <= 1e-12 * scale);
    assert!(st.state_norm.is_some());
    Ok(())
}

/// APF with a 14-sample delay and the paper's corners, realised by hand in NumPy: the delay
/// as a shift register, each Tustin low-pass as one state; K_a = 1 in C, D (the law's `gain`
/// is K_a). Written as `apf.npz`.
const APF_AS_SS: &str = r#"
import sys
import numpy as np
T, n = 0.002, 14
def lp(f):
    at = 2 * np.pi * f * T
    b0 = at / (2 + at); a1 = (at - 2) / (2 + at)
    return b0, b0 - a1 * b0, -a1          # y = b0 x + s, s' = (b1 - a1 b0) x - a1 s
N = n + 2
A = np.zeros((N, N)); B = np.zeros((N, 1)); C = np.zeros((1, N)); D = np.zeros((1, 1))
B[0, 0] = 1.0
for j in range(1, n):
    A[j, j - 1] = 1.0                      # x_j = y(k - j - 1) ... the register
(b0a, ga, pa), (b0b, gb, pb) = lp(35.0), lp(20.0)
# delayed sample z = x[n-1]; LP_a: ua = b0a z + sa; LP_b: ub = b0b ua + sb; u = -ub
A[n, n - 1] = ga; A[n, n] = pa
A[n + 1, n - 1] = gb * b0a; A[n + 1, n] = gb; A[n + 1, n + 1] = pb
C[0, n - 1] = -b0b * b0a; C[0, n] = -b0b; C[0, n + 1] = -1.0
np.savez(sys.argv[1] + "/apf.npz", A=A, B=B, C=C, D=D, Ts=T)
# The same law reading ["pzt_sensor_v", "accel_v"], the PZT column zero.
np.savez(sys.argv[1] + "/apf2.npz", A=A, B=np.hstack([np.zeros((N, 1)), B]), C=C,
         D=np.zeros((1, 2)), Ts=T, inputs=np.array(["pzt_sensor_v", "accel_v"]))
print(max(abs(np.linalg.eigvals(A))))
"#;

#[test]
fn analyse_covers_the_law_an_apf_in_state_space_form_has_apf_s_closed_loop_band() -> Result<()> {
    let d = tmp_dir("ss-analyse");
    let radius: f64 = python(APF_AS_SS, &[d.to_str().expect("UTF-8")])
        .trim()
        .parse()?;
    let ss = beamtwin_tests::write_file(
        &d,
        "apf_ss.toml",
        format!("{HEAD}inputs = [\"accel_v\"]\ngain = 6.0\nmatrices = \"apf.npz\"\n"),
    );
    let apf = beamtwin_tests::write_file(
        &d,
        "apf14.toml",
        "law = \"apf\"\ndac_limit_v = 5.0\n[apf]\ngain_v_per_v = 6.0\ndelay_s = 0.028\n\
         corner_a_hz = 35.0\ncorner_b_hz = 20.0\n",
    );
    let a = beamtwin_json(
        "analyse --json --controller",
        &[ss.to_str().expect("UTF-8")],
    );
    // Two inputs, the accelerometer second: the plant on both channels, the same loop.
    let two = beamtwin_tests::write_file(
        &d,
        "apf_two.toml",
        format!("{HEAD}gain = 6.0\nmatrices = \"apf2.npz\"\n"),
    );
    let a2 = beamtwin_json(
        "analyse --json --controller",
        &[two.to_str().expect("UTF-8")],
    );
    let b = beamtwin_json(
        "analyse --json --controller",
        &[apf.to_str().expect("UTF-8")],
    );
    assert_eq!(a["law"], "state-space");
    let (band_a, band_b) = (
        a["closed_loop_band"].as_array().expect("present"),
        b["closed_loop_band"].as_array().expect("present"),
    );
    assert!(band_a.len() >= 2 && band_a.len() == band_b.len(), "{a}");
    for (x, y) in band_a.iter().zip(band_b) {
        for k in ["hz", "damping_ratio"] {
            let (p, q) = (
                x[k].as_f64().expect("present"),
                y[k].as_f64().expect("present"),
            );
            assert!(
                (p - q).abs() <= 1e-6 * q.abs().max(1e-3),
                "{k}: {p} vs APF {q}"
            );
        }
    }
    assert_eq!(a["stable"], b["stable"]);
    let band_2 = a2["closed_loop_band"].as_array().expect("present");
    assert_eq!(band_2.len(), band_a.len());
    for (x, y) in band_2.iter().zip(band_a) {
        for k in ["hz", "damping_ratio"] {
            let (p, q) = (x[k].as_f64().expect("f"), y[k].as_f64().expect("f"));
            // The same spectrum in permuted, extended states: equal up to the eigen-solver's
            // own spread on this ~100-state non-normal matrix (a reordering of the states
            // alone moves ζ by up to 3e-4 relative; see the notes).
            assert!(
                (p - q).abs() <= 1e-3 * q.abs(),
                "two inputs, {k}: {p} vs {q}"
            );
        }
    }
    // An unstable controller is allowed, and said so (stderr and the table).
    let unstable = beamtwin_tests::write_file(
        &d,
        "unstable.toml",
        format!(
            "{HEAD}inputs = [\"accel_v\"]\nts_s = 0.002\na = [[1.01]]\nb = [[1.0]]\n\
             c = [[0.001]]\nd = [[0.0]]\n"
        ),
    );
    let o =
        beamtwin_tests::beamtwin_ok("analyse --controller", &[unstable.to_str().expect("UTF-8")]);
    beamtwin_tests::assert_contains_all(
        &beamtwin_tests::stderr(&o),
        &[
            "warning: state_space: the controller is unstable on its own",
            "1.010000",
        ],
    );
    beamtwin_tests::assert_contains_all(
        &String::from_utf8_lossy(&o.stdout),
        &["warning: the state-space controller is unstable on its own"],
    );
    let r = a["controller_spectral_radius"].as_f64().expect("present");
    assert!((r - radius).abs() < 1e-9, "{r} vs NumPy {radius}");
    // The stable range of `gain` is APF's K_a range (the same loop, gain for K_a), checked on
    // the gains both sweeps try.
    let sw = &a["state_space_gain_sweep"];
    let apf_sw = &b["apf_gain_sweep"];
    let gains = sw["gains_v_per_v"].as_array().expect("present");
    for (i, g) in gains.iter().enumerate() {
        let g = g.as_f64().expect("present");
        if let Some(j) = apf_sw["gains_v_per_v"]
            .as_array()
            .expect("present")
            .iter()
            .position(|h| (h.as_f64().expect("present") - g).abs() < 1e-9)
        {
            assert_eq!(sw["stable"][i], apf_sw["stable"][j], "gain {g}");
        }
    }
    // The table says the range and the controller's own radius.
    let o = beamtwin_tests::beamtwin_ok("analyse --controller", &[ss.to_str().expect("UTF-8")]);
    let t = String::from_utf8_lossy(&o.stdout);
    beamtwin_tests::assert_contains_all(&t, &["state-space gain sweep", "spectral radius of A"]);
    Ok(())
}

#[test]
fn bad_matrices_are_refused_naming_the_key_and_nothing_is_run() -> Result<()> {
    let d = tmp_dir("ss-bad");
    python(WRITE_LAW, &[d.to_str().expect("UTF-8")]);
    let gen = r#"
import json, sys
import numpy as np
d = sys.argv[1]
A = np.eye(2) * 0.5; B = np.ones((2, 1)); C = np.ones((1, 2)); D = np.zeros((1, 1))
nan = A.copy(); nan[1, 0] = np.nan
np.savez(d + "/nan.npz", A=nan, B=B, C=C, D=D, Ts=0.002)
np.savez(d + "/shape.npz", A=A, B=np.ones((3, 1)), C=C, D=D, Ts=0.002)
np.savez(d + "/ts.npz", A=A, B=B, C=C, D=D, Ts=0.001)
np.savez(d + "/noc.npz", A=A, B=B, D=D, Ts=0.002)
json.dump({"A": [[0.5, None], [0.0, 0.5]], "B": [1, 1], "C": [1, 1], "D": 0, "Ts": 0.002},
          open(d + "/null.json", "w"))
big = 500
json.dump({"A": np.eye(big).tolist(), "B": np.ones((big, 1)).tolist(),
           "C": np.ones((1, big)).tolist(), "D": 0, "Ts": 0.002}, open(d + "/order.json", "w"))
open(d + "/huge.json", "w").write(" " * 10_000_000)
"#;
    python(gen, &[d.to_str().expect("UTF-8")]);
    for (file, key, says) in [
        ("nan.npz", "state_space.a", "entry (1, 0) is NaN"),
        ("null.json", "state_space.a", "entry (0, 1) is NaN"),
        ("shape.npz", "state_space.b", "has 3 rows"),
        (
            "ts.npz",
            "state_space.ts_s",
            "0.001 s, the loop ticks every 0.002 s",
        ),
        ("noc.npz", "state_space.c", "has no C"),
        ("huge.json", "state_space.matrices", "read only up to 8 MiB"),
        ("order.json", "state_space.a", "order 500"),
        ("absent.npz", "state_space.matrices", "absent.npz"),
    ] {
        let law = beamtwin_tests::write_file(
            &d,
            &format!("{file}.toml"),
            format!("{HEAD}inputs = [\"accel_v\"]\nmatrices = \"{file}\"\n"),
        );
        let log = d.join(format!("{file}.mcap"));
        let o = beamtwin_line(
            "simulate --excite tap --duration 1 --controller",
            &[
                law.to_str().expect("UTF-8"),
                "-o",
                log.to_str().expect("UTF-8"),
            ],
        )?;
        assert_exit_1(&o, key);
        assert_exit_1(&o, says);
        assert!(!log.exists(), "{file}: nothing run, no log");
        let o = beamtwin_line("analyse --controller", &[law.to_str().expect("UTF-8")])?;
        assert_exit_1(&o, key);
    }
    // The TOML's Ts and the file's must agree; so must the inputs.
    for (extra, key) in [
        ("ts_s = 0.001\n", "state_space.ts_s"),
        ("", "state_space.inputs"),
    ] {
        let inputs = if extra.is_empty() {
            "inputs = [\"accel_v\"]\n"
        } else {
            "inputs = [\"accel_v\", \"pzt_sensor_v\"]\n"
        };
        let law = beamtwin_tests::write_file(
            &d,
            "disagree.toml",
            format!("{HEAD}{inputs}{extra}matrices = \"law.npz\"\n"),
        );
        let o = beamtwin_line("analyse --controller", &[law.to_str().expect("UTF-8")])?;
        assert_exit_1(&o, key);
    }
    Ok(())
}

/// Start `beamtwin LINE -o LOG` with a live view on a free port; the child and the port.
fn start_live(line: &str, log: &Path) -> Result<(Child, u16)> {
    let mut child = beamtwin_command(line, &["-o", log.to_str().expect("UTF-8")])?
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()?;
    let mut err = BufReader::new(child.stderr.take().expect("stderr"));
    let mut line = String::new();
    while !line.contains("live: ") {
        line.clear();
        if err.read_line(&mut line)? == 0 {
            anyhow::bail!("no live address on stderr");
        }
    }
    std::thread::spawn(move || for _ in err.lines() {});
    let port = beamtwin_tests::live_port_of(&line)
        .unwrap_or_else(|| panic!("no live address in `{line}`"));
    Ok((child, port))
}

/// A live gain change from `g0` to `g1` on `controller`, set at a peak of the reference run's
/// |u| near 2 s: from the tick it takes effect, for 50 ms, |u| never drops below half its value
/// just before the change — the law goes on from its state; before #25 it restarted from rest
/// and sat at 0 V for one delay — and the commands are the reference's scaled by g1/g0 (the
/// plant feels the change only after the 59 ms accelerometer lag). The log records the change.
fn bumpless(controller: &Path, g0: f64, g1: f64, tag: &str) -> Result<()> {
    let d = tmp_dir(tag);
    let line = format!(
        "simulate --excite tap --duration 3 --seed 5 --controller {}",
        controller.display()
    );
    let reference = d.join("ref.mcap");
    beamtwin_tests::beamtwin_ok(&line, &["-o", reference.to_str().expect("UTF-8")]);
    let back = hw::log::read_log(&reference)?;
    let (t, u0): (Vec<f64>, Vec<f64>) = back.commands.iter().map(|c| (c.t_s, c.dac_v)).unzip();
    // The largest |u| between 1.6 and 2.4 s; the change is set 10 ms before it.
    let peak = (0..t.len())
        .filter(|&k| t[k] > 1.6 && t[k] < 2.4)
        .max_by(|&a, &b| u0[a].abs().total_cmp(&u0[b].abs()))
        .expect("ticks");
    assert!(u0[peak].abs() > 0.05, "the law acts: {}", u0[peak]);
    let set = format!("{:.3}:gain:{g1}", t[peak] - 0.010);
    let log = d.join("live.mcap");
    let (mut child, port) = start_live(
        &format!("{line} --live 127.0.0.1:0 --live-wait-s 60 --live-control"),
        &log,
    )?;
    beamtwin_tests::live_client(port, 60, &[set.as_str()]);
    assert!(child.wait()?.success());
    let back = hw::log::read_log(&log)?;
    let u: Vec<f64> = back.commands.iter().map(|c| c.dac_v).collect();
    let actions = back.messages::<twin::train::OperatorAction>()?;
    assert_eq!(actions.len(), 1, "{actions:?}");
    assert!(actions[0].accepted, "{:?}", actions[0]);
    assert_eq!(actions[0].action, format!("set gain {g1}"));
    let k = u
        .iter()
        .zip(&u0)
        .position(|(a, b)| a != b)
        .expect("the change shows in the commands");
    assert!(t[k] > actions[0].t_s, "taken after its stamp");
    let before = u[k - 1].abs();
    let window = (0.050 / 0.002) as usize;
    for j in k..k + window {
        assert!(
            u[j].abs() >= 0.5 * before,
            "{tag}: |u| = {} at {} s, {before} just before the change at {} s",
            u[j].abs(),
            t[j],
            t[k]
        );
        // The D/A limit (5 V) clamps both.
        let want = (u0[j] * g1 / g0).clamp(-5.0, 5.0);
        assert!(
            (u[j] - want).abs() <= 1e-9 * before.max(1e-6),
            "{tag}: {} vs the reference ×{}: {want} at {} s",
            u[j],
            g1 / g0,
            t[j]
        );
    }
    Ok(())
}

#[test]
fn a_live_gain_change_is_bumpless_on_apf_and_on_a_state_space_law() -> Result<()> {
    let d = tmp_dir("ss-bumpless-laws");
    python(APF_AS_SS, &[d.to_str().expect("UTF-8")]);
    let apf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/controllers/apf.toml");
    bumpless(&apf, 6.0, 8.0, "bumpless-apf")?;
    let ss = beamtwin_tests::write_file(
        &d,
        "apf_ss.toml",
        format!("{HEAD}inputs = [\"accel_v\"]\ngain = 6.0\nmatrices = \"apf.npz\"\n"),
    );
    bumpless(&ss, 6.0, 8.0, "bumpless-ss")?;
    Ok(())
}

#[test]
fn a_sweep_of_the_state_space_gain_gives_the_rows_of_the_same_apf_sweep() -> Result<()> {
    // The hand-made state-space APF (matrices next to the plan) swept over `state_space.gain`
    // and APF (14-sample delay) swept over K_a: the same loop, so the same metrics per row.
    let d = tmp_dir("ss-sweep");
    python(APF_AS_SS, &[d.to_str().expect("UTF-8")]);
    beamtwin_tests::write_file(
        &d,
        "apf_ss.toml",
        format!("{HEAD}inputs = [\"accel_v\"]\ngain = 6.0\nmatrices = \"apf.npz\"\n"),
    );
    beamtwin_tests::write_file(
        &d,
        "apf14.toml",
        "law = \"apf\"\ndac_limit_v = 5.0\n[apf]\ngain_v_per_v = 6.0\ndelay_s = 0.028\n\
         corner_a_hz = 35.0\ncorner_b_hz = 20.0\n",
    );
    let mut tables = Vec::new();
    for (law, key) in [
        ("apf_ss.toml", "state_space.gain"),
        ("apf14.toml", "apf.gain_v_per_v"),
    ] {
        let plan = beamtwin_tests::write_file(
            &d,
            &format!("{law}.plan.toml"),
            format!(
                "[sweep]\nname = \"gain\"\ncontroller = \"{law}\"\nexcitation = \"tap:0.004\"\n\
                 duration_s = 1.0\nmodel = \"linear\"\nseed = 1\n[grid]\n\"{key}\" = [3.0, 6.0]\n"
            ),
        );
        let out = d.join(format!("{law}.out"));
        beamtwin_tests::beamtwin_ok(
            "sweep --quiet",
            &[
                plan.to_str().expect("UTF-8"),
                "-o",
                out.to_str().expect("UTF-8"),
            ],
        );
        tables.push(std::fs::read_to_string(out.join("sweep.csv"))?);
    }
    let rows = |t: &str| -> Vec<Vec<String>> {
        t.lines()
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect()
    };
    let (ss, apf) = (rows(&tables[0]), rows(&tables[1]));
    assert_eq!(ss.len(), 3, "{}", tables[0]);
    assert_eq!(ss[0][1], "state_space.gain");
    assert_eq!(ss.len(), apf.len());
    for (r, q) in ss[1..].iter().zip(&apf[1..]) {
        for (j, (a, b)) in r.iter().zip(q).enumerate() {
            let name = &ss[0][j];
            match (a.parse::<f64>(), b.parse::<f64>()) {
                (Ok(x), Ok(y)) if x.is_nan() && y.is_nan() => {}
                (Ok(x), Ok(y)) => assert!(
                    (x - y).abs() <= 1e-6 * y.abs().max(1e-9),
                    "{name}: {x} (state space) vs {y} (APF)"
                ),
                _ => assert_eq!(a, b, "{name}"),
            }
        }
    }
    Ok(())
}

#[test]
fn over_udp_against_the_emulator_the_law_from_npz_answers_numpy_on_the_rig_s_inputs() -> Result<()>
{
    // `run --backend udp://` (every backend builds the law through the one resolver): the rig
    // log's commands are NumPy stepping the same matrices on the samples the rig delivered.
    let d = tmp_dir("ss-udp");
    python(WRITE_LAW, &[d.to_str().expect("UTF-8")]);
    let law = beamtwin_tests::write_file(
        &d,
        "npz.toml",
        format!("{HEAD}gain = 1.5\nmatrices = \"law.npz\"\n"),
    );
    let (mut serve, addr, _lines) = beamtwin_tests::spawn_serve(&["--sessions", "1"]);
    let log = d.join("rig.mcap");
    beamtwin_tests::beamtwin_ok(
        "run --excite tap --duration 2 --controller",
        &[
            law.to_str().expect("UTF-8"),
            "--backend",
            &format!("udp://{addr}"),
            "-o",
            log.to_str().expect("UTF-8"),
        ],
    );
    serve.wait()?;
    let back = hw::log::read_log(&log)?;
    let u: Vec<f64> = back.commands.iter().map(|c| c.dac_v).collect();
    assert_eq!(u.len(), 1000);
    let want = numpy_commands(&d, &back)?;
    let scale = u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 1e-3, "the law acts over the link");
    for (k, (a, b)) in u.iter().zip(&want).enumerate() {
        assert!(
            (a - b).abs() <= 1e-9 * scale,
            "tick {k}: rig {a} vs NumPy {b}"
        );
    }
    Ok(())
}

#[test]
fn a_scripted_gain_change_in_training_is_bumpless_too() -> Result<()> {
    // `train --scenario tune_apf` (APF armed at 1 V/V after a tap): the same session with no
    // action and with `set gain 2` scripted just before a peak of |u|. From the tick the change
    // takes effect, for 50 ms, u is the unchanged session's ×2 and never below half its value
    // just before (before #25 the retuned law restarted from rest: 0 V for one delay).
    // Scripted actions act at their own time, so the change lands where it is set.
    let d = tmp_dir("ss-train-bumpless");
    let session = |script: &str, name: &str| -> Result<Vec<(f64, f64)>> {
        let s = beamtwin_tests::write_file(&d, &format!("{name}.txt"), script);
        let log = d.join(format!("{name}.mcap"));
        beamtwin_json(
            "train --scenario tune_apf --headless --json --script",
            &[
                s.to_str().expect("UTF-8"),
                "-o",
                log.to_str().expect("UTF-8"),
            ],
        );
        Ok(hw::log::read_log(&log)?
            .commands
            .iter()
            .map(|c| (c.t_s, c.dac_v))
            .collect())
    };
    let reference = session("# nothing\n", "ref")?;
    // A tick after which the unchanged session's |u| stays above 60 % of its value for 50 ms
    // (u of a tap rings at 2.5 and 15.7 Hz: a window must not hold a zero crossing of its own).
    let k0 = (250..reference.len() - 30)
        .find(|&k| {
            let v = reference[k - 1].1.abs();
            v > 0.1 && (k..k + 26).all(|j| reference[j].1.abs() >= 0.6 * v)
        })
        .expect("a steady stretch of u");
    let at = reference[k0].0 - 0.001;
    let changed = session(&format!("{at:.3} set gain 2\n"), "changed")?;
    let k = changed
        .iter()
        .zip(&reference)
        .position(|(a, b)| a.1 != b.1)
        .expect("the change shows");
    let before = changed[k - 1].1.abs();
    for j in k..k + 25 {
        let (t, u) = changed[j];
        assert!(
            u.abs() >= 0.5 * before,
            "|u| = {} at {t} s, {before} before",
            u.abs()
        );
        let want = (2.0 * reference[j].1).clamp(-5.0, 5.0);
        assert!((u - want).abs() <= 1e-9 * before, "{u} vs {want} at {t} s");
    }
    Ok(())
}

/// #25: a matrix file is a plan axis. The state-space APF swept over two matrix files — its
/// own, and the same law with C and D doubled — gives the rows of the same law swept over
/// `state_space.gain` = 3 and 6; the axis's column holds each file's index, and a file the axis
/// names that is not there is refused at load naming the axis.
#[test]
fn a_matrix_file_is_a_plan_axis() -> Result<()> {
    let d = tmp_dir("ss-sweep-files");
    python(APF_AS_SS, &[d.to_str().expect("UTF-8")]);
    python(
        r#"
import sys
import numpy as np
m = np.load(sys.argv[1] + "/apf.npz")
np.savez(sys.argv[1] + "/apf_x2.npz", A=m["A"], B=m["B"], C=2 * m["C"], D=2 * m["D"], Ts=0.002)
"#,
        &[d.to_str().expect("UTF-8")],
    );
    beamtwin_tests::write_file(
        &d,
        "apf_ss.toml",
        format!("{HEAD}inputs = [\"accel_v\"]\ngain = 3.0\nmatrices = \"apf.npz\"\n"),
    );
    let sweep = |name: &str, grid: &str| -> String {
        let plan = beamtwin_tests::write_file(
            &d,
            &format!("{name}.plan.toml"),
            format!(
                "[sweep]\nname = \"{name}\"\ncontroller = \"apf_ss.toml\"\nexcitation = \"tap:0.004\"\n\
                 duration_s = 1.0\nmodel = \"linear\"\nseed = 1\n[grid]\n{grid}\n"
            ),
        );
        let out = d.join(format!("{name}.out"));
        let o = beamtwin_line(
            "sweep --quiet",
            &[
                plan.to_str().expect("UTF-8"),
                "-o",
                out.to_str().expect("UTF-8"),
            ],
        )
        .expect("beamtwin runs");
        assert!(o.status.success(), "{}", beamtwin_tests::stderr(&o));
        std::fs::read_to_string(out.join("sweep.csv")).expect("sweep.csv")
    };
    let files = sweep(
        "files",
        "\"state_space.matrices\" = [\"apf.npz\", \"apf_x2.npz\"]",
    );
    let gains = sweep("gains", "\"state_space.gain\" = [3.0, 6.0]");
    let rows = |t: &str| -> Vec<Vec<String>> {
        t.lines()
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect()
    };
    let (f, g) = (rows(&files), rows(&gains));
    assert_eq!(f[0][1], "state_space.matrices", "{files}");
    let index = |r: &[String]| r[1].parse::<f64>().ok();
    assert_eq!(
        (index(&f[1]), index(&f[2])),
        (Some(0.0), Some(1.0)),
        "{files}"
    );
    assert_eq!(f.len(), g.len());
    for (r, q) in f[1..].iter().zip(&g[1..]) {
        for (j, (a, b)) in r.iter().zip(q).enumerate().skip(2) {
            match (a.parse::<f64>(), b.parse::<f64>()) {
                (Ok(x), Ok(y)) if x.is_nan() && y.is_nan() => {}
                (Ok(x), Ok(y)) => assert!(
                    (x - y).abs() <= 1e-9 * y.abs().max(1e-9),
                    "{}: {x} (files) vs {y} (gains)",
                    f[0][j]
                ),
                _ => assert_eq!(a, b, "{}", f[0][j]),
            }
        }
    }
    let plan = beamtwin_tests::write_file(
        &d,
        "missing.plan.toml",
        "[sweep]\ncontroller = \"apf_ss.toml\"\nduration_s = 1.0\nmodel = \"linear\"\n[grid]\n\"state_space.matrices\" = [\"apf.npz\", \"nope.npz\"]\n",
    );
    let o = beamtwin_line(
        "sweep --quiet",
        &[
            plan.to_str().expect("UTF-8"),
            "-o",
            d.join("missing.out").to_str().expect("UTF-8"),
        ],
    )?;
    assert_exit_1(&o, "grid.state_space.matrices");
    assert_exit_1(&o, "nope.npz");
    Ok(())
}
