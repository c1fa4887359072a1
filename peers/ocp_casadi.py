"""Reference swing-up OCP with CasADi + IPOPT (exact AD Hessian).

Same transcription as acrobot_control::ocp: direct multiple shooting on N intervals of
h = T/N, zero-order hold on u, M classical RK4 substeps per interval, cost R*h*sum(u_k^2)
(= int R u^2 dt under the hold), x(0) = x0, x(T) = goal, |u_k| <= u_max, initial guess
linear interpolation of the states with u = 0. The dynamics are the course notebook's
`acrobot_dynamics`, written here with casadi symbols.

After IPOPT, the inputs are replayed with scipy solve_ivp (RK45, rtol 1e-10, atol 1e-12,
restarted at every knot) and the terminal error ||x(T) - goal||_2 is reported.

Prints one JSON object: status, success, cost, max_abs_u, terminal_error, iterations,
solve_time_s (median of --repeat solves, wall clock of solver(...)), u, x.
"""
import argparse
import json
import math
import statistics
import sys
import time

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

P = dict(m1=1.0, m2=1.0, l1=1.0, lc1=0.5, lc2=0.5, I1=1.0, I2=1.0, g=9.81)


def f(x, u, np_=ca):
    th1, th2, w1, w2 = x[0], x[1], x[2], x[3]
    m1, m2, l1, lc1, lc2, I1, I2, g = (P[k] for k in ["m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"])
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * np_.cos(th2)) + I1 + I2
    d2 = m2 * (lc2**2 + l1 * lc2 * np_.cos(th2)) + I2
    phi2 = m2 * lc2 * g * np_.cos(th1 + th2 - math.pi / 2)
    phi1 = (-m2 * l1 * lc2 * w2**2 * np_.sin(th2) - 2 * m2 * l1 * lc2 * w1 * w2 * np_.sin(th2)
            + (m1 * lc1 + m2 * l1) * g * np_.cos(th1 - math.pi / 2) + phi2)
    den = m2 * lc2**2 + I2 - d2**2 / d1
    th2dd = (u + (d2 / d1) * phi1 - m2 * l1 * lc2 * w1**2 * np_.sin(th2) - phi2) / den
    th1dd = -(d2 * th2dd + phi1) / d1
    if np_ is ca:
        return ca.vertcat(w1, w2, th1dd, th2dd)
    return np.array([w1, w2, th1dd, th2dd])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--horizon", type=float, default=5.0)
    ap.add_argument("--intervals", type=int, default=100)
    ap.add_argument("--u-max", type=float, default=5.0)
    ap.add_argument("--weight", type=float, default=1.0)
    ap.add_argument("--substeps", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--max-iter", type=int, default=3000)
    a = ap.parse_args()
    T, N, M = a.horizon, a.intervals, a.substeps
    h = T / N
    x0 = np.zeros(4)
    goal = np.array([math.pi, 0.0, 0.0, 0.0])

    xs = ca.SX.sym("x", 4)
    us = ca.SX.sym("u")
    y = xs
    hs = h / M
    for _ in range(M):
        k1 = f(y, us)
        k2 = f(y + 0.5 * hs * k1, us)
        k3 = f(y + 0.5 * hs * k2, us)
        k4 = f(y + hs * k3, us)
        y = y + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    F = ca.Function("F", [xs, us], [y])

    X = ca.SX.sym("X", 4, N + 1)
    U = ca.SX.sym("U", N)
    g = [X[:, 0] - x0]
    for k in range(N):
        g.append(F(X[:, k], U[k]) - X[:, k + 1])
    g.append(X[:, N] - goal)
    J = a.weight * h * ca.sumsqr(U)
    z = ca.vertcat(ca.reshape(X, -1, 1), U)
    nlp = {"x": z, "f": J, "g": ca.vertcat(*g)}
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-10, "ipopt.constr_viol_tol": 1e-10,
            "ipopt.max_iter": a.max_iter, "ipopt.sb": "yes"}
    solver = ca.nlpsol("S", "ipopt", nlp, opts)
    lbz = np.concatenate([-np.inf * np.ones(4 * (N + 1)), -a.u_max * np.ones(N)])
    ubz = -lbz
    ng = 4 * (N + 2)
    Xg = np.array([x0 + (goal - x0) * k / N for k in range(N + 1)]).T
    z0 = np.concatenate([Xg.reshape(-1, order="F"), np.zeros(N)])
    times = []
    sol = None
    for _ in range(max(1, a.repeat)):
        t0 = time.perf_counter()
        sol = solver(x0=z0, lbx=lbz, ubx=ubz, lbg=np.zeros(ng), ubg=np.zeros(ng))
        times.append(time.perf_counter() - t0)
    st = solver.stats()
    zs = np.array(sol["x"]).ravel()
    Xs = zs[: 4 * (N + 1)].reshape((4, N + 1), order="F")
    Us = zs[4 * (N + 1):]
    viol = float(np.max(np.abs(np.array(sol["g"]).ravel())))

    x = x0.copy()
    for k in range(N):
        r = solve_ivp(lambda t, xx: f(xx, Us[k], np_=np), [k * h, (k + 1) * h], x, method="RK45", rtol=1e-10, atol=1e-12)
        x = r.y[:, -1]
    term = float(np.linalg.norm(x - goal))
    out = {
        "solver": "casadi " + ca.__version__ + " + ipopt (exact Hessian)",
        "status": st["return_status"],
        "success": bool(st["success"]),
        "cost": float(sol["f"]),
        "max_abs_u": float(np.max(np.abs(Us))),
        "constraint_violation": viol,
        "terminal_error": term,
        "iterations": int(st["iter_count"]),
        "solve_time_s": statistics.median(times),
        "solve_times_s": times,
        "u": Us.tolist(),
        "x": Xs.T.tolist(),
    }
    json.dump(out, sys.stdout)
    print()


if __name__ == "__main__":
    main()
