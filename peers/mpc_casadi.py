#!/usr/bin/env python3
"""Reference peer for issue 4: nonlinear MPC tracking of a swing-up reference
with CasADi + IPOPT, on a plant integrated by scipy's solve_ivp.

Independent of the Rust code in every part that is checked:
  * dynamics: the course notebook's acrobot_dynamics, written again in CasADi;
  * reference between knots: x_ref(t) by integrating the reference ODE from the
    left knot with the file's input (solve_ivp, rtol 1e-10), not by Hermite
    interpolation; u_ref as the file's hold;
  * the controller: full nonlinear MPC (multiple shooting, RK4 with 2 substeps per
    period, IPOPT, warm start from the shifted previous solution), not a QP;
  * terminal weight: scipy.linalg.solve_continuous_are at the goal (unless P is given);
  * the plant: solve_ivp RK45 (rtol 1e-10, atol 1e-12) over every period with the
    torque held.

Same cost, horizon, period and bounds as the Rust LTV-MPC:
  min Σ_{k<N} h (e_kᵀ Q e_k + R du_k²) + e_Nᵀ P e_N,  |ū_k + du_k| ≤ u_max,
  ū_k = mean of u_ref over [τ_k, τ_k + h].

Usage:
  mpc_casadi.py track < request.json     (request: reference, horizon, period, q, r,
                                           u_max, duration, [x0], [p], [max_steps], [substeps])
  mpc_casadi.py solve < request.json     (one NMPC problem solved to IPOPT tol 1e-12 at a fixed
                                           state: reference, horizon, period, substeps, q, r, u_max,
                                           t0, x0, [p]; prints u_0..u_{N-1}, x_0..x_N, cost)
  mpc_casadi.py make-reference [T] [N]   (swing-up OCP: min ∫u² dt, x(0) = 0,
                                           x(T) = upright, |u| ≤ 5, zoh; prints the
                                           trajectory JSON format)
Prints one JSON object on stdout.
"""
import json
import sys
import time

import casadi as ca
import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp


def dyn_np(x, u, p):
    th1, th2, w1, w2 = x
    m1, m2, l1, lc1, lc2, I1, I2, g = (p[k] for k in ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"))
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * np.cos(th2)) + I1 + I2
    d2 = m2 * (lc2**2 + l1 * lc2 * np.cos(th2)) + I2
    phi2 = m2 * lc2 * g * np.cos(th1 + th2 - np.pi / 2)
    phi1 = (-m2 * l1 * lc2 * w2**2 * np.sin(th2) - 2 * m2 * l1 * lc2 * w2 * w1 * np.sin(th2)
            + (m1 * lc1 + m2 * l1) * g * np.cos(th1 - np.pi / 2) + phi2)
    den = m2 * lc2**2 + I2 - d2**2 / d1
    th2dd = (u + d2 / d1 * phi1 - m2 * l1 * lc2 * w1**2 * np.sin(th2) - phi2) / den
    th1dd = -(d2 * th2dd + phi1) / d1
    return np.array([w1, w2, th1dd, th2dd])


def dyn_ca(x, u, p):
    th1, th2, w1, w2 = x[0], x[1], x[2], x[3]
    m1, m2, l1, lc1, lc2, I1, I2, g = (p[k] for k in ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"))
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * ca.cos(th2)) + I1 + I2
    d2 = m2 * (lc2**2 + l1 * lc2 * ca.cos(th2)) + I2
    phi2 = m2 * lc2 * g * ca.cos(th1 + th2 - np.pi / 2)
    phi1 = (-m2 * l1 * lc2 * w2**2 * ca.sin(th2) - 2 * m2 * l1 * lc2 * w2 * w1 * ca.sin(th2)
            + (m1 * lc1 + m2 * l1) * g * ca.cos(th1 - np.pi / 2) + phi2)
    den = m2 * lc2**2 + I2 - d2**2 / d1
    th2dd = (u + d2 / d1 * phi1 - m2 * l1 * lc2 * w1**2 * ca.sin(th2) - phi2) / den
    th1dd = -(d2 * th2dd + phi1) / d1
    return ca.vertcat(w1, w2, th1dd, th2dd)


def rk4_ca(f, x, u, h, sub):
    dt = h / sub
    for _ in range(sub):
        k1 = f(x, u)
        k2 = f(x + dt / 2 * k1, u)
        k3 = f(x + dt / 2 * k2, u)
        k4 = f(x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def state_err(x, r):
    e = np.array(x, dtype=float) - np.array(r, dtype=float)
    e[0] = wrap(e[0])
    e[1] = wrap(e[1])
    return e


class Ref:
    """x_ref by integrating the reference ODE from the left knot; u_ref per hold."""

    def __init__(self, traj):
        self.t = np.array(traj["t"], float)
        self.x = np.array(traj["x"], float)
        self.u = np.array(traj["u"], float)
        self.hold = traj["hold"]
        self.p = traj["params"]
        self.goal = self.x[-1]
        m2, lc2, g = self.p["m2"], self.p["lc2"], self.p["g"]
        self.u_goal = m2 * lc2 * g * np.sin(self.goal[0] + self.goal[1])

    def u_at(self, t):
        if t >= self.t[-1]:
            return self.u_goal
        if t <= self.t[0]:
            return self.u[0]
        k = min(np.searchsorted(self.t, t, side="right") - 1, len(self.t) - 2)
        if self.hold == "zoh":
            return self.u[k]
        s = (t - self.t[k]) / (self.t[k + 1] - self.t[k])
        return self.u[k] + s * (self.u[k + 1] - self.u[k])

    def x_at(self, t):
        if t >= self.t[-1]:
            return self.goal.copy()
        if t <= self.t[0]:
            return self.x[0].copy()
        k = min(np.searchsorted(self.t, t, side="right") - 1, len(self.t) - 2)
        if t == self.t[k]:
            return self.x[k].copy()
        sol = solve_ivp(lambda tt, y: dyn_np(y, self.u_at(tt), self.p), (self.t[k], t), self.x[k],
                        rtol=1e-10, atol=1e-12, method="RK45")
        return sol.y[:, -1]

    def u_mean(self, a, b):
        # Exact integral of the piecewise constant / linear input (fine quadrature of it).
        pts = sorted(set([a, b] + [tk for tk in self.t if a < tk < b] + ([self.t[-1]] if a < self.t[-1] < b else [])))
        acc = 0.0
        for lo, hi in zip(pts[:-1], pts[1:]):
            mid = 0.5 * (lo + hi)
            if mid >= self.t[-1]:
                acc += self.u_goal * (hi - lo)
            elif self.hold == "zoh":
                acc += self.u_at(mid) * (hi - lo)
            else:
                acc += 0.5 * (self.u_at(lo + 1e-15) + self.u_at(hi - 1e-15)) * (hi - lo)
        return acc / (b - a)


def care_goal(ref, q, r):
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    f = dyn_ca(x, u, ref.p)
    A = np.array(ca.Function("A", [x, u], [ca.jacobian(f, x)])(ref.goal, ref.u_goal))
    B = np.array(ca.Function("B", [x, u], [ca.jacobian(f, u)])(ref.goal, ref.u_goal))
    return scipy.linalg.solve_continuous_are(A, B, q, np.array([[r]]))


def track(req):
    ref = Ref(req["reference"])
    N = int(req["horizon"])
    h = float(req["period"])
    Q = np.array(req["q"], float)
    R = float(req["r"])
    umax = float(req["u_max"])
    duration = float(req.get("duration", ref.t[-1] - ref.t[0]))
    plant_p = req.get("plant_params", ref.p)
    P = np.array(req["p"], float) if req.get("p") is not None else care_goal(ref, Q, R)
    steps = int(round(duration / h))
    substeps = int(req.get("substeps", 2))
    if req.get("max_steps") is not None:
        steps = min(steps, int(req["max_steps"]))

    # NLP with parameters: x0 (4), x_ref at τ_1..τ_N (4N), ū (N).
    X = ca.MX.sym("X", 4, N + 1)
    DU = ca.MX.sym("DU", N)
    X0 = ca.MX.sym("X0", 4)
    XR = ca.MX.sym("XR", 4, N + 1)
    UB = ca.MX.sym("UB", N)
    xs = ca.MX.sym("xs", 4)
    us = ca.MX.sym("us")
    F = ca.Function("F", [xs, us], [rk4_ca(lambda a, b: dyn_ca(a, b, ref.p), xs, us, h, substeps)])
    J = 0
    g = [X[:, 0] - X0]
    for k in range(N):
        e = X[:, k] - XR[:, k]
        J += h * (ca.mtimes([e.T, Q, e]) + R * DU[k] ** 2)
        g.append(X[:, k + 1] - F(X[:, k], UB[k] + DU[k]))
    eN = X[:, N] - XR[:, N]
    J += ca.mtimes([eN.T, P, eN])
    # Input bounds on the total torque as linear constraints: -umax <= ū + du <= umax.
    g.append(UB + DU)
    w = ca.vertcat(ca.reshape(X, -1, 1), DU)
    par = ca.vertcat(X0, ca.reshape(XR, -1, 1), UB)
    nlp = {"x": w, "f": J, "g": ca.vertcat(*g), "p": par}
    solver = ca.nlpsol("S", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
                                            "ipopt.tol": 1e-8, "ipopt.max_iter": 200})
    ng = 4 * (N + 1) + N
    lbg = np.concatenate([np.zeros(4 * (N + 1)), -umax * np.ones(N)])
    ubg = np.concatenate([np.zeros(4 * (N + 1)), umax * np.ones(N)])

    # Reference at the control grid (one integration per grid point).
    t0 = ref.t[0]
    grid_n = steps + N + 2
    xr_grid = np.array([ref.x_at(t0 + i * h) for i in range(grid_n)])
    ub_grid = np.array([ref.u_mean(t0 + i * h, t0 + (i + 1) * h) for i in range(grid_n)])

    x = np.array(req.get("x0", ref.x[0]), float)
    w0 = None
    times, cpu_times, errs, us_applied, statuses = [], [], [], [], []
    for i in range(steps):
        t = t0 + i * h
        xr = xr_grid[i:i + N + 1].T
        # Unwrap the measured angles next to the reference so the NLP sees the small error.
        xm = x.copy()
        xm[0] = xr[0, 0] + wrap(x[0] - xr[0, 0])
        xm[1] = xr[1, 0] + wrap(x[1] - xr[1, 0])
        ubar = ub_grid[i:i + N]
        pv = np.concatenate([xm, xr.T.reshape(-1), ubar])
        if w0 is None:
            w0 = np.concatenate([xr.T.reshape(-1), np.zeros(N)])
        c0, w_start = time.process_time(), time.perf_counter()
        sol = solver(x0=w0, p=pv, lbg=lbg, ubg=ubg)
        times.append(time.perf_counter() - w_start)
        cpu_times.append(time.process_time() - c0)
        statuses.append(solver.stats()["return_status"])
        wopt = np.array(sol["x"]).ravel()
        du = wopt[4 * (N + 1):]
        u = float(np.clip(ubar[0] + du[0], -umax, umax))
        # Warm start: shift states and inputs by one period.
        Xo = wopt[:4 * (N + 1)].reshape(N + 1, 4)
        Xs = np.vstack([Xo[1:], Xo[-1:]])
        dus = np.concatenate([du[1:], du[-1:]])
        w0 = np.concatenate([Xs.reshape(-1), dus])
        errs.append(float(np.linalg.norm(state_err(x, xr_grid[i]))))
        us_applied.append(u)
        sol_p = solve_ivp(lambda tt, y: dyn_np(y, u, plant_p), (t, t + h), x, rtol=1e-10, atol=1e-12, method="RK45")
        x = sol_p.y[:, -1]
    t_final = t0 + steps * h
    final_err = float(np.linalg.norm(state_err(x, xr_grid[steps])))
    errs.append(final_err)
    arr = np.array(times)
    return {
        "final_error": final_err,
        "final_error_to_goal": float(np.linalg.norm(state_err(x, ref.goal))),
        "max_tracking_error": float(max(errs)),
        "t_final": t_final,
        "steps": steps,
        "x_final": x.tolist(),
        "energy": float(sum(u * u * h for u in us_applied)),
        "max_abs_u": float(max(abs(u) for u in us_applied)) if us_applied else 0.0,
        "solve_time_s": {"median": float(np.median(arr)), "p99": float(np.percentile(arr, 99)), "max": float(arr.max()),
                         "mean": float(arr.mean())},
        "cpu_time_s": {"median": float(np.median(cpu_times)), "mean": float(np.mean(cpu_times))},
        "statuses": sorted(set(statuses)),
        "p": P.tolist(),
    }


def solve_once(req):
    """The NMPC problem of one step, solved to convergence (the same NLP as `track`)."""
    ref = Ref(req["reference"])
    N, h, sub = int(req["horizon"]), float(req["period"]), int(req["substeps"])
    Q, R, umax = np.array(req["q"], float), float(req["r"]), float(req["u_max"])
    t0 = float(req["t0"])
    P = np.array(req["p"], float) if req.get("p") is not None else care_goal(ref, Q, R)
    xr = np.array([ref.x_at(t0 + k * h) for k in range(N + 1)]).T
    ubar = np.array([ref.u_mean(t0 + k * h, t0 + (k + 1) * h) for k in range(N)])
    x = np.array(req["x0"], float)
    x[0] = xr[0, 0] + wrap(x[0] - xr[0, 0])
    x[1] = xr[1, 0] + wrap(x[1] - xr[1, 0])
    opti = ca.Opti()
    X = opti.variable(4, N + 1)
    U = opti.variable(N)
    F = lambda a, b: rk4_ca(lambda s, v: dyn_ca(s, v, ref.p), a, b, h, sub)
    J = 0
    for k in range(N):
        e = X[:, k] - xr[:, k]
        J += h * (ca.mtimes([e.T, Q, e]) + R * (U[k] - ubar[k]) ** 2)
        opti.subject_to(X[:, k + 1] == F(X[:, k], U[k]))
    eN = X[:, N] - xr[:, N]
    J += ca.mtimes([eN.T, P, eN])
    opti.minimize(J)
    opti.subject_to(X[:, 0] == x)
    opti.subject_to(opti.bounded(-umax, U, umax))
    opti.set_initial(X, xr)
    opti.set_initial(U, np.clip(ubar, -umax, umax))
    opti.solver("ipopt", {"print_time": 0}, {"print_level": 0, "sb": "yes", "max_iter": 500, "tol": 1e-12})
    sol = opti.solve()
    return {"u": np.array(sol.value(U)).ravel().tolist(), "x": np.array(sol.value(X)).T.tolist(),
            "cost": float(sol.value(J)), "status": opti.stats()["return_status"],
            "iterations": int(opti.stats()["iter_count"]), "p": P.tolist()}


def make_reference(T=5.0, N=100):
    p = {"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0, "lc1": 0.5, "lc2": 0.5, "I1": 1.0, "I2": 1.0, "g": 9.81}
    h = T / N
    opti = ca.Opti()
    X = opti.variable(4, N + 1)
    U = opti.variable(N)
    opti.minimize(h * ca.sumsqr(U))
    for k in range(N):
        opti.subject_to(X[:, k + 1] == rk4_ca(lambda a, b: dyn_ca(a, b, p), X[:, k], U[k], h, 8))
    opti.subject_to(X[:, 0] == np.zeros(4))
    opti.subject_to(X[:, N] == np.array([np.pi, 0, 0, 0]))
    opti.subject_to(opti.bounded(-5, U, 5))
    ts = np.linspace(0, 1, N + 1)
    opti.set_initial(X[0, :], np.pi * ts)
    opti.set_initial(U, 2.0 * np.sin(np.linspace(0, 4 * np.pi, N)))
    opti.solver("ipopt", {"print_time": 0}, {"print_level": 0, "sb": "yes", "max_iter": 3000, "tol": 1e-10})
    sol = opti.solve()
    xs = np.array(sol.value(X)).T
    us = np.array(sol.value(U)).ravel()
    # Re-integrate the knots with the zoh inputs so the file is a consistent trajectory of the model.
    x = np.zeros(4)
    knots = [x.tolist()]
    for k in range(N):
        s = solve_ivp(lambda tt, y: dyn_np(y, us[k], p), (k * h, (k + 1) * h), x, rtol=1e-11, atol=1e-12)
        x = s.y[:, -1]
        knots.append(x.tolist())
    return {"t": [k * h for k in range(N + 1)], "x": knots, "u": us.tolist(), "hold": "zoh", "params": p,
            "solver": {"producer": "peers/mpc_casadi.py make-reference", "ipopt": "multiple shooting RK4 x8",
                       "knots": "re-integrated with solve_ivp rtol 1e-11",
                       "ocp_end_error": float(np.linalg.norm(xs[-1] - np.array([np.pi, 0, 0, 0]))),
                       "reintegrated_end_error": float(np.linalg.norm(x - np.array([np.pi, 0, 0, 0])))}}


def main():
    mode = sys.argv[1] if len(sys.argv) > 1 else "track"
    if mode == "track":
        out = track(json.load(sys.stdin))
    elif mode == "solve":
        out = solve_once(json.load(sys.stdin))
    elif mode == "make-reference":
        T = float(sys.argv[2]) if len(sys.argv) > 2 else 5.0
        N = int(sys.argv[3]) if len(sys.argv) > 3 else 100
        out = make_reference(T, N)
    else:
        raise SystemExit(f"unknown mode {mode}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
