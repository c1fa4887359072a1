#!/usr/bin/env python3
"""Times the CARE/LQR solve in Python for the speed comparison (acrobot_control/benches/lqr.rs).

The plant is linearized the course's way (ctl.nlsys + linearize) outside the timed
region; then control.lqr(A, B, Q, R) and scipy.linalg.solve_continuous_are(A, B, Q, R)
are timed with timeit (best of several repeats of an autoranged loop, seconds per call).
stdin: {"params": {...}, "q": [[4x4]], "r": f}. stdout: one JSON object.
"""
import json
import sys
import timeit

import control as ctl
import numpy as np
import scipy
import scipy.linalg

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from lqr_control import acrobot_dynamics  # noqa: E402  (the notebook's function)


def per_call(fn, repeats=7):
    timer = timeit.Timer(fn)
    number, _ = timer.autorange()
    best = min(timer.repeat(repeat=repeats, number=number))
    return best / number


def main():
    req = json.load(sys.stdin)
    params = req["params"]
    q = np.array(req["q"], dtype=float)
    r = np.array([[float(req["r"])]])
    sys_nl = ctl.nlsys(lambda t, x, u, p: acrobot_dynamics(t, x, u[0], p), lambda t, x, u, p: x,
                       params=params, states=4, inputs=1, outputs=4)
    lin = sys_nl.linearize([np.pi, 0, 0, 0], [0.0])
    a, b = np.asarray(lin.A), np.asarray(lin.B)
    k, s, _ = ctl.lqr(a, b, q, r)
    out = {
        "control_lqr_s": per_call(lambda: ctl.lqr(a, b, q, r)),
        "scipy_care_s": per_call(lambda: scipy.linalg.solve_continuous_are(a, b, q, r)),
        "K": np.asarray(k).tolist(),
        "versions": {"control": ctl.__version__, "scipy": scipy.__version__, "numpy": np.__version__},
    }
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
