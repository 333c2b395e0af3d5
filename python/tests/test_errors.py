"""Bad input from Python raises an exception saying why; nothing panics across the boundary (a
Rust panic would surface as pyo3's PanicException, a BaseException these checks do not catch)."""

import math

import numpy as np
import pytest

import beamtwin
from beamtwin import BeamtwinError


@pytest.fixture
def twin():
    return beamtwin.Twin(model="linear", excite="tap")


@pytest.mark.parametrize(
    "make,needle",
    [
        (lambda: beamtwin.Twin(model="spring"), "model"),
        (lambda: beamtwin.Twin(model="linear:0"), "model"),
        (lambda: beamtwin.Twin(excite="thump"), "thump"),
        (lambda: beamtwin.Twin(excite="tap:99"), "tap"),
        (lambda: beamtwin.Twin(segments=0), "segments"),
        (lambda: beamtwin.Twin(rig="/no/such/rig.toml"), "/no/such/rig.toml"),
        (lambda: beamtwin.Law("no_such_law"), "no_such_law"),
        (lambda: beamtwin.Law("/no/such/law.toml"), "/no/such/law.toml"),
        (lambda: beamtwin.Law("none"), "spec"),
        (lambda: beamtwin.Law("apf", tick_s=-1.0), "tick_s"),
        (lambda: beamtwin.read_log("/no/such/run.mcap"), "/no/such/run.mcap"),
        (lambda: beamtwin.simulate(controller="apf", duration_s=math.nan), "duration_s"),
        (lambda: beamtwin.simulate(excite="sine"), "sine"),
        (lambda: beamtwin.modes(rig="/no/such/rig.toml"), "/no/such/rig.toml"),
    ],
)
def test_a_bad_argument_raises_naming_it(make, needle):
    with pytest.raises(BeamtwinError, match=None) as e:
        make()
    assert needle in str(e.value)


def test_a_non_finite_command_is_refused_by_name_and_nothing_moves(twin):
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(BeamtwinError, match="dac_v"):
            twin.step(bad)
    with pytest.raises(BeamtwinError, match="tip_force_n"):
        twin.step(0.0, math.nan)
    assert twin.ticks == 0
    with pytest.raises(BeamtwinError, match="dac_v"):
        twin.step_many(np.array([0.0, 0.1, math.nan, 0.2]))
    assert twin.ticks == 2, "the ticks before the bad command ran"


def test_wrong_arrays_raise(twin):
    with pytest.raises(TypeError):
        twin.step_many(np.zeros((3, 2)))
    with pytest.raises(TypeError):
        twin.step_many([0.0, 1.0])
    with pytest.raises(TypeError):
        twin.step_many(np.zeros(3, dtype=np.int64))
    with pytest.raises(BeamtwinError, match="tip_force_n"):
        twin.step_many(np.zeros(3), np.zeros(4))
    with pytest.raises(TypeError):
        twin.step("one volt")
    assert twin.ticks == 0


def test_a_law_refuses_a_sample_without_its_channel_or_a_nan():
    law = beamtwin.Law("apf")
    with pytest.raises(BeamtwinError, match="accel_v"):
        law.step({"pzt_sensor_v": 0.0})
    with pytest.raises(BeamtwinError, match="accel_v"):
        law.step({"accel_v": math.nan})
    with pytest.raises(BeamtwinError, match="accel_v"):
        law.step({"accel_v": "high"})
    assert law.step({"accel_v": 0.0}) == 0.0


def test_linearize_names_a_bad_channel_or_mode_count(twin):
    with pytest.raises(BeamtwinError, match="outputs"):
        twin.linearize(outputs="accel_v,strain")
    with pytest.raises(BeamtwinError, match="modes"):
        twin.linearize(modes="10000")


def test_a_damaged_log_raises_saying_so(tmp_path):
    p = tmp_path / "junk.mcap"
    p.write_bytes(b"not an mcap file at all")
    with pytest.raises(BeamtwinError, match="junk.mcap"):
        beamtwin.read_log(p)
