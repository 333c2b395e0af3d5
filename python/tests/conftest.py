"""Shared fixtures: the `beamtwin` binary the Rust test harness built (BEAMTWIN_BIN), and logs
made with it. The package under test is the one on PYTHONPATH (tests/tests/python_package.rs
stages the extension module this build made)."""

import os
import subprocess
from pathlib import Path

import pytest


def _bin() -> str:
    b = os.environ.get("BEAMTWIN_BIN")
    if not b or not Path(b).exists():
        raise RuntimeError(
            "BEAMTWIN_BIN must name the beamtwin binary (cargo test --workspace --test python_package sets it)"
        )
    return b


@pytest.fixture(scope="session")
def beamtwin_bin() -> str:
    return _bin()


def simulate_cli(out: Path, *args: str) -> Path:
    """`beamtwin simulate ... -o out`; fails the test with the binary's stderr."""
    r = subprocess.run([_bin(), "simulate", *args, "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return out
