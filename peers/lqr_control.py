#!/usr/bin/env python3
"""Reference for course Task 2: linearization, LQR and closed-loop simulation.

Computed independently of the Rust code, with python-control (the course's way:
ctl.nlsys + linearize, ctl.ctrb, ctl.lqr), CasADi (exact automatic derivatives of
the course's acrobot_dynamics), scipy (solve_continuous_are, solve_ivp) and
Gymnasium (Acrobot-v1's own _dsdt).

stdin: one JSON object
  {"params": {m1, m2, l1, l2, lc1, lc2, I1, I2, g},
   "cases": [{"q": [[4x4]], "r": f}, ...],
   "closed_loop": {"x0": [4], "T": f, "q": [[4x4]], "r": f, "u_max": f|null},
   "passive": {"x0": [4], "T": f},
   "gym_states": [[th1, th2, w1, w2, u], ...]}      (all keys but params optional)
stdout: one JSON object (see the keys assembled at the bottom).
"""
import json
import sys

import casadi
import control as ctl
import numpy as np
import scipy
import scipy.linalg
from scipy.integrate import solve_ivp

RTOL, ATOL, MAX_STEP = 1e-6, 1e-8, 0.01  # the course's simulate_acrobot settings


def acrobot_dynamics(t, x, u, params, cos=np.cos, sin=np.sin, array=np.array):
    """The course notebook's acrobot_dynamics, verbatim (cos/sin injectable for CasADi)."""
    th1, th2, omega1, omega2 = x[0], x[1], x[2], x[3]
    m1, m2, l1, lc1, lc2, I1, I2, g = (params.get(key) for key in ['m1', 'm2', 'l1', 'lc1', 'lc2', 'I1', 'I2', 'g'])
    d1 = (m1 * lc1**2 +
          m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * cos(th2)) +
          I1 + I2)
    d2 = m2 * (lc2**2 + l1 * lc2 * cos(th2)) + I2
    phi2 = m2 * lc2 * g * cos(th1 + th2 - np.pi/2)
    phi1 = (-m2 * l1 * lc2 * omega2**2 * sin(th2)
            - 2 * m2 * l1 * lc2 * omega1 * omega2 * sin(th2)
            + (m1 * lc1 + m2 * l1) * g * cos(th1 - np.pi/2)
            + phi2)
    denominator = m2 * lc2**2 + I2 - d2**2 / d1
    th2_dd = (u + (d2 / d1) * phi1
              - m2 * l1 * lc2 * omega1**2 * sin(th2)
              - phi2) / denominator
    th1_dd = -(d2 * th2_dd + phi1) / d1
    return array([omega1, omega2, th1_dd, th2_dd])


def wrap_angle(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def main():
    req = json.load(sys.stdin)
    params = req["params"]
    xeq = np.array([np.pi, 0.0, 0.0, 0.0])
    # Holding torque from the second row of M q'' + h = [0, u] at rest: m2 lc2 g sin(th1 + th2).
    ueq = params["m2"] * params["lc2"] * params["g"] * np.sin(xeq[0] + xeq[1])

    # --- the course's way: nlsys + linearize (finite differences inside python-control)
    def acrobot_update(t, x, u, p):
        return acrobot_dynamics(t, x, u[0], p)

    def acrobot_output(t, x, u, p):
        return x

    sys_nl = ctl.nlsys(acrobot_update, acrobot_output, name="acrobot", params=params,
                       states=["theta1", "theta2", "omega1", "omega2"],
                       outputs=["theta1", "theta2", "omega1", "omega2"], inputs=["tau"])
    lin = sys_nl.linearize(xeq, [ueq])
    a_ctl, b_ctl = np.asarray(lin.A), np.asarray(lin.B)

    # --- exact derivatives of the same function by CasADi AD
    xs = casadi.SX.sym("x", 4)
    us = casadi.SX.sym("u")
    f = acrobot_dynamics(0.0, [xs[i] for i in range(4)], us, params,
                         cos=casadi.cos, sin=casadi.sin, array=lambda v: casadi.vertcat(*v))
    jac = casadi.Function("acrobot_jacobians", [xs, us], [casadi.jacobian(f, xs), casadi.jacobian(f, us)])
    a_ad, b_ad = (np.array(m) for m in jac(xeq, ueq))
    f_eq = acrobot_dynamics(0.0, xeq, ueq, params)

    out = {
        "versions": {"control": ctl.__version__, "scipy": scipy.__version__, "numpy": np.__version__,
                     "casadi": casadi.__version__},
        "u_eq": float(ueq),
        "residual_norm": float(np.linalg.norm(f_eq)),
        "A_ctl": a_ctl.tolist(), "B_ctl": b_ctl.tolist(),
        "A_ad": a_ad.tolist(), "B_ad": b_ad.tolist(),
        "ctrb_rank": int(np.linalg.matrix_rank(ctl.ctrb(a_ad, b_ad))),
        "open_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in np.linalg.eigvals(a_ad)],
    }

    # Random (A, B) checks: Jacobians at arbitrary points, exact by AD.
    if "jac_points" in req:
        out["jac_points"] = []
        for pt in req["jac_points"]:
            aa, bb = (np.array(m) for m in jac(np.array(pt[:4]), pt[4]))
            out["jac_points"].append({"A": aa.tolist(), "B": bb.tolist()})

    cases = []
    for case in req.get("cases", []):
        q = np.array(case["q"], dtype=float)
        r = np.array([[float(case["r"])]])
        k, s, e = ctl.lqr(a_ad, b_ad, q, r)            # on the exact linearization
        s_sp = scipy.linalg.solve_continuous_are(a_ad, b_ad, q, r)
        k_c, s_c, _ = ctl.lqr(a_ctl, b_ctl, q, r)       # the course's (FD) linearization
        cases.append({"K": np.asarray(k).tolist(), "S": np.asarray(s).tolist(),
                      "E": [[float(v.real), float(v.imag)] for v in np.asarray(e).ravel()],
                      "S_scipy": s_sp.tolist(), "K_course": np.asarray(k_c).tolist(),
                      "S_course": np.asarray(s_c).tolist()})
    out["cases"] = cases

    def run_ivp(x0, T, ufun):
        sol = solve_ivp(lambda t, x: acrobot_dynamics(t, x, ufun(t, x), params), [0, T], x0,
                        max_step=MAX_STEP, rtol=RTOL, atol=ATOL)
        if not sol.success:
            raise SystemExit(f"solve_ivp failed: {sol.message}")
        return {"t": sol.t.tolist(), "y": sol.y.T.tolist(), "nfev": int(sol.nfev)}

    if "closed_loop" in req:
        cl = req["closed_loop"]
        q = np.array(cl["q"], dtype=float)
        k, _, _ = ctl.lqr(a_ad, b_ad, q, np.array([[float(cl["r"])]]))
        k = np.asarray(k).ravel()
        u_max = cl.get("u_max")

        def u_lqr(t, x):
            e = np.array([wrap_angle(x[0] - xeq[0]), wrap_angle(x[1] - xeq[1]), x[2], x[3]])
            u = ueq - k @ e
            return float(np.clip(u, -u_max, u_max)) if u_max is not None else float(u)

        res = run_ivp(np.array(cl["x0"], dtype=float), float(cl["T"]), u_lqr)
        res["K"] = k.tolist()
        out["closed_loop"] = res

    if "passive" in req:
        pv = req["passive"]
        out["passive"] = run_ivp(np.array(pv["x0"], dtype=float), float(pv["T"]), lambda t, x: 0.0)

    if "gym_states" in req:
        from gymnasium.envs.classic_control.acrobot import AcrobotEnv
        env = AcrobotEnv()
        out["gym_g"] = 9.8
        out["gym_dsdt"] = [list(map(float, env._dsdt(np.array(s, dtype=float))))[:4] for s in req["gym_states"]]
        out["gym_params"] = {"m1": env.LINK_MASS_1, "m2": env.LINK_MASS_2, "l1": env.LINK_LENGTH_1,
                             "l2": env.LINK_LENGTH_2, "lc1": env.LINK_COM_POS_1, "lc2": env.LINK_COM_POS_2,
                             "I": env.LINK_MOI}

    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
