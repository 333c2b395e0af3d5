"""The round trip with a design tool nobody here wrote: an LQG designed in python-control on
`beamtwin linearize`'s plant, saved with np.savez, run by `beamtwin simulate --model linear`,
and the logged commands against python-control's forced_response of the same closed loop.

usage: python3 lqg_python_control.py design PLANT.npz LAW.npz
       python3 lqg_python_control.py check PLANT.npz LAW.npz RUN.mcap

design: dlqr on the accelerometer channel's energy, dlqe with a tip-force disturbance; the
        predictor-form estimator x+ = (A - B K - L C) x + L y, u = -K x (python-control's
        dlqe gain L), saved as A, B, C, D, Ts.
check:  the closed loop (plant + law) driven by what the run's chain added that the linear
        plant leaves out, all read from the log: the signal generator and the D/A's
        quantisation at the plant input, the A/D's quantisation at the law input. Prints one
        JSON line with the largest relative difference of the commands.
"""

import json
import sys

import control
import numpy as np
from run_log import read_log


def plant_of(path):
    p = np.load(path)
    inputs, outputs = list(p["inputs"]), list(p["outputs"])
    assert inputs[0] == "dac_v" and outputs == ["accel_v"], (inputs, outputs)
    a, b, c, ts = p["A"], p["B"][:, :1], p["C"], float(p["Ts"])
    g = p["B"][:, inputs.index("tip_force_n") : inputs.index("tip_force_n") + 1]
    meta = json.loads(str(p["meta"]))
    return a, b, c, g, ts, meta


def design(plant_npz, law_npz):
    a, b, c, g, ts, _ = plant_of(plant_npz)
    n = a.shape[0]
    q = 1e3 * c.T @ c + 1e-9 * np.eye(n)
    k, _, _ = control.dlqr(a, b, q, np.array([[1.0]]))
    l, _, _ = control.dlqe(a, g, c, np.array([[1e-4]]), np.array([[2.5e-5]]))
    k, l = np.asarray(k), np.asarray(l)
    np.savez(law_npz, A=a - b @ k - l @ c, B=l, C=-k, D=np.zeros((1, 1)), Ts=ts)


def quantise(v, conv):
    lsb = 2.0 * conv["range_v"] / 2 ** conv["bits"]
    code = np.clip(np.round((v + conv["range_v"]) / lsb), 0, 2 ** conv["bits"] - 1)
    return code * lsb - conv["range_v"]


def check(plant_npz, law_npz, log):
    a, b, c, _g, ts, meta = plant_of(plant_npz)
    law = np.load(law_npz)
    samples, commands = read_log(log)
    u_log = np.array([x["dac_v"] for x in commands])
    gen = np.array([x.get("generator_v", 0.0) for x in commands])
    y_log = np.array([x["accel_v"] for x in samples])
    t = np.arange(len(u_log)) * ts
    # At the plant input: the generator and the D/A's quantisation error of each command.
    w = gen + quantise(u_log, meta["dac"]) - u_log
    # At the law input: the A/D's quantisation error, the logged sample less the plant's own
    # output on the input it had.
    plant = control.ss(a, b, c, np.zeros((1, 1)), ts)
    y_true = control.forced_response(plant, T=t, U=quantise(u_log, meta["dac"]) + gen).outputs
    v = y_log - np.ravel(y_true)
    assert np.max(np.abs(v)) <= meta["adc"]["range_v"] * 2.0 ** (1 - meta["adc"]["bits"]), "A/D"
    # The closed loop: plant input u + w, law input y + v; output u.
    lk = control.ss(law["A"], law["B"], law["C"], law["D"], ts)
    n, m = a.shape[0], law["A"].shape[0]
    dk = law["D"]
    acl = np.block([[a + b @ dk @ c, b @ law["C"]], [law["B"] @ c, law["A"]]])
    bcl = np.block([[b, b @ dk], [np.zeros((m, 1)), law["B"]]])
    ccl = np.hstack([dk @ c, law["C"]])
    dcl = np.hstack([np.zeros((1, 1)), dk])
    loop = control.ss(acl, bcl, ccl, dcl, ts)
    u = np.ravel(control.forced_response(loop, T=t, U=np.vstack([w, v])).outputs)
    assert lk.nstates == m and n > 0
    peak = np.max(np.abs(u_log))
    print(json.dumps({
        "rel": float(np.max(np.abs(u - u_log)) / peak),
        "peak_v": float(peak),
        "ticks": len(u_log),
    }))


if __name__ == "__main__":
    if sys.argv[1] == "design":
        design(*sys.argv[2:4])
    else:
        check(*sys.argv[2:5])
