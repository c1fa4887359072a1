#!/usr/bin/env python3
"""Reference for the TVLQR tracker (acrobot_control::tvlqr), independent of the Rust code.

Along the reference trajectory file, interpolated as acrobot_control::reference does
(u_ref: the file's hold, "zoh" = u_k on [t_k, t_{k+1}), "foh" = linear between knots;
x_ref: the model's own flow from the left knot with that input), with A(t), B(t) the
exact derivatives of the course notebook's acrobot_dynamics by CasADi AD, integrate
the Riccati differential equation

    -dS/dt = A'S + SA - S B R^-1 B' S + Q,   S(T) = S_f (scipy solve_continuous_are at upright)

backward with scipy solve_ivp (DOP853, tight tolerances), restarted at every knot so
that the jumps of u_ref (and hence of A) fall on interval ends. On each interval,
x_ref comes from a forward DOP853 solve (dense output) from the left knot.

stdin: {"trajectory": path, "q": [[4x4]], "r": f, "times": [t...]}
stdout: {"K": [[1x4] per time], "S": [[4x4] per time], "S_f": [[4x4]], "K_f": [4], "versions": {...}}
A requested time t_k <= t < t_{k+1} belongs to interval k (t = T to the last one).
"""
import json
import sys

import casadi
import numpy as np
import scipy
import scipy.linalg
from scipy.integrate import solve_ivp

X_TOL = 1e-13              # x_ref flow: rtol = atol
S_RTOL, S_ATOL = 1e-12, 1e-10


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


def main():
    req = json.load(sys.stdin)
    with open(req["trajectory"]) as fh:
        traj = json.load(fh)
    params = traj["params"]
    t_knots = np.array(traj["t"], dtype=float)
    x_knots = np.array(traj["x"], dtype=float)
    u_knots = np.array(traj["u"], dtype=float)
    hold = traj["hold"]
    n = len(t_knots) - 1
    q = np.array(req["q"], dtype=float)
    r = float(req["r"])

    xs = casadi.SX.sym("x", 4)
    us = casadi.SX.sym("u")
    f = acrobot_dynamics(0.0, [xs[i] for i in range(4)], us, params,
                         cos=casadi.cos, sin=casadi.sin, array=lambda v: casadi.vertcat(*v))
    jac = casadi.Function("acrobot_jacobians", [xs, us], [casadi.jacobian(f, xs), casadi.jacobian(f, us)])

    def ab(x, u):
        a, b = jac(x, u)
        return np.array(a), np.array(b).reshape(4, 1)

    def u_on(k, t):
        if hold == "zoh":
            return u_knots[k]
        s = (t - t_knots[k]) / (t_knots[k + 1] - t_knots[k])
        return u_knots[k] + s * (u_knots[k + 1] - u_knots[k])

    # Terminal cost: the upright LQR's CARE solution on the exact linearization.
    xeq = np.array([np.pi, 0.0, 0.0, 0.0])
    ueq = params["m2"] * params["lc2"] * params["g"] * np.sin(xeq[0] + xeq[1])
    a_eq, b_eq = ab(xeq, ueq)
    s_f = scipy.linalg.solve_continuous_are(a_eq, b_eq, q, np.array([[r]]))
    k_f = (b_eq.T @ s_f / r).ravel()

    times = [float(t) for t in req["times"]]
    owner = []
    for t in times:
        k = int(np.searchsorted(t_knots, t, side="right")) - 1
        owner.append(min(max(k, 0), n - 1))
    k_out = [None] * len(times)
    s_out = [None] * len(times)

    s = s_f.copy()
    for k in range(n - 1, -1, -1):
        t0, t1 = t_knots[k], t_knots[k + 1]
        flow = solve_ivp(lambda t, x: acrobot_dynamics(t, x, u_on(k, t), params), (t0, t1), x_knots[k],
                         method="DOP853", rtol=X_TOL, atol=X_TOL, dense_output=True)
        if not flow.success:
            raise SystemExit(f"x_ref flow failed on interval {k}: {flow.message}")

        def rhs(t, sv):
            sm = sv.reshape(4, 4)
            a, b = ab(flow.sol(t), u_on(k, t))
            sb = sm @ b
            return (-(a.T @ sm + sm @ a - sb @ sb.T / r + q)).ravel()

        ric = solve_ivp(rhs, (t1, t0), s.ravel(), method="DOP853", rtol=S_RTOL, atol=S_ATOL, dense_output=True)
        if not ric.success:
            raise SystemExit(f"Riccati solve failed on interval {k}: {ric.message}")
        for i, t in enumerate(times):
            if owner[i] == k:
                sm = ric.sol(min(max(t, t0), t1)).reshape(4, 4)
                sm = 0.5 * (sm + sm.T)
                _, b = ab(flow.sol(min(max(t, t0), t1)), u_on(k, t))
                k_out[i] = (b.T @ sm / r).ravel().tolist()
                s_out[i] = sm.tolist()
        s = ric.y[:, -1].reshape(4, 4)
        s = 0.5 * (s + s.T)

    json.dump({"K": k_out, "S": s_out, "S_f": s_f.tolist(), "K_f": k_f.tolist(),
               "versions": {"scipy": scipy.__version__, "numpy": np.__version__, "casadi": casadi.__version__}},
              sys.stdout)


if __name__ == "__main__":
    main()
