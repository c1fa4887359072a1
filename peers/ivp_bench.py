#!/usr/bin/env python3
"""Times the course's 10 s LQR closed loop with solve_ivp (acrobot_sim/benches/closed_loop.rs).

K comes from python-control (ctl.lqr on the course's nlsys linearization) and is
printed so the Rust benchmark integrates the very same closed loop; the timed call is
solve_ivp(f(t, x, u(x)), [0, T], x0, max_step=0.01, rtol=1e-6, atol=1e-8).
stdin: {"params": {...}, "q": [[4x4]], "r": f, "x0": [4], "T": f}. stdout: one JSON object.
"""
import json
import sys
import time

import control as ctl
import numpy as np
import scipy
from scipy.integrate import solve_ivp

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from lqr_control import acrobot_dynamics, wrap_angle  # noqa: E402


def main():
    req = json.load(sys.stdin)
    params = req["params"]
    x0 = np.array(req["x0"], dtype=float)
    T = float(req["T"])
    sys_nl = ctl.nlsys(lambda t, x, u, p: acrobot_dynamics(t, x, u[0], p), lambda t, x, u, p: x,
                       params=params, states=4, inputs=1, outputs=4)
    xeq = np.array([np.pi, 0.0, 0.0, 0.0])
    lin = sys_nl.linearize(xeq, [0.0])
    k, _, _ = ctl.lqr(lin.A, lin.B, np.array(req["q"], dtype=float), np.array([[float(req["r"])]]))
    k = np.asarray(k).ravel()

    def f(t, x):
        e = np.array([wrap_angle(x[0] - xeq[0]), wrap_angle(x[1] - xeq[1]), x[2], x[3]])
        return acrobot_dynamics(t, x, -float(k @ e), params)

    def run():
        return solve_ivp(f, [0, T], x0, max_step=0.01, rtol=1e-6, atol=1e-8)

    sol = run()
    times = []
    for _ in range(int(req.get("repeats", 5))):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    out = {"solve_ivp_s": min(times), "solve_ivp_median_s": float(np.median(times)), "steps": len(sol.t),
           "nfev": int(sol.nfev), "final_state": sol.y[:, -1].tolist(), "K": k.tolist(),
           "versions": {"control": ctl.__version__, "scipy": scipy.__version__, "numpy": np.__version__}}
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
