#!/usr/bin/env python3
"""Reference for the energy-shaping swing-up (acrobot_control::energy), independent of the Rust code.

The law of Drake's examples/acrobot/spong_controller.h (AcrobotSpongController,
swing-up branch), written from the course notebook's manipulator form
M(q) q'' + h(q, q') = [0, u] (d1, d2, phi1, phi2 as in acrobot_dynamics):

    E~  = E - E_desired,  E_desired = (m1 lc1 + m2 (l1 + lc2)) g
    u_e = -k_e E~ w2
    y   = -k_p wrap(th2) - k_d w2
    u_p = (a2 h1 + y) / a3 + h2,   [[a1, a2], [a2, a3]] = inv(M)
    u   = clip(u_e + u_p (+ kick when E - E_min < kick_energy), -u_max, u_max)

The closed loop is sampled: u = law(x_k) held over [t_k, t_k + period], the notebook's
acrobot_dynamics integrated by scipy solve_ivp (DOP853, rtol = atol = 1e-12).

stdin: {"params": {...}, "settings": {k_e, k_p, k_d, u_max, kick_torque, kick_energy},
        "states": [[th1, th2, w1, w2], ...], "closed_loop": {"x0": [4], "period": f, "duration": f}}
stdout: {"u": [...], "u_unsat": [...], "E": [...], "closed_loop": {"t": [...], "x": [[4]...], "u": [...]}}
"""
import json
import sys

import numpy as np
import scipy
from scipy.integrate import solve_ivp


def acrobot_dynamics(t, x, u, params):
    """The course notebook's acrobot_dynamics, verbatim."""
    th1, th2, omega1, omega2 = x[0], x[1], x[2], x[3]
    m1, m2, l1, lc1, lc2, I1, I2, g = (params.get(key) for key in ['m1', 'm2', 'l1', 'lc1', 'lc2', 'I1', 'I2', 'g'])
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * np.cos(th2)) + I1 + I2
    d2 = m2 * (lc2**2 + l1 * lc2 * np.cos(th2)) + I2
    phi2 = m2 * lc2 * g * np.cos(th1 + th2 - np.pi/2)
    phi1 = (-m2 * l1 * lc2 * omega2**2 * np.sin(th2)
            - 2 * m2 * l1 * lc2 * omega1 * omega2 * np.sin(th2)
            + (m1 * lc1 + m2 * l1) * g * np.cos(th1 - np.pi/2)
            + phi2)
    denominator = m2 * lc2**2 + I2 - d2**2 / d1
    th2_dd = (u + (d2 / d1) * phi1 - m2 * l1 * lc2 * omega1**2 * np.sin(th2) - phi2) / denominator
    th1_dd = -(d2 * th2_dd + phi1) / d1
    return np.array([omega1, omega2, th1_dd, th2_dd])


def manipulator(x, p):
    """M(q) and h(q, q') of the notebook's model (h = [phi1, m2 l1 lc2 w1^2 sin th2 + phi2])."""
    th1, th2, w1, w2 = x
    d1 = p["m1"] * p["lc1"]**2 + p["m2"] * (p["l1"]**2 + p["lc2"]**2 + 2 * p["l1"] * p["lc2"] * np.cos(th2)) \
        + p["I1"] + p["I2"]
    d2 = p["m2"] * (p["lc2"]**2 + p["l1"] * p["lc2"] * np.cos(th2)) + p["I2"]
    d22 = p["m2"] * p["lc2"]**2 + p["I2"]
    phi2 = p["m2"] * p["lc2"] * p["g"] * np.cos(th1 + th2 - np.pi/2)
    k = p["m2"] * p["l1"] * p["lc2"]
    phi1 = -k * w2**2 * np.sin(th2) - 2 * k * w1 * w2 * np.sin(th2) \
        + (p["m1"] * p["lc1"] + p["m2"] * p["l1"]) * p["g"] * np.cos(th1 - np.pi/2) + phi2
    return np.array([[d1, d2], [d2, d22]]), np.array([phi1, k * w1**2 * np.sin(th2) + phi2])


def energy(x, p):
    m, _ = manipulator(x, p)
    qd = np.array(x[2:])
    pe = (-(p["m1"] * p["lc1"] + p["m2"] * p["l1"]) * p["g"] * np.cos(x[0])
          - p["m2"] * p["lc2"] * p["g"] * np.cos(x[0] + x[1]))
    return 0.5 * qd @ m @ qd + pe


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def law(x, p, s):
    e_des = (p["m1"] * p["lc1"] + p["m2"] * (p["l1"] + p["lc2"])) * p["g"]
    e = energy(x, p)
    u_e = -s["k_e"] * (e - e_des) * x[3]
    y = -s["k_p"] * wrap(x[1]) - s["k_d"] * x[3]
    m, h = manipulator(x, p)
    minv = np.linalg.inv(m)
    a2, a3 = minv[0, 1], minv[1, 1]
    u_p = (a2 * h[0] + y) / a3 + h[1]
    kick = s["kick_torque"] if e + e_des < s["kick_energy"] else 0.0
    u = u_e + u_p + kick
    return float(np.clip(u, -s["u_max"], s["u_max"])), float(u), float(e)


def main():
    req = json.load(sys.stdin)
    p, s = req["params"], req["settings"]
    out = {"u": [], "u_unsat": [], "E": [], "versions": {"scipy": scipy.__version__, "numpy": np.__version__}}
    for x in req.get("states", []):
        u, uu, e = law(np.array(x, dtype=float), p, s)
        out["u"].append(u)
        out["u_unsat"].append(uu)
        out["E"].append(e)
    if "closed_loop" in req:
        cl = req["closed_loop"]
        h, n = float(cl["period"]), int(round(cl["duration"] / cl["period"]))
        x = np.array(cl["x0"], dtype=float)
        ts, xs, us = [0.0], [x.tolist()], []
        for k in range(n):
            u, _, _ = law(x, p, s)
            sol = solve_ivp(lambda t, y: acrobot_dynamics(t, y, u, p), (k * h, (k + 1) * h), x,
                            method="DOP853", rtol=1e-12, atol=1e-12)
            if not sol.success:
                raise SystemExit(f"solve_ivp failed at step {k}: {sol.message}")
            x = sol.y[:, -1]
            ts.append((k + 1) * h)
            xs.append(x.tolist())
            us.append(u)
        out["closed_loop"] = {"t": ts, "x": xs, "u": us}
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
