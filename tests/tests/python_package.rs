//! The Python package (`python/`): its pytest (`python/tests`) on the extension module this
//! build made, with the tests' pinned Python (Gymnasium, pytest, the official `mcap` reader).
//!
//! `beamtwin-py` is a dev-dependency of this package only so that `cargo test --workspace`
//! builds its cdylib (`target/<profile>/deps/lib_beamtwin.so`) in the same build, with the same
//! features, as everything else; it is staged here as `beamtwin/_beamtwin.abi3.so` next to the
//! package's Python files — what `maturin develop` installs — so no second build of the
//! dependencies is paid. `pip install ./python` (maturin) builds the same crate for users.

use std::path::{Path, PathBuf};

use beamtwin_tests::{beamtwin_path, python3, tmp_dir};

/// The extension module cargo built beside this test executable.
fn extension_module() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let deps = exe.parent().expect("target/<profile>/deps");
    let name = format!(
        "{}_beamtwin{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    );
    let so = deps.join(&name);
    assert!(
        so.exists(),
        "{} not found: run the tests with `cargo test --workspace`, which builds beamtwin-py",
        so.display()
    );
    so
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("stage dir");
    for e in std::fs::read_dir(from).expect("python/beamtwin") {
        let p = e.expect("entry").path();
        if p.is_file() {
            std::fs::copy(&p, to.join(p.file_name().expect("name"))).expect("copy");
        }
    }
}

#[test]
fn the_python_package_passes_its_pytest() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let stage = tmp_dir("python-package");
    let pkg = stage.join("beamtwin");
    copy_dir(&root.join("python/beamtwin"), &pkg);
    std::fs::copy(extension_module(), pkg.join("_beamtwin.abi3.so")).expect("stage the module");
    let tests = root.join("python/tests");
    let out = python3()
        // Run from the stage, so `import beamtwin` finds the staged package, not python/beamtwin.
        .current_dir(&*stage)
        .env("PYTHONPATH", &*stage)
        .env(
            "BEAMTWIN_BIN",
            beamtwin_path().expect("the beamtwin binary"),
        )
        .env("BEAMTWIN_README", root.join("README.md"))
        .env("MPLBACKEND", "Agg")
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider", "-rA"])
        .arg(&tests)
        .output()
        .expect("python runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "pytest failed:\n{text}");
    // Every test ran and passed: none skipped or deselected.
    assert!(
        !text.contains("skipped") && text.contains(" passed"),
        "pytest:\n{text}"
    );
}

#[test]
fn maturin_reads_the_project_as_pip_would_and_its_source_distribution_holds_what_it_builds() {
    // `pip install ./python` is maturin's release build of the whole tree (minutes; checked by
    // hand, not in every test run). Here maturin reads the project as pip's build does and
    // packs its source distribution: a broken pyproject, module name or path dependency fails.
    // (maturin leaves the workspace's `[patch.crates-io]` engine, vendor/rapier3d-f64, out of
    // an sdist: build from the checkout, `pip install ./python`, not from an sdist.)
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = tmp_dir("python-sdist");
    let o = python3()
        .args(["-m", "maturin", "sdist", "--manifest-path"])
        .arg(root.join("python/Cargo.toml"))
        .arg("--out")
        .arg(&*out)
        .output()
        .expect("maturin runs");
    assert!(
        o.status.success(),
        "maturin sdist failed:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let sdist: Vec<PathBuf> = std::fs::read_dir(&*out)
        .expect("out")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".tar.gz"))
        .collect();
    assert_eq!(sdist.len(), 1, "{sdist:?}");
    let list = python3()
        .args([
            "-c",
            "import sys, tarfile; print('\\n'.join(tarfile.open(sys.argv[1]).getnames()))",
        ])
        .arg(&sdist[0])
        .output()
        .expect("python runs");
    let names = String::from_utf8_lossy(&list.stdout);
    for want in [
        "pyproject.toml",
        "beamtwin/__init__.py",
        "beamtwin/gym.py",
        "beamtwin/py.typed",
        "beamtwin/_beamtwin.pyi",
        "twin/src/runs/stepper.rs",
    ] {
        assert!(
            names.lines().any(|n| n.ends_with(want)),
            "the sdist has no {want}:\n{names}"
        );
    }
}
