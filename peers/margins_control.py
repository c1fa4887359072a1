#!/usr/bin/env python3
"""Reference for acrobot_control::margins: python-control's stability margins of the loop broken
at the plant input, L(s) = K (sI - A)^-1 B, continuous and ZOH-sampled (control.c2d).

stdin:  {"a": [[4x4]], "b": [4], "k": [4], "period": T}
stdout: {"continuous": {"wc": [...], "pm_deg": [...], "dm_s": [...]},
         "sampled":    {"wc": [...], "pm_deg": [...], "dm_s": [...]}}
wc are the gain crossovers [rad/s] (python-control's, `returnall=True`), pm_deg their phase
margins, dm_s = PM / wc (+ 2 pi / wc for a negative PM): the delay each crossover tolerates.
"""
import json
import math
import sys

import control as ctl
import numpy as np
import scipy.optimize


def response(sys_, w):
    """python-control's frequency response at w [rad/s] (z = e^{jwT} for a sampled loop)."""
    return complex(sys_(np.exp(1j * w * sys_.dt)) if sys_.isdtime() else sys_(1j * w))


def margins(sys_):
    # python-control's crossovers (method "poly": roots of |L|^2 - 1). For the sampled loop the
    # polynomial roots near z = 1 are only ~1e-3 accurate (|L| = 0.9992 at the low crossover), so
    # each crossover is refined by brentq on |L(jw)| - 1 of python-control's own frequency
    # response, and the phase margin taken there with python-control's convention.
    _gm, _pm, _sm, _w180, wc, _ws = ctl.stability_margins(sys_, returnall=True, method="poly")
    wc = np.atleast_1d(wc).astype(float)
    wc = wc[wc > 0]
    top = math.pi / sys_.dt * (1 - 1e-9) if sys_.isdtime() else math.inf
    refined = []
    for w in wc:
        f = lambda x: abs(response(sys_, x)) - 1.0
        lo, hi = w * 0.98, min(w * 1.02, top)
        refined.append(scipy.optimize.brentq(f, lo, hi, xtol=1e-14, rtol=1e-13) if f(lo) * f(hi) < 0 else w)
    wc = np.array(refined)
    pm = np.array([np.remainder(np.angle(response(sys_, w), deg=True), 360.0) - 180.0 for w in wc])
    dm = np.radians(pm) / wc
    dm = np.where(dm < 0, dm + 2 * math.pi / wc, dm)
    order = np.argsort(wc)
    return {"wc": wc[order].tolist(), "pm_deg": pm[order].tolist(), "dm_s": dm[order].tolist()}


def main():
    req = json.load(sys.stdin)
    a = np.array(req["a"], dtype=float)
    b = np.array(req["b"], dtype=float).reshape(4, 1)
    k = np.array(req["k"], dtype=float).reshape(1, 4)
    loop = ctl.ss(a, b, k, np.zeros((1, 1)))
    sampled = ctl.c2d(loop, req["period"], method="zoh")
    json.dump({"continuous": margins(loop), "sampled": margins(sampled)}, sys.stdout)


if __name__ == "__main__":
    main()
