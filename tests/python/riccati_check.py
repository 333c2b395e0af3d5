"""`beamtwin design lqg`'s Riccati gains against SciPy and python-control on the same plant.

usage: python3 riccati_check.py DESIGN.json   (the JSON summary of `design lqg --json`)

Prints one JSON line: the relative differences (Frobenius norm) of the LQR gain K and the
filter's measurement-update gain M from SciPy's solve_discrete_are, and of K from
python-control's dlqr.
"""

import json
import sys

import control
import numpy as np
from scipy.linalg import solve_discrete_are


def main(path):
    with open(path) as f:
        r = json.load(f)["riccati"]
    a, b, c = (np.array(r[k], dtype=float) for k in ("a", "b_u", "c"))
    q, rr, g, w, v = (np.array(r[k], dtype=float) for k in ("q", "r", "g", "w", "v"))
    k_bt, m_bt = np.array(r["k"]), np.array(r["m"])
    x = solve_discrete_are(a, b, q, rr)
    k = np.linalg.solve(rr + b.T @ x @ b, b.T @ x @ a)
    p = solve_discrete_are(a.T, c.T, g @ w @ g.T, v)
    m = p @ c.T @ np.linalg.inv(c @ p @ c.T + v)
    k_ctrl, _, _ = control.dlqr(a, b, q, rr)
    rel = lambda x, y: float(np.linalg.norm(x - y) / np.linalg.norm(y))
    print(json.dumps({
        "k_vs_scipy": rel(k_bt, k),
        "m_vs_scipy": rel(m_bt, m),
        "k_vs_control": rel(k_bt, np.asarray(k_ctrl)),
        "order": a.shape[0],
    }))


if __name__ == "__main__":
    main(sys.argv[1])
