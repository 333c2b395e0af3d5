//! The second hostile pass (#24 items 6, 7, 9, 10, 11, 13, 14), as tables of cases driving the
//! binary: special files as inputs (a FIFO, `/dev/zero`), outputs over inputs (by another name
//! too), requests without a bound, values no rig gives, signals in every phase. Each refused
//! case must end with exit status 1 and a message naming the flag or key, no panic, within a
//! generous wall-clock limit (the child is killed and the test fails past it; nothing is timed),
//! and leave every file it was given as it was.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use beamtwin_tests::{beamtwin_ok, beamtwin_path, tmp_dir};
use hw::log::{DaqCommand, DaqSample, Recorder, RunMeta};

/// Past this a command is hung: killed, and the test fails.
const HUNG: Duration = Duration::from_secs(300);

/// A finished (or killed) command.
struct Done {
    status: ExitStatus,
    stdout: String,
    stderr: String,
}

/// Run `beamtwin ARGS` in `dir` (`{d}` in an argument is `dir`), stdout and stderr to files,
/// killed past [`HUNG`] (which fails the test, naming the command).
fn run_in(dir: &Path, args: &[String]) -> Done {
    run_with(dir, args, |_| {})
}

/// As [`run_in`], with `during(pid)` called once the child started (to signal it).
fn run_with(dir: &Path, args: &[String], during: impl FnOnce(u32)) -> Done {
    let out = dir.join(".stdout");
    let err = dir.join(".stderr");
    let mut child = Command::new(beamtwin_path().unwrap())
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .unwrap();
    during(child.id());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > HUNG {
            let _ = child.kill();
            let _ = child.wait();
            panic!("`beamtwin {}` hung: killed after {HUNG:?}", args.join(" "));
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let text = |p: &Path| String::from_utf8_lossy(&std::fs::read(p).unwrap()).into_owned();
    let done = Done {
        status,
        stdout: text(&out),
        stderr: text(&err),
    };
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_file(&err);
    done
}

/// Every regular file under `dir` (not the captured streams) and its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let m = std::fs::symlink_metadata(&p).unwrap();
            if m.is_dir() {
                todo.push(p);
            } else if m.is_file() && !p.to_string_lossy().contains("/.std") {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// One refused case: the command line (`{d}`: the case's folder) and what stderr must say.
struct Case {
    line: &'static str,
    says: &'static [&'static str],
}

/// Run each case in `dir`: exit 1, every `says` on stderr, no panic, a bounded error line,
/// and no file under `dir` changed.
fn refused(dir: &Path, cases: &[Case]) {
    let mut failures = Vec::new();
    for c in cases {
        let args: Vec<String> = c
            .line
            .split_whitespace()
            .map(|a| a.replace("{d}", &dir.display().to_string()))
            .collect();
        let before = snapshot(dir);
        let done = run_in(dir, &args);
        let after = snapshot(dir);
        let e = &done.stderr;
        let mut why = Vec::new();
        if done.status.code() != Some(1) {
            why.push(format!("exit {:?}", done.status));
        }
        for s in c.says {
            if !e.contains(s) {
                why.push(format!("no `{s}`"));
            }
        }
        if e.contains("panicked") || e.contains("RUST_BACKTRACE") {
            why.push("a panic".into());
        }
        if e.len() > 4000 {
            why.push(format!("{} bytes of error text", e.len()));
        }
        for (p, bytes) in &before {
            if after.get(p) != Some(bytes) {
                why.push(format!("{} changed", p.display()));
            }
        }
        if !why.is_empty() {
            failures.push(format!(
                "`beamtwin {}`: {}\n  stderr: {}",
                c.line,
                why.join("; "),
                e.chars().take(1500).collect::<String>()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn mkfifo(p: &Path) {
    let made = Command::new("mkfifo").arg(p).status().unwrap();
    assert!(made.success(), "mkfifo {}", p.display());
}

fn write(dir: &Path, name: &str, text: impl AsRef<[u8]>) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A CSV of `n` rows at 500 Hz, four columns.
fn csv(n: usize) -> String {
    let mut s = String::from("t,a,p,d\n");
    for k in 0..n {
        let t = k as f64 * 0.002;
        s += &format!(
            "{t},{},{},0\n",
            (16.0 * t).sin() * 0.1,
            (16.0 * t).cos() * 0.01
        );
    }
    s
}

const MAP: &str = "time=t,accel_v=a,pzt_v=p,dac_v=d";

/// A log written directly: `n` samples at `dt` (the `/run/meta` period), values from `f(k)`.
fn synthetic_log(
    path: &Path,
    n: usize,
    dt: f64,
    t: impl Fn(usize) -> f64,
    v: impl Fn(usize) -> f64,
) {
    let meta = RunMeta {
        beamtwin_version: "test".into(),
        backend: "synthetic".into(),
        law: "open-loop".into(),
        excitation: "tap".into(),
        sample_period_s: dt,
        seed: 0,
        rig_toml: String::new(),
        controller_toml: String::new(),
    };
    let mut r = Recorder::create(path, &meta).unwrap();
    for k in 0..n {
        r.sample(&DaqSample {
            t_s: t(k),
            accel_v: v(k),
            pzt_sensor_v: 0.3 * v(k) + 0.01 * (k as f64).cos(),
            tip_accel_mps2: None,
            tip_deflection_m: None,
            dac_held_v: None,
            device_seq: None,
        })
        .unwrap();
        r.command(&DaqCommand {
            t_s: t(k),
            dac_v: 0.0,
            amp_v: None,
            generator_v: None,
        })
        .unwrap();
    }
    r.finish().unwrap();
}

#[test]
fn special_files_as_inputs_are_refused_on_the_spot() {
    let d = tmp_dir("hostile-special");
    mkfifo(&d.join("fifo.toml"));
    write(&d, "data.csv", csv(600));
    write(
        &d,
        "plan.toml",
        "[sweep]\nname = \"x\"\ncontroller = \"apf\"\nexcitation = \"tap\"\nduration_s = 1.0\n\
         beam = \"fifo.toml\"\nmodel = \"linear\"\n[grid]\n\"apf.gain_v_per_v\" = [2.0]\n",
    );
    refused(
        &d,
        &[
            Case {
                line: "simulate --controller /dev/zero --duration 1 -o {d}/out.mcap",
                says: &["/dev/zero", "character device"],
            },
            Case {
                line: "modes --beam /dev/zero",
                says: &["--beam", "character device"],
            },
            Case {
                line: "simulate --beam {d} -o {d}/out.mcap",
                says: &["--beam", "folder"],
            },
            Case {
                line: "train --headless --no-debrief --script /dev/zero -o {d}/s.mcap",
                says: &["script", "character device"],
            },
            Case {
                line: "import /dev/zero --map time=t,accel_v=a,pzt_v=p -o {d}/i.mcap",
                says: &["/dev/zero", "character device"],
            },
            Case {
                line: "identify /dev/zero",
                says: &["/dev/zero", "character device"],
            },
            Case {
                line: "compare /dev/zero {d}",
                says: &["character device"],
            },
            Case {
                line: "render /dev/zero --still 0 -o {d}/x.png",
                says: &["/dev/zero", "character device"],
            },
            Case {
                line: "sweep plan.toml --quiet -o {d}/sw",
                says: &["sweep.beam", "fifo.toml", "sent nothing"],
            },
        ],
    );
}

#[test]
fn outputs_never_replace_an_input_by_any_name_nor_a_users_file() {
    let d = tmp_dir("hostile-outputs");
    std::fs::copy("../assets/controllers/apf.toml", d.join("my.toml")).unwrap();
    std::fs::hard_link(d.join("my.toml"), d.join("link.toml")).unwrap();
    std::fs::copy("../assets/beams/qiu2009.toml", d.join("b.toml")).unwrap();
    write(&d, "data.csv", csv(600));
    write(
        &d,
        "map.toml",
        "[map]\ntime = \"t\"\naccel_v = \"a\"\npzt_v = \"p\"\n",
    );
    let sc = std::fs::read_to_string("../assets/scenarios/tune_apf.toml")
        .unwrap()
        .replace("controller = \"apf\"", "controller = \"my.toml\"");
    write(&d, "sc.toml", sc);
    // A short log with the twin's shape, for render and for the report folders.
    let logs = tmp_dir("hostile-outputs-logs");
    let run = logs.join("run.mcap");
    beamtwin_ok(
        "simulate --model linear --excite tap:0.004 --duration 2 -o",
        &[run.to_str().unwrap()],
    );
    std::fs::copy(&run, d.join("run.mcap")).unwrap();
    std::fs::create_dir_all(d.join("cmp")).unwrap();
    write(&d, "cmp/report.md", "my own notes\n");
    std::fs::create_dir_all(d.join("id")).unwrap();
    write(&d, "id/identification.json", "{\"mine\": true}\n");
    refused(
        &d,
        &[
            Case {
                line: "simulate --controller my.toml --duration 1 -o my.toml",
                says: &["-o", "my.toml", "also an input"],
            },
            Case {
                line: "simulate --controller my.toml --duration 1 -o link.toml",
                says: &["link.toml", "also an input"],
            },
            Case {
                line: "simulate --controller ./my.toml --duration 1 -o {d}/./link.toml",
                says: &["also an input"],
            },
            Case {
                line: "import data.csv --map map.toml -o map.toml",
                says: &["map.toml", "also an input"],
            },
            Case {
                line: "render run.mcap --still 0.5 -o run.mcap",
                says: &["run.mcap", "also an input"],
            },
            Case {
                line: "render modes --beam b.toml --still 0.2 -o b.toml",
                says: &["b.toml", "also an input"],
            },
            Case {
                line: "train --headless --no-debrief --scenario sc.toml -o my.toml",
                says: &["my.toml", "also an input"],
            },
            Case {
                line: "train --headless --no-debrief --scenario sc.toml -o link.toml",
                says: &["link.toml", "also an input"],
            },
            Case {
                line: "tune --beam b.toml -o b.toml",
                says: &["-o", "b.toml"],
            },
            Case {
                line: "compare run.mcap run.mcap --out cmp",
                says: &["report.md", "not a file beamtwin wrote", "--out"],
            },
            Case {
                line: "identify run.mcap --out id",
                says: &["identification.json", "not a file beamtwin wrote", "--out"],
            },
        ],
    );
    // What beamtwin wrote into a folder it replaces on the next run.
    let o = run_in(
        &d,
        &["compare", "run.mcap", "run.mcap", "--out", "ours"].map(String::from),
    );
    assert!(o.status.success(), "{}", o.stderr);
    let again = run_in(
        &d,
        &["compare", "run.mcap", "run.mcap", "--out", "ours"].map(String::from),
    );
    assert!(again.status.success(), "{}", again.stderr);
    assert!(d.join("ours/report.md").is_file() && d.join("ours/time.png").is_file());
    // No temporary file is left behind anywhere.
    for p in snapshot(&d).keys() {
        assert!(
            !p.to_string_lossy().contains("beamtwin-tmp"),
            "{}",
            p.display()
        );
    }
}

#[test]
fn two_logs_of_one_name_get_two_pictures() {
    let d = tmp_dir("hostile-identify-names");
    for (sub, tap) in [("a", "tap:0.004"), ("b", "tap:0.006")] {
        std::fs::create_dir_all(d.join(sub)).unwrap();
        let p = d.join(sub).join("run.mcap");
        beamtwin_ok(
            &format!("simulate --model linear --excite {tap} --duration 12 -o"),
            &[p.to_str().unwrap()],
        );
    }
    let o = run_in(
        &d,
        &["identify", "a/run.mcap", "b/run.mcap", "--out", "out"].map(String::from),
    );
    assert!(o.status.success(), "{}", o.stderr);
    let a = std::fs::read(d.join("out/run_stabilisation.png")).unwrap();
    let b = std::fs::read(d.join("out/run_2_stabilisation.png")).unwrap();
    assert_ne!(a, b, "two logs, two different pictures");
    let md = std::fs::read_to_string(d.join("out/summary.md")).unwrap();
    assert!(md.contains("run_2_stabilisation.png"), "{md}");
}

#[test]
fn requests_without_a_bound_are_refused_naming_the_bound() {
    let d = tmp_dir("hostile-unbounded");
    // A sparse file of NUL bytes over the CSV cap, and one long line within it.
    let f = std::fs::File::create(d.join("huge.csv")).unwrap();
    f.set_len(80 << 20).unwrap();
    write(&d, "long.csv", format!("t,a,p\n{}\n", "7".repeat(1 << 20)));
    let mut rig = std::fs::read_to_string("../assets/beams/qiu2009.toml").unwrap();
    rig = rig
        .replace("segments = 20 ", "segments = 400 ")
        .replace("substeps = 2 ", "substeps = 1000 ");
    assert!(
        rig.contains("substeps = 1000"),
        "the rig file changed its layout"
    );
    write(&d, "heavy.toml", rig);
    let sc = std::fs::read_to_string("../assets/scenarios/tune_apf.toml")
        .unwrap()
        .replace("duration_s = 12.0", "duration_s = 1e7");
    write(&d, "long_sc.toml", sc);
    let logs = tmp_dir("hostile-unbounded-logs");
    let run = logs.join("run.mcap");
    beamtwin_ok(
        "simulate --model linear --duration 1 -o",
        &[run.to_str().unwrap()],
    );
    std::fs::copy(&run, d.join("run.mcap")).unwrap();
    refused(
        &d,
        &[
            Case {
                line: "import huge.csv --map time=t,accel_v=a,pzt_v=p -o {d}/i.mcap",
                says: &["huge.csv", "80 MiB", "64 MiB"],
            },
            Case {
                line: "import long.csv --map time=t,accel_v=a,pzt_v=p -o {d}/i.mcap",
                says: &["long.csv, line 2", "bytes long"],
            },
            Case {
                line: "simulate --duration 1e12 -o {d}/o.mcap",
                says: &["--duration", "at most 3600"],
            },
            Case {
                line: "bench --compare-hours 1e9",
                says: &["--compare-hours", "at most 4"],
            },
            Case {
                line: "train --headless --no-debrief --scenario long_sc.toml -o {d}/s.mcap",
                says: &["duration_s", "at most 3600"],
            },
            Case {
                line: "render run.mcap --speed 1e-12 -o {d}/frames",
                says: &["frames", "--speed", "54000"],
            },
            Case {
                line: "render modes --modes 1 --fps 1e-320 -o {d}/m.mp4",
                says: &["--fps", "[1, 240]", "got 1e-320"],
            },
            Case {
                line: "render modes --modes 1 --bitrate-bps 0 -o {d}/m.mp4",
                says: &["--bitrate-bps", "10000"],
            },
            Case {
                line: "design lqg --corner-gain 5 -o {d}/lqg.toml",
                says: &["--corner-gain", "[0, 0.9]"],
            },
            Case {
                line: "modes --beam heavy.toml",
                says: &["twin.substeps", "400 × 1000", "4000"],
            },
        ],
    );
    assert!(
        !d.join("frames").exists() || std::fs::read_dir(d.join("frames")).unwrap().count() == 0
    );
}

#[test]
fn values_no_rig_gives_are_refused_naming_flag_or_key() {
    let d = tmp_dir("hostile-values");
    let big = csv(600);
    let lines: Vec<&str> = big.lines().collect();
    let mut bad_dac = lines[..10].join("\n");
    bad_dac += "\n0.02,0.1,0.01,1e308\n";
    write(&d, "dac.csv", bad_dac);
    write(&d, "data.csv", csv(600));
    write(&d, "bad_cell.csv", "t,a,p\n0,1,2\n0.002,x,2\n0.004,1,2\n");
    write(
        &d,
        "map_exc.toml",
        "excitation = \"sine:99999\"\n[map]\ntime = \"t\"\naccel_v = \"a\"\npzt_v = \"p\"\n",
    );
    // Scenario taps: one too big, and several that add up.
    let base = std::fs::read_to_string("../assets/scenarios/tune_apf.toml").unwrap();
    let tap = |v: f64, at: f64| format!("\n[[events]]\nat_s = {at}\nkind = \"tap\"\nvalue = {v}\n");
    write(&d, "big_tap.toml", format!("{base}{}", tap(1.0, 2.0)));
    let many: String = (0..3).map(|k| tap(0.1, 1.0 + k as f64)).collect();
    write(&d, "many_taps.toml", format!("{base}{many}"));
    write(&d, "tap.txt", "1.0 tap 1.0\n");
    write(&d, "taps.txt", "1.0 tap 0.1\n2.0 tap 0.1\n3.0 tap 0.05\n");
    // A log whose time stamps are all equal, another of 1e300 V.
    synthetic_log(
        &d.join("flat_t.mcap"),
        2000,
        0.002,
        |_| 1.0,
        |k| (k as f64 * 0.06).sin(),
    );
    refused(
        &d,
        &[
            Case {
                line: "import dac.csv --map time=t,accel_v=a,pzt_v=p,dac_v=d -o {d}/i.mcap",
                says: &["dac.csv, line 11", "column `d`", "1000 V"],
            },
            Case {
                line: "import bad_cell.csv --map time=t,accel_v=a,pzt_v=p -o {d}/i.mcap",
                says: &["bad_cell.csv, line 3", "column `a`"],
            },
            Case {
                line: "import data.csv --map time=t,accel_v=a,pzt_v=p --excitation sine:99999 -o {d}/i.mcap",
                says: &["--excitation", "Nyquist"],
            },
            Case {
                line: "import data.csv --map time=t,accel_v=a,pzt_v=p --excitation sine:-16.41 -o {d}/i.mcap",
                says: &["--excitation", "sine:-16.41"],
            },
            Case {
                line: "import data.csv --map time=t,accel_v=a,pzt_v=p --excitation nan -o {d}/i.mcap",
                says: &["--excitation", "nan"],
            },
            Case {
                line: "import data.csv --map time=t,accel_v=a,pzt_v=p --excitation sine:0 -o {d}/i.mcap",
                says: &["--excitation", "> 0"],
            },
            Case {
                line: "import data.csv --map map_exc.toml -o {d}/i.mcap",
                says: &["excitation", "Nyquist"],
            },
            Case {
                line: "identify flat_t.mcap",
                says: &["time stamps"],
            },
            Case {
                line: "calibrate flat_t.mcap -o {d}/cal.toml",
                says: &["flat_t.mcap", "time stamps"],
            },
            Case {
                line: "train --headless --no-debrief --scenario big_tap.toml -o {d}/s.mcap",
                says: &["events[0].value", "(0, 0.1] N·s"],
            },
            Case {
                line: "train --headless --no-debrief --scenario many_taps.toml -o {d}/s.mcap",
                says: &["events[2].value", "add up", "0.2 N·s"],
            },
            Case {
                line: "train --headless --no-debrief --script tap.txt -o {d}/s.mcap",
                says: &["script line 1", "0.1"],
            },
            Case {
                line: "train --headless --no-debrief --script taps.txt -o {d}/s.mcap",
                says: &["script line 3", "add up"],
            },
            Case {
                line: "simulate --duration 0.0009 -o {d}/o.mcap",
                says: &["--duration", "shorter than one tick"],
            },
            Case {
                line: "bench --sim-s 1e-9",
                says: &["--sim-s", "shorter than one tick"],
            },
            Case {
                line: "run --backend comedi:///dev/comedi0 --duration 1 -o {d}/o.mcap",
                says: &["-p beamtwin --features comedi"],
            },
        ],
    );
    // What the tap bound allows, the beam takes: the whole 0.2 N·s at one instant, without
    // control, stays finite to the end of the session.
    let open_loop = base
        .replace("controller = \"apf\"", "controller = \"none\"")
        .replace("armed = true", "armed = false");
    write(
        &d,
        "two_taps.toml",
        format!("{open_loop}{}{}", tap(0.1, 2.0), tap(0.1, 2.0)),
    );
    let o = run_in(
        &d,
        &"train --headless --no-debrief --scenario two_taps.toml -o two.mcap"
            .split(' ')
            .map(String::from)
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", o.stderr);
    assert!(
        hw::log::read_log(&d.join("two.mcap"))
            .unwrap()
            .samples
            .len()
            > 1000
    );
    // The CSV error names the file and line, never "config key `csv`".
    let o = run_in(
        &d,
        &"import bad_cell.csv --map time=t,accel_v=a,pzt_v=p -o i.mcap"
            .split(' ')
            .map(String::from)
            .collect::<Vec<_>>(),
    );
    assert!(!o.stderr.contains("config key"), "{}", o.stderr);
}

#[test]
fn import_keeps_every_row_and_compare_stays_finite_on_huge_values() {
    let d = tmp_dir("hostile-rows");
    for n in [5, 7, 600, 1001] {
        write(&d, "data.csv", csv(n));
        let o = run_in(
            &d,
            &["import", "data.csv", "--map", MAP, "-o", "i.mcap"].map(String::from),
        );
        assert!(o.status.success(), "{}", o.stderr);
        let log = hw::log::read_log(&d.join("i.mcap")).unwrap();
        assert_eq!(log.samples.len(), n, "{n} rows");
        let last = log.samples.last().unwrap();
        assert!(
            (last.t_s - (n - 1) as f64 * 0.002).abs() < 1e-9,
            "{}",
            last.t_s
        );
    }
    let f = |k: usize| 1e300 * (k as f64 * 0.05).sin();
    synthetic_log(&d.join("a.mcap"), 3000, 0.002, |k| k as f64 * 0.002, f);
    synthetic_log(
        &d.join("b.mcap"),
        3000,
        0.002,
        |k| k as f64 * 0.002,
        |k| 0.9 * f(k),
    );
    let o = run_in(
        &d,
        &["compare", "a.mcap", "b.mcap", "--align", "none", "--json"].map(String::from),
    );
    assert!(o.status.success(), "{}", o.stderr);
    let v: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    let nrmse = v["channels"][0]["nrmse"].as_f64();
    // B = 0.9 A: NRMSE = |0.9 − 1| · rms(A) / std(A) = 0.1 (A has about zero mean).
    assert!(
        nrmse.is_some_and(|x| (x - 0.1).abs() < 0.01),
        "accel NRMSE {nrmse:?}: {}",
        v["channels"][0]
    );
}

/// Wait until `p` exists (the run's log is created inside its run phase), at most [`HUNG`].
fn wait_for(p: &Path) {
    beamtwin_tests::wait_for_file(p, HUNG, "the run's log");
}

fn sigterm(pid: u32) {
    use nix::sys::signal::{kill, Signal};
    kill(nix::unistd::Pid::from_raw(pid as i32), Signal::SIGTERM).unwrap();
}

#[test]
fn sigterm_ends_a_command_in_any_phase_and_a_run_cleanly() {
    use std::os::unix::process::ExitStatusExt;
    let d = tmp_dir("hostile-sigterm");
    // Outside a run phase (tuning a 400-segment rig before the run): the process ends as
    // killed by SIGTERM, with no log written.
    let mut rig = std::fs::read_to_string("../assets/beams/qiu2009.toml").unwrap();
    rig = rig.replace("segments = 20 ", "segments = 400 ");
    write(&d, "big.toml", rig);
    let args: Vec<String> = "simulate --beam big.toml --duration 3600 -o early.mcap"
        .split(' ')
        .map(String::from)
        .collect();
    let o = run_with(&d, &args, |pid| {
        std::thread::sleep(Duration::from_millis(300));
        sigterm(pid);
    });
    assert_eq!(o.status.signal(), Some(15), "{:?}: {}", o.status, o.stderr);
    assert!(!d.join("early.mcap").exists());
    // In a run's loop: it stops at the next tick, 0 V, log finalised, exit 0.
    let log = d.join("run.mcap");
    let args: Vec<String> = "simulate --model linear --duration 3600 -o run.mcap"
        .split(' ')
        .map(String::from)
        .collect();
    let log2 = log.clone();
    let o = run_with(&d, &args, move |pid| {
        wait_for(&log2);
        std::thread::sleep(Duration::from_millis(300));
        sigterm(pid);
    });
    assert!(o.status.success(), "{:?}: {}", o.status, o.stderr);
    assert!(o.stderr.contains("stopped early"), "{}", o.stderr);
    let back = hw::log::read_log(&log).unwrap();
    assert!(!back.samples.is_empty());
}

#[test]
fn train_headless_stops_on_sigterm_with_its_log_finalised() {
    let d = tmp_dir("hostile-train-term");
    let sc = std::fs::read_to_string("../assets/scenarios/tune_apf.toml")
        .unwrap()
        .replace("duration_s = 12.0", "duration_s = 3600.0");
    write(&d, "long.toml", sc);
    let log = d.join("s.mcap");
    let args: Vec<String> = "train --headless --no-debrief --scenario long.toml -o s.mcap"
        .split(' ')
        .map(String::from)
        .collect();
    let log2 = log.clone();
    let o = run_with(&d, &args, move |pid| {
        wait_for(&log2);
        std::thread::sleep(Duration::from_millis(500));
        sigterm(pid);
    });
    assert_eq!(o.status.code(), Some(1), "{}", o.stderr);
    assert!(o.stderr.contains("stopped by a signal"), "{}", o.stderr);
    // Readable whole (not a truncated prefix).
    let back = hw::log::read_log(&log).unwrap();
    assert!(back.samples.len() > 10);
}

#[test]
fn soak_expects_the_devices_refuse_rate_limit() {
    let v =
        beamtwin_tests::beamtwin_json("soak --duration-s 3 --attacker-rate-hz 1000 --json", &[]);
    let checks = v["checks"].as_array().unwrap();
    let busy = checks
        .iter()
        .find(|c| c["what"].as_str().unwrap().starts_with("busy answers"))
        .unwrap();
    assert!(
        busy["what"].as_str().unwrap().contains("rate limit"),
        "{busy}"
    );
    assert_eq!(
        v["passed"],
        true,
        "{}",
        serde_json::to_string_pretty(&v).unwrap()
    );
    // The HELLOs (a quarter of 1000/s) far exceed the device's 20 answers per second.
    assert!(
        v["attacker"]["hellos"].as_u64().unwrap()
            > 2 * v["attacker"]["busy_answers"].as_u64().unwrap()
    );
}

/// The second hostile pass (#24): links planted in an output folder are replaced, never written
/// through — `render LOG -o DIR` onto its own log through a hard or symbolic link named like a
/// frame, a sweep rerun onto its own plan through a link named like its report — and a
/// state-space law whose entries no design reaches is refused at load (a D of 1e308 made
/// `analyse` spin).
#[test]
fn links_in_output_folders_are_replaced_and_huge_law_entries_refused() {
    let d = tmp_dir("hostile-links");
    let log = d.join("vict.mcap");
    beamtwin_ok(
        "simulate --excite tap --duration 0.5 -o",
        &[log.to_str().unwrap()],
    );
    let before = std::fs::read(&log).unwrap();
    let frames = d.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    std::fs::hard_link(&log, frames.join("frame_00002.png")).unwrap();
    std::os::unix::fs::symlink(&log, frames.join("frame_00001.png")).unwrap();
    let r = run_in(
        &d,
        &[
            "render".into(),
            "vict.mcap".into(),
            "-o".into(),
            "frames".into(),
            "--duration".into(),
            "0.2".into(),
            "--width".into(),
            "64".into(),
            "--height".into(),
            "64".into(),
            "--quiet".into(),
        ],
    );
    assert!(r.status.success(), "{}", r.stderr);
    assert_eq!(
        std::fs::read(&log).unwrap(),
        before,
        "the log was written through a link"
    );
    assert!(std::fs::read(frames.join("frame_00002.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));

    let plan = write(
        &d,
        "plan.toml",
        "[sweep]\ncontroller = \"apf\"\nexcitation = \"tap:0.004\"\nduration_s = 0.5\n\
         model = \"linear\"\n[grid]\n\"apf.gain_v_per_v\" = [3.0, 6.0]\n",
    );
    let plan_text = std::fs::read(&plan).unwrap();
    let sweep = || {
        run_in(
            &d,
            &[
                "sweep".into(),
                "plan.toml".into(),
                "-o".into(),
                "sw".into(),
                "--quiet".into(),
            ],
        )
    };
    let r = sweep();
    assert!(r.status.success(), "{}", r.stderr);
    std::fs::remove_file(d.join("sw/report.html")).unwrap();
    std::fs::hard_link(&plan, d.join("sw/report.html")).unwrap();
    std::fs::remove_file(d.join("sw/summary.json")).unwrap();
    std::os::unix::fs::symlink(&plan, d.join("sw/summary.json")).unwrap();
    let r = sweep();
    assert_eq!(std::fs::read(&plan).unwrap(), plan_text, "{}", r.stderr);
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);

    let law = write(
        &d,
        "huge.toml",
        "law = \"state_space\"\ndac_limit_v = 5.0\n[state_space]\ninputs = [\"accel_v\"]\n\
         ts_s = 0.002\na = [[0.5]]\nb = [[1.0]]\nc = [[1.0]]\nd = [[1e308]]\n",
    );
    let r = run_in(
        &d,
        &[
            "analyse".into(),
            "--controller".into(),
            law.to_str().unwrap().into(),
        ],
    );
    assert_eq!(r.status.code(), Some(1), "{}", r.stderr);
    assert!(r.stderr.contains("state_space.d"), "{}", r.stderr);
}

/// The second hostile pass (#24): an error that quotes a file's text (a training script's line
/// holding `ESC [2J`, a right-to-left override) prints it escaped, never raw to the terminal.
#[test]
fn error_text_quoting_a_file_is_printed_escaped() {
    let d = tmp_dir("hostile-escape");
    write(&d, "bad.txt", "1.0 \u{1b}[2Jtap\u{202e}\n");
    let r = run_in(
        &d,
        &[
            "train".into(),
            "--scenario".into(),
            "tune_apf".into(),
            "--headless".into(),
            "--no-debrief".into(),
            "--script".into(),
            "bad.txt".into(),
        ],
    );
    assert_eq!(r.status.code(), Some(1), "{}", r.stderr);
    assert!(!r.stderr.contains('\u{1b}'), "{:?}", r.stderr);
    assert!(!r.stderr.contains('\u{202e}'), "{:?}", r.stderr);
    assert!(
        r.stderr.contains("bad.txt") || r.stderr.contains("line 1"),
        "{}",
        r.stderr
    );
}

/// Feed the FIFO at `p` from a thread: `text` once, or (with `endless`) without end until the
/// reader goes away. The writer's open blocks until a reader opens the FIFO.
fn feed_fifo(p: &Path, text: &'static [u8], endless: bool) -> std::thread::JoinHandle<()> {
    use std::io::Write;
    let p = p.to_path_buf();
    std::thread::spawn(move || {
        let Ok(mut f) = std::fs::OpenOptions::new().write(true).open(&p) else {
            return;
        };
        while f.write_all(text).is_ok() && endless {}
    })
}

#[test]
fn pipes_as_inputs_are_read_to_their_end_within_the_cap_and_a_silent_one_is_an_error() {
    let d = tmp_dir("hostile-pipes");
    // What `--script <(echo "6.6 estop")` gives: a pipe with a writer. It is read and run.
    let script = d.join("script.fifo");
    mkfifo(&script);
    let writer = feed_fifo(&script, b"6.6 estop\n", false);
    let done = run_in(
        &d,
        &[
            "train".into(),
            "--headless".into(),
            "--no-debrief".into(),
            "--script".into(),
            script.display().to_string(),
            "-o".into(),
            d.join("s.mcap").display().to_string(),
        ],
    );
    writer.join().unwrap();
    assert_eq!(done.status.code(), Some(0), "{}", done.stderr);
    assert!(
        done.stdout.contains("estop") || done.stderr.contains("estop"),
        "the script's e-stop is not in the run's account:\n{}\n{}",
        done.stdout,
        done.stderr
    );
    // A pipe that never ends is cut off at the kind's cap (1 MiB of TOML), named.
    let endless = d.join("endless.toml");
    mkfifo(&endless);
    let writer = feed_fifo(&endless, b"# a comment line that goes on and on\n", true);
    let done = run_in(
        &d,
        &["modes".into(), "--beam".into(), "endless.toml".into()],
    );
    writer.join().unwrap();
    assert_eq!(done.status.code(), Some(1), "{}", done.stderr);
    assert!(
        done.stderr.contains("endless.toml") && done.stderr.contains("grew past 1 MiB"),
        "{}",
        done.stderr
    );
    // A FIFO nobody writes to: an error after the stated silence, not a hang.
    mkfifo(&d.join("silent.key"));
    std::fs::set_permissions(
        d.join("silent.key"),
        std::os::unix::fs::PermissionsExt::from_mode(0o600),
    )
    .unwrap();
    let done = run_in(
        &d,
        &[
            "run".into(),
            "--backend".into(),
            "udp://127.0.0.1:9".into(),
            "--key-file".into(),
            "silent.key".into(),
            "--duration".into(),
            "1".into(),
            "-o".into(),
            d.join("out.mcap").display().to_string(),
        ],
    );
    assert_eq!(done.status.code(), Some(1), "{}", done.stderr);
    assert!(
        done.stderr.contains("--key-file")
            && done.stderr.contains("silent.key")
            && done.stderr.contains("sent nothing for 10.0 s"),
        "{}",
        done.stderr
    );
}
