//! `beamtwin sweep` end to end: sharded + merged equals unsharded byte for byte, any core
//! count gives the same rows, a killed sweep resumes, the outputs read outside Rust, bad plans
//! are refused naming the key, and the Slurm scripts.

use std::path::Path;

use anyhow::Result;
use beamtwin_tests::{
    assert_exit_1, beamtwin, beamtwin_json, beamtwin_ok, stderr, tmp_dir, write_file,
};

const PLAN: &str = "../assets/sweeps/ci_small.toml";

fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn sharded_and_merged_rows_equal_the_unsharded_run_on_any_core_count() -> Result<()> {
    let d = tmp_dir("sweep-shards");
    let whole = d.join("whole");
    let v = beamtwin_json(&format!("sweep {PLAN} --jobs 2 --json -o"), &[s(&whole)]);
    assert_eq!(v["runs_in_shard"].as_u64(), Some(12));
    assert_eq!(v["complete"].as_bool(), Some(true));
    let table = read(&whole.join("sweep.csv"));
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 13, "header + 12 rows");
    assert!(lines[0].starts_with("run,apf.delay_s,apf.gain_v_per_v,f2_scale,settling_time_s"));
    // One thread: the same bytes.
    let one = d.join("one");
    beamtwin_ok(&format!("sweep {PLAN} --jobs 1 --quiet -o"), &[s(&one)]);
    assert_eq!(read(&one.join("sweep.csv")), table, "--jobs 1 vs --jobs 2");
    // Four shards, merged: the same bytes, and the same summary.
    let mut shards = Vec::new();
    for k in 1..=4 {
        let sd = d.join(format!("shard-{k}"));
        let v = beamtwin_json(&format!("sweep {PLAN} --shard {k}/4 --json -o"), &[s(&sd)]);
        assert_eq!(v["runs_in_shard"].as_u64(), Some(3), "shard {k}");
        shards.push(sd);
    }
    let merged = d.join("merged");
    let mut args = vec!["sweep", "merge"];
    args.extend(shards.iter().map(|p| s(p)));
    args.extend(["-o", s(&merged)]);
    let o = beamtwin(&args)?;
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        read(&merged.join("sweep.csv")),
        table,
        "merged vs unsharded"
    );
    assert_eq!(
        read(&merged.join("summary.json")),
        read(&whole.join("summary.json"))
    );
    // A missing shard is refused.
    let o = beamtwin(&[
        "sweep",
        "merge",
        s(&shards[0]),
        s(&shards[1]),
        "-o",
        s(&d.join("m2")),
    ])?;
    assert_exit_1(&o, "missing");
    // The outputs: the summary, the maps and a self-contained report.
    let sum: serde_json::Value = serde_json::from_str(&read(&whole.join("summary.json")))?;
    assert_eq!(sum["rows"].as_u64(), Some(12));
    let cells = sum["map"]["cells"].as_array().expect("map cells");
    assert_eq!(cells.len(), 6, "delay × gain (2 × 3)");
    for png in [
        "map_settling_time.png",
        "map_stable_fraction.png",
        "map_settled_fraction.png",
    ] {
        let b = std::fs::read(whole.join(png))?;
        assert_eq!(&b[1..4], b"PNG", "{png}");
    }
    let html = read(&whole.join("report.html"));
    assert_eq!(html.matches("data:image/png;base64,").count(), 3);
    assert!(!html.contains("src=\"map_"), "no external pictures");
    Ok(())
}

#[test]
fn the_tables_read_in_python_with_the_plan_values_and_physical_metrics() -> Result<()> {
    let d = tmp_dir("sweep-python");
    beamtwin_ok(&format!("sweep {PLAN} --quiet -o"), &[s(&d)]);
    let script = r#"
import csv, math, sys
rows = list(csv.DictReader(open(sys.argv[1])))
assert len(rows) == 12, len(rows)
gains = sorted({float(r["apf.gain_v_per_v"]) for r in rows})
assert gains == [2.0, 6.0, 10.0], gains
assert sorted({float(r["f2_scale"]) for r in rows}) == [0.95, 1.05]
for r in rows:
    assert 0 < float(r["peak_dac_v"]) <= 5.0, r
    assert float(r["stable"]) in (0.0, 1.0)
# APF without its delay (delay 0) destabilises mode 2 at K_a >= 6 (the paper's point);
# with Δt = 28.8 ms it is stable.
def stable(g, dt):
    return [float(r["stable"]) for r in rows if float(r["apf.gain_v_per_v"]) == g and float(r["apf.delay_s"]) == dt]
assert stable(6.0, 0.0) == [0.0, 0.0], stable(6.0, 0.0)
assert stable(6.0, 0.0288) == [1.0, 1.0], stable(6.0, 0.0288)
# The Parquet table beside it (read by pyarrow, what pandas and polars use): the same columns
# and the same numbers, NaN where the CSV has NaN.
import pyarrow.parquet as pq
t = pq.read_table(sys.argv[2])
assert t.column_names == list(rows[0].keys()), (t.column_names, list(rows[0].keys()))
assert t.column("run").to_pylist() == [int(r["run"]) for r in rows]
for name in t.column_names[1:]:
    for a, r in zip(t.column(name).to_pylist(), rows):
        b = float(r[name])
        assert (math.isnan(a) and math.isnan(b)) or a == b, (name, a, b)
print("ok")
"#;
    let o = beamtwin_tests::python3()
        .args([
            "-c",
            script,
            s(&d.join("sweep.csv")),
            s(&d.join("sweep.parquet")),
        ])
        .output()?;
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    Ok(())
}

#[test]
fn a_killed_sweep_resumes_from_its_journal() -> Result<()> {
    let d = tmp_dir("sweep-resume");
    let full = d.join("full");
    beamtwin_ok(&format!("sweep {PLAN} --quiet -o"), &[s(&full)]);
    let table = read(&full.join("sweep.csv"));
    // A sweep killed after 5 runs, in the middle of writing the sixth: its journal holds five
    // rows (finished in any order) and a torn line.
    let part = d.join("part");
    std::fs::create_dir_all(&part)?;
    std::fs::copy(full.join("sweep.json"), part.join("sweep.json"))?;
    let mut lines: Vec<&str> = table.lines().collect();
    let header = lines.remove(0);
    let mut journal = format!("{header}\n");
    for l in [lines[7], lines[2], lines[11], lines[0], lines[5]] {
        journal += l;
        journal.push('\n');
    }
    journal += &lines[3][..10];
    std::fs::write(part.join("journal.csv"), journal)?;
    let v = beamtwin_json(&format!("sweep {PLAN} --json -o"), &[s(&part)]);
    assert_eq!(v["resumed"].as_u64(), Some(5));
    assert_eq!(v["ran"].as_u64(), Some(7));
    assert_eq!(read(&part.join("sweep.csv")), table);
    // An edited journal (a row whose axis values are not its run's) is refused on resume.
    let edited = d.join("edited");
    std::fs::create_dir_all(&edited)?;
    std::fs::copy(full.join("sweep.json"), edited.join("sweep.json"))?;
    let row = lines[5].replacen(",0.0,", ",0.5,", 1);
    assert_ne!(row, lines[5]);
    std::fs::write(edited.join("journal.csv"), format!("{header}\n{row}\n"))?;
    let o = beamtwin(&["sweep", PLAN, "-o", s(&edited)])?;
    assert_exit_1(&o, "not the plan's");
    // A folder that holds another plan's rows is refused.
    let other = write_file(
        &d,
        "other.toml",
        read(Path::new(PLAN)).replace("duration_s = 2.0", "duration_s = 1.0"),
    );
    let o = beamtwin(&["sweep", s(&other), "-o", s(&part)])?;
    assert_exit_1(&o, "another sweep");
    Ok(())
}

#[test]
fn bad_plans_are_refused_naming_the_key() -> Result<()> {
    let d = tmp_dir("sweep-bad");
    let base = read(Path::new(PLAN));
    // (what, text to replace, its replacement, the key the error must name)
    let cases = [
        (
            "unknown section",
            "[perturb]",
            "[extra]\nx = 1\n[perturb]",
            "`extra`",
        ),
        (
            "typo in a grid key",
            "apf.delay_s",
            "apf.delay",
            "grid.apf.delay",
        ),
        (
            "unknown perturbation",
            "f2_scale",
            "f9_scale",
            "perturb.f9_scale",
        ),
        (
            "a distribution without draws",
            "[0.95, 1.05]",
            "{ normal = [1.0, 0.02] }",
            "sweep.draws",
        ),
        (
            "a grid value the controller refuses",
            "[2.0, 6.0, 10.0]",
            "[2.0, -6.0]",
            "apf.gain_v_per_v",
        ),
        (
            "a negative run length",
            "duration_s = 2.0",
            "duration_s = -2.0",
            "sweep.duration_s",
        ),
        (
            "a frequency perturbation on rapier",
            "\"linear\"",
            "\"rapier\"",
            "perturb.f2_scale",
        ),
        (
            "steps not whole",
            "[2.0, 6.0, 10.0]",
            "{ from = 1, to = 3, steps = 2.5 }",
            "steps",
        ),
    ];
    for (what, from, to, key) in cases {
        assert!(base.contains(from), "{what}: the plan has no `{from}`");
        let p = write_file(&d, "plan.toml", base.replace(from, to));
        let o = beamtwin(&["sweep", s(&p), "-o", s(&d.join("out"))])?;
        assert_eq!(o.status.code(), Some(1), "{what}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(key),
            "{what}: want `{key}` in: {}",
            stderr(&o)
        );
        assert!(!stderr(&o).contains("panicked"), "{what}");
    }
    let o = beamtwin(&["sweep", PLAN, "--shard", "5/4", "-o", s(&d.join("out"))])?;
    assert_exit_1(&o, "--shard");
    let o = beamtwin(&["sweep", PLAN, "--jobs", "100000", "-o", s(&d.join("out"))])?;
    assert_exit_1(&o, "--jobs");
    // A folder holding the user's own files named like a sweep's outputs is not written over.
    let mine = d.join("mine");
    std::fs::create_dir_all(&mine)?;
    std::fs::write(mine.join("report.html"), "precious")?;
    let o = beamtwin(&["sweep", PLAN, "-o", s(&mine)])?;
    assert_exit_1(&o, "report.html");
    assert_eq!(read(&mine.join("report.html")), "precious");
    // A Slurm option with a newline would inject a line into the script.
    let o = beamtwin(&[
        "sweep",
        "slurm",
        PLAN,
        "-o",
        s(&d.join("sl")),
        "--array",
        "2",
        "--partition",
        "p\nrm -rf /",
    ])?;
    assert_exit_1(&o, "--partition");
    Ok(())
}

#[test]
fn slurm_writes_an_array_and_a_dependent_merge() -> Result<()> {
    let d = tmp_dir("sweep-slurm");
    let o = beamtwin(&[
        "sweep",
        "slurm",
        PLAN,
        "-o",
        s(&d),
        "--array",
        "3",
        "--cpus-per-task",
        "2",
    ])?;
    assert!(o.status.success(), "{}", stderr(&o));
    let a = read(&d.join("sweep.sbatch"));
    assert!(a.contains("#SBATCH --array=1-3"), "{a}");
    assert!(a.contains("#SBATCH --cpus-per-task=2"), "{a}");
    assert!(
        a.contains("--shard \"$SLURM_ARRAY_TASK_ID/3\" --jobs 2"),
        "{a}"
    );
    let m = read(&d.join("merge.sbatch"));
    for k in 1..=3 {
        assert!(m.contains(&format!("shard-{k}")), "{m}");
    }
    assert!(m.contains("sweep merge"), "{m}");
    // The scripts run as written: the array task's line, by hand, for shard 2 of 3.
    let line = a.lines().last().unwrap_or_default();
    let o = std::process::Command::new("bash")
        .args(["-c", line])
        .env("SLURM_ARRAY_TASK_ID", "2")
        .output()?;
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        read(&d.join("shard-2").join("journal.csv")).lines().count(),
        5,
        "header + 4 runs"
    );
    let o = beamtwin(&["sweep", "slurm", PLAN, "-o", s(&d), "--array", "13"])?;
    assert_eq!(o.status.code(), Some(1), "more tasks than runs");
    Ok(())
}

#[test]
fn ctrl_c_stops_a_sweep_with_its_rows_kept_and_the_rerun_finishes_it() -> Result<()> {
    let d = tmp_dir("sweep-sigint");
    let mc = read(Path::new("../assets/sweeps/mc_10000.toml"));
    let plan = write_file(&d, "mc.toml", mc.replace("draws = 10000", "draws = 400"));
    let whole = d.join("whole");
    beamtwin_ok("sweep --quiet", &[s(&plan), "-o", s(&whole)]);
    let part = d.join("part");
    let child = beamtwin_tests::beamtwin_command("sweep --quiet", &[s(&plan), "-o", s(&part)])?
        .stderr(std::process::Stdio::piped())
        .spawn()?;
    let journal = part.join("journal.csv");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&journal).map_or(0, |t| t.lines().count()) < 20 {
        assert!(t0.elapsed().as_secs() < 60, "the sweep wrote no rows");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let pid = child.id().to_string();
    std::process::Command::new("kill")
        .args(["-INT", &pid])
        .status()?;
    let out = child.wait_with_output()?;
    assert_exit_1(&out, "run the same command again");
    let kept = read(&journal).lines().count() - 1;
    assert!((19..400).contains(&kept), "{kept} rows kept");
    let v = beamtwin_json("sweep --json", &[s(&plan), "-o", s(&part)]);
    assert_eq!(v["resumed"].as_u64(), Some(kept as u64));
    assert_eq!(
        read(&part.join("sweep.csv")),
        read(&whole.join("sweep.csv"))
    );
    Ok(())
}

#[test]
fn lag_noise_and_seed_reach_the_linear_twins_runs() -> Result<()> {
    // Found by a hostile pass: on the linear twin the signal chain came from the shared model,
    // so lag, noise and the per-run noise seed did nothing. Four rigs: lag +0/+20 ms × noise
    // ×0/×1, and two draws of the same grid point.
    let d = tmp_dir("sweep-chain");
    let plan = write_file(
        &d,
        "chain.toml",
        "[sweep]\ncontroller = \"apf\"\nexcitation = \"tap:0.004\"\nduration_s = 3.0\nmodel = \"linear\"\n\
         [perturb]\nlag_delta_s = [0.0, 0.02]\nnoise_scale = [0.0, 1.0]\n",
    );
    beamtwin_ok("sweep --quiet", &[s(&plan), "-o", s(&d.join("out"))]);
    let rows: Vec<Vec<f64>> = read(&d.join("out").join("sweep.csv"))
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().expect("number")).collect())
        .collect();
    // Columns: run, lag_delta_s, noise_scale, settling, residual_v, rms_accel_v, …
    let rms = |lag: f64, noise: f64| {
        rows.iter()
            .find(|r| r[1] == lag && r[2] == noise)
            .map(|r| r[5])
            .expect("the row")
    };
    assert_ne!(rms(0.0, 0.0), rms(0.02, 0.0), "the lag changes the run");
    assert_ne!(rms(0.0, 0.0), rms(0.0, 1.0), "the noise changes the run");
    // Two draws of one grid point: each run has its own noise.
    let plan2 = write_file(
        &d,
        "draws.toml",
        "[sweep]\ncontroller = \"apf\"\nduration_s = 1.0\ndraws = 2\n[perturb]\nnoise_scale = { uniform = [1.0, 1.0] }\n",
    );
    beamtwin_ok("sweep --quiet", &[s(&plan2), "-o", s(&d.join("out2"))]);
    let t = read(&d.join("out2").join("sweep.csv"));
    let l: Vec<&str> = t.lines().collect();
    let tail = |x: &str| {
        x.split_once(',')
            .map(|p| p.1.to_string())
            .unwrap_or_default()
    };
    assert_ne!(tail(l[1]), tail(l[2]), "two draws, two noise sequences");
    Ok(())
}

/// A plan whose grid holds a value that JSON reads back one ulp off (0.9333333333333333 through
/// serde_json is 0.9333333333333332): the plan read back from `sweep.json` is not bit-equal to
/// the plan (#24 item 4).
fn lossy_plan(d: &Path) -> std::path::PathBuf {
    let text = read(Path::new(PLAN)).replace("[0.95, 1.05]", "[0.9333333333333333, 1.05]");
    write_file(d, "lossy.toml", text)
}

/// Whole rows of a journal or table (lines after the header that end in a newline).
fn whole_rows(text: &str) -> Vec<&str> {
    text.split_inclusive('\n')
        .skip(1)
        .filter(|l| l.ends_with('\n'))
        .collect()
}

#[test]
fn a_rerun_resumes_and_another_plan_is_refused_with_every_row_kept() -> Result<()> {
    // #24 item 4: a rerun of a finished sweep reran every run and deleted the journal, because
    // the plan read back from sweep.json compared unequal to the plan.
    let d = tmp_dir("sweep-rerun");
    let plan = lossy_plan(&d);
    let out = d.join("out");
    let v = beamtwin_json("sweep --json", &[s(&plan), "-o", s(&out)]);
    assert_eq!(v["ran"].as_u64(), Some(12));
    let journal = read(&out.join("journal.csv"));
    let table = read(&out.join("sweep.csv"));
    assert_eq!(whole_rows(&journal).len(), 12);
    let v = beamtwin_json("sweep --json", &[s(&plan), "-o", s(&out)]);
    assert_eq!(v["ran"].as_u64(), Some(0), "nothing rerun: {v}");
    assert_eq!(v["resumed"].as_u64(), Some(12));
    assert_eq!(read(&out.join("journal.csv")), journal, "the journal kept");
    assert_eq!(read(&out.join("sweep.csv")), table);
    // A plan that really differs: refused naming the folder and what differs; every file as it
    // was.
    let files = ["journal.csv", "sweep.csv", "sweep.json", "summary.json"];
    let before: Vec<String> = files.iter().map(|f| read(&out.join(f))).collect();
    let other = write_file(
        &d,
        "other.toml",
        read(&plan).replace("duration_s = 2.0", "duration_s = 1.0"),
    );
    let o = beamtwin(&["sweep", s(&other), "-o", s(&out)])?;
    assert_exit_1(&o, "another sweep");
    let e = stderr(&o);
    assert!(e.contains(s(&out)), "names the folder: {e}");
    assert!(
        e.contains("`duration_s = 1.0` here, `duration_s = 2.0` there"),
        "says what differs: {e}"
    );
    // Another shard of the same plan is another sweep too.
    let o = beamtwin(&["sweep", s(&plan), "--shard", "1/2", "-o", s(&out)])?;
    assert_exit_1(&o, "shard 1/2 here, 1/1 there");
    let after: Vec<String> = files.iter().map(|f| read(&out.join(f))).collect();
    assert_eq!(after, before, "nothing changed in the refused folder");
    // The journal of a folder whose table is gone still resumes (nothing rerun).
    std::fs::remove_file(out.join("sweep.csv"))?;
    let v = beamtwin_json("sweep --json", &[s(&plan), "-o", s(&out)]);
    assert_eq!(v["ran"].as_u64(), Some(0));
    assert_eq!(read(&out.join("sweep.csv")), table);
    // Merged shards of the lossy plan, merged again into the same folder: the same sweep.
    let (s1, s2, m) = (d.join("s1"), d.join("s2"), d.join("m"));
    beamtwin_ok("sweep --quiet --shard 1/2", &[s(&plan), "-o", s(&s1)]);
    beamtwin_ok("sweep --quiet --shard 2/2", &[s(&plan), "-o", s(&s2)]);
    for _ in 0..2 {
        beamtwin_ok("sweep merge", &[s(&s1), s(&s2), "-o", s(&m)]);
        assert_eq!(read(&m.join("sweep.csv")), table);
    }
    // A merged folder's rows (its table; it has no journal) are not taken over by another plan.
    let o = beamtwin(&["sweep", s(&other), "-o", s(&m)])?;
    assert_exit_1(&o, "sweep.csv");
    assert_eq!(read(&m.join("sweep.csv")), table);
    Ok(())
}

#[test]
fn an_empty_shard_says_it_holds_no_runs() -> Result<()> {
    // #24 item 14: an empty shard said "stable 0.0 %".
    let d = tmp_dir("sweep-empty-shard");
    let out = d.join("s13");
    let o = beamtwin_ok(&format!("sweep {PLAN} --shard 13/13 -o"), &[s(&out)]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(text.contains("shard 13/13 holds no runs"), "{text}");
    assert!(!text.contains('%'), "no fraction over no runs: {text}");
    let v = beamtwin_json(&format!("sweep {PLAN} --shard 13/13 --json -o"), &[s(&out)]);
    assert_eq!(v["runs_in_shard"].as_u64(), Some(0));
    assert!(v["stable_fraction"].is_null(), "{v}");
    assert!(v["settled_fraction"].is_null(), "{v}");
    let sum: serde_json::Value = serde_json::from_str(&read(&out.join("summary.json")))?;
    assert!(sum["stable_fraction"].is_null(), "{sum}");
    assert!(sum["settled_fraction"].is_null(), "{sum}");
    for c in sum["map"]["cells"].as_array().expect("map cells") {
        assert_eq!(c["runs"].as_u64(), Some(0));
        assert!(c["stable_fraction"].is_null(), "{c}");
    }
    let html = read(&out.join("report.html"));
    assert!(!html.contains("0.0 %"), "the report says no runs");
    assert!(html.contains("no runs"));
    // A shard with runs still gives its fractions.
    let v = beamtwin_json(
        &format!("sweep {PLAN} --shard 1/13 --json -o"),
        &[s(&d.join("s1"))],
    );
    assert_eq!(v["runs_in_shard"].as_u64(), Some(1));
    assert!(v["stable_fraction"].as_f64().is_some(), "{v}");
    Ok(())
}

/// A child killed (and reaped) when the test is done with it, pass or fail.
struct Reaped(std::process::Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn signal(child: &std::process::Child, sig: &str) -> Result<()> {
    let st = std::process::Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()?;
    anyhow::ensure!(st.success(), "kill {sig} failed");
    Ok(())
}

#[test]
fn a_sigkilled_sweep_keeps_its_rows_and_a_held_folder_is_refused_to_a_second_sweep() -> Result<()> {
    // #24 items 4 and 5: after a SIGKILL part-way, the rerun threw every row away (the plan read
    // back from sweep.json compared unequal); two sweeps into one folder at once both ran every
    // run and wedged the folder.
    let d = tmp_dir("sweep-sigkill");
    let mc = read(Path::new("../assets/sweeps/mc_10000.toml"))
        .replace("draws = 10000", "draws = 300")
        // A grid value JSON does not read back bit for bit.
        .replace(
            "actuator_gain_scale = { uniform = [0.8, 1.2] }",
            "actuator_gain_scale = [0.9333333333333333]",
        );
    assert!(mc.contains("[0.9333333333333333]"));
    let plan = write_file(&d, "mc.toml", mc);
    let whole = d.join("whole");
    beamtwin_ok("sweep --quiet", &[s(&plan), "-o", s(&whole)]);
    let table = read(&whole.join("sweep.csv"));
    let part = d.join("part");
    let mut child = Reaped(
        beamtwin_tests::beamtwin_command("sweep --quiet", &[s(&plan), "-o", s(&part)])?
            .stderr(std::process::Stdio::null())
            .spawn()?,
    );
    let journal = part.join("journal.csv");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&journal).map_or(0, |t| whole_rows(&t).len()) < 20 {
        assert!(t0.elapsed().as_secs() < 120, "the sweep wrote no rows");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    // Stopped, it holds the folder for certain while the others try.
    signal(&child.0, "-STOP")?;
    assert!(
        child.0.try_wait()?.is_none(),
        "the sweep finished before it could be stopped: give it more runs"
    );
    let o = beamtwin(&["sweep", s(&plan), "--quiet", "-o", s(&part)])?;
    assert_exit_1(&o, "another sweep");
    assert!(stderr(&o).contains(s(&part)), "{}", stderr(&o));
    // A merge does not read a folder a sweep is writing.
    let o = beamtwin(&["sweep", "merge", s(&part), "-o", s(&d.join("merged"))])?;
    assert_exit_1(&o, "still writing");
    signal(&child.0, "-KILL")?;
    let _ = child.0.wait()?;
    // What the kill left, and a torn line as a kill in the middle of a write leaves.
    let left = read(&journal);
    let kept = whole_rows(&left).len();
    assert!((20..300).contains(&kept), "{kept} rows kept");
    let left = if left.ends_with('\n') {
        left
    } else {
        left[..left.rfind('\n').map_or(0, |k| k + 1)].to_string()
    };
    let done: std::collections::HashSet<&str> = whole_rows(&left)
        .iter()
        .filter_map(|l| l.split(',').next())
        .collect();
    let undone = whole_rows(&table)
        .into_iter()
        .find(|l| !done.contains(l.split(',').next().unwrap_or_default()))
        .expect("a run not done");
    std::fs::write(&journal, format!("{left}{}", &undone[..undone.len() / 2]))?;
    let v = beamtwin_json("sweep --json", &[s(&plan), "-o", s(&part)]);
    assert_eq!(v["resumed"].as_u64(), Some(kept as u64), "{v}");
    assert_eq!(v["ran"].as_u64(), Some(300 - kept as u64), "{v}");
    let after = read(&journal);
    assert!(
        after.starts_with(&left),
        "the kept rows are kept as they were"
    );
    assert_eq!(whole_rows(&after).len(), 300, "every run once");
    assert_eq!(
        read(&part.join("sweep.csv")),
        table,
        "as an uninterrupted run"
    );
    // Unlocked again (the OS dropped the killed sweep's lock): a merge of the folder works.
    beamtwin_ok("sweep merge", &[s(&part), "-o", s(&d.join("merged"))]);
    assert_eq!(read(&d.join("merged").join("sweep.csv")), table);
    Ok(())
}

#[test]
fn every_perturbation_is_checked_against_its_range_at_load_naming_the_plans_key() -> Result<()> {
    // #24 item 12: uniform ranges were not checked, and an out-of-range list failed at run time
    // naming `delay_s` for `perturb.lag_delta_s`.
    let d = tmp_dir("sweep-ranges");
    let base = read(Path::new(PLAN));
    let f2 = "f2_scale = [0.95, 1.05]";
    assert!(base.contains(f2));
    // (the [perturb] line, the key the error must name)
    let cases = [
        ("lag_delta_s = [0.0, 0.8]", "perturb.lag_delta_s"),
        ("f2_scale = [0.95, 6.0]", "perturb.f2_scale"),
        ("noise_scale = [-1.0]", "perturb.noise_scale"),
        (
            "zeta_scale = { from = 1.0, to = 60.0, steps = 3 }",
            "perturb.zeta_scale",
        ),
        (
            "f2_scale = { uniform = [0.5, 6.0] }",
            "perturb.f2_scale.uniform",
        ),
        (
            "actuator_gain_scale = { uniform = [-0.5, 1.0] }",
            "perturb.actuator_gain_scale.uniform",
        ),
        (
            "lag_delta_s = { normal = [0.9, 0.01] }",
            "perturb.lag_delta_s.normal",
        ),
    ];
    for (line, key) in cases {
        let p = write_file(
            &d,
            "plan.toml",
            base.replace(f2, line)
                .replace("[sweep]", "[sweep]\ndraws = 4"),
        );
        let o = beamtwin(&["sweep", s(&p), "-o", s(&d.join("out"))])?;
        assert_exit_1(&o, key);
        let e = stderr(&o);
        assert!(e.contains("outside"), "{line}: {e}");
        assert!(!e.contains("delay_s"), "{line}: names the plan's key: {e}");
        assert!(!d.join("out").exists(), "{line}: refused before any run");
    }
    // The rig's own limit: its accelerometer lag plus lag_delta_s is at most a delay line's 1 s.
    let rig = write_file(
        &d,
        "slow.toml",
        read(Path::new("../assets/beams/qiu2009.toml")).replace("lag_s = 0.05907", "lag_s = 0.7"),
    );
    let p = write_file(&d, "lag.toml", base.replace(f2, "lag_delta_s = [0.0, 0.4]"));
    let o = beamtwin(&["sweep", s(&p), "--beam", s(&rig), "-o", s(&d.join("out"))])?;
    assert_exit_1(&o, "perturb.lag_delta_s");
    // In range on that rig: runs.
    let p = write_file(&d, "lag.toml", base.replace(f2, "lag_delta_s = [0.0, 0.2]"));
    beamtwin_ok(
        "sweep --quiet --beam",
        &[s(&rig), s(&p), "-o", s(&d.join("ok"))],
    );
    Ok(())
}
