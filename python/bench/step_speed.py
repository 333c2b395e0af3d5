"""How fast the twin runs from Python (a benchmark, not a test; the numbers are ratios taken
side by side in one run). Usage: python python/bench/step_speed.py [seconds of twin time]

- `Twin.step` in a Python loop (open loop, and closed by `Law("apf")`), ticks/s;
- `Twin.step_many` (the loop in Rust) against the Rust loop `simulate` runs, ticks/s;
- two `step_many` calls in two threads against one (the GIL released), on the linear twin;
- `TwinBatch` (the vector env's) of 2 rapier twins against 1: ticks of all twins per second.
"""

import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import beamtwin


def rate(fn, ticks, setup=lambda: None):
    """Ticks per second of `fn` (best of 3), `setup` untimed before each."""
    best = float("inf")
    for _ in range(3):
        setup()
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return ticks / best


def loop_rate(model, n):
    """The Rust loop's ticks/s: `simulate` of 2n ticks against n, so that building the twin
    (tuned parameters, the model) cancels out."""
    def t(k):
        t0 = time.perf_counter()
        beamtwin.simulate(controller="none", excite="tap", duration_s=k * 0.002, seed=1, model=model)
        return time.perf_counter() - t0
    best = min(t(2 * n) - t(n) for _ in range(3))
    return n / best


def main(seconds):
    for model in ("linear", "rapier"):
        s = seconds if model == "linear" else seconds / 10
        twin = beamtwin.Twin(model=model, excite="tap", seed=1)
        n = int(round(s / twin.tick_s))
        law = beamtwin.Law("apf", tick_s=twin.tick_s)

        def python_open():
            for _ in range(n):
                twin.step(0.0)

        def python_apf():
            obs = twin.observe()
            for _ in range(n):
                obs = twin.step(law.step(obs))

        zeros = np.zeros(n)

        def many():
            twin.step_many(zeros)

        def fresh():
            twin.reset()
            law.reset()

        r = {
            "Twin.step (Python loop)": rate(python_open, n, fresh),
            "Twin.step + Law('apf').step": rate(python_apf, n, fresh),
            "Twin.step_many": rate(many, n, fresh),
            "simulate (the Rust loop)": loop_rate(model, n),
        }
        print(f"{model} twin, {n} ticks:")
        for k, v in r.items():
            print(f"  {k:32s} {v:12.0f} ticks/s")
        print(f"  step_many / Rust loop            {r['Twin.step_many'] / r['simulate (the Rust loop)']:12.2f}")
        if model == "linear":
            twins = [beamtwin.Twin(model=model, excite="tap", seed=k) for k in range(2)]
            big = np.zeros(4 * n)
            one = rate(lambda: twins[0].step_many(big), 4 * n)
            with ThreadPoolExecutor(2) as pool:
                two = rate(lambda: list(pool.map(lambda t: t.step_many(big), twins)), 8 * n)
            print(f"  step_many, 2 threads / 1 thread  {two / one:12.2f}")


def batch_scaling(ticks):
    rates = {}
    for n in (1, 2):
        b = beamtwin.TwinBatch(n, model="rapier")
        for i in range(n):
            b.reset(i, seed=i, excite="tap")
        u = np.zeros(n)
        rates[n] = rate(lambda: [b.step(u) for _ in range(ticks)], n * ticks)
    print(f"TwinBatch, rapier: 1 twin {rates[1]:.0f}, 2 twins {rates[2]:.0f} ticks/s; 2 / 1 = {rates[2] / rates[1]:.2f}")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 20.0)
    batch_scaling(500)
