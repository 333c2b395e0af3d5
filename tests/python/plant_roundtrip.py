"""The exported plant against the twin's own runs: step `beamtwin linearize`'s plant in NumPy on
the generator voltage a run logged and compare with what the run sensed.

usage: python3 plant_roundtrip.py PLANT.npz PLANT.json LINEAR.mcap RAPIER.mcap BAND.npz

Prints one JSON line: the linear run's largest relative difference per output (after the same
A/D quantisation for the A/D channels) and the rapier run's NRMSE per A/D channel against the
plant with every mode and against the band plant.
"""

import json
import sys

import numpy as np
from run_log import read_log


def step(plant, u):
    a, b, c = plant["A"], plant["B"], plant["C"]
    x = np.zeros(a.shape[0])
    y = np.empty((len(u), c.shape[0]))
    for k, uk in enumerate(u):
        y[k] = c @ x
        x = a @ x + b @ uk
    return y


def quantise(v, bits, range_v):
    lsb = 2.0 * range_v / 2**bits
    code = np.clip(np.round((v + range_v) / lsb), 0, 2**bits - 1)
    return code * lsb - range_v


def inputs_of(plant, commands):
    names = list(plant["inputs"])
    u = np.zeros((len(commands), len(names)))
    for k, c in enumerate(commands):
        u[k, names.index("dac_v")] = c["dac_v"] + c.get("generator_v", 0.0)
    return u


def main(npz, js, linear_log, rapier_log, band_npz):
    plant = np.load(npz)
    meta = json.loads(str(plant["meta"]))
    with open(js) as f:
        pj = json.load(f)
    # The two formats hold the same plant.
    for key in ("A", "B", "C", "D"):
        assert np.array_equal(np.array(pj[key], dtype=float).reshape(plant[key].shape), plant[key]), key
    assert pj["Ts"] == float(plant["Ts"]) == meta["Ts"]
    assert pj["inputs"] == list(plant["inputs"]) and pj["outputs"] == list(plant["outputs"])
    assert np.allclose(plant["D"], 0.0)
    outputs = list(plant["outputs"])
    adc = meta["adc"]
    samples, commands = read_log(linear_log)
    assert len(samples) == len(commands) > 1000
    y = step(plant, inputs_of(plant, commands))
    rel = {}
    for j, name in enumerate(outputs):
        got = np.array([s[name] for s in samples])
        want = y[:, j]
        if name in ("accel_v", "pzt_sensor_v"):
            want = quantise(want, adc["bits"], adc["range_v"])
        peak = np.max(np.abs(got))
        assert peak > 0, name
        rel[name] = float(np.max(np.abs(got - want)) / peak)
    samples, commands = read_log(rapier_log)
    nrmse = {}
    for label, p in (("all", plant), ("band", np.load(band_npz))):
        y = step(p, inputs_of(p, commands))
        for j, name in enumerate(list(p["outputs"])):
            if name not in ("accel_v", "pzt_sensor_v"):
                continue
            got = np.array([s[name] for s in samples])
            nrmse[f"{label}:{name}"] = float(
                np.sqrt(np.mean((got - y[:, j]) ** 2)) / np.sqrt(np.mean(got**2))
            )
    print(json.dumps({"linear_rel": rel, "rapier_nrmse": nrmse}))


if __name__ == "__main__":
    main(*sys.argv[1:6])
