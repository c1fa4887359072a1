"""The course's way (Task 3.1): python-control `solve_ocp` on the nonlinear Acrobot.

min int u^2 dt, x(0) = 0, x(T) = [pi, 0, 0, 0] as a terminal constraint, |u| <= u_max,
`timepts` = linspace(0, T, --timepts), default shooting method, initial guess (x0, 0).
The returned inputs are replayed (linear interpolation between timepts, as python-control
does) with scipy solve_ivp RK45 at rtol 1e-10 and the terminal error is reported.
Prints one JSON object: success, cost, terminal_error, max_abs_u, solve_time_s.
"""
import argparse
import json
import math
import sys
import time

import control as ct
import control.optimal as opt
import numpy as np
from scipy.integrate import solve_ivp

P = dict(m1=1.0, m2=1.0, l1=1.0, lc1=0.5, lc2=0.5, I1=1.0, I2=1.0, g=9.81)


def acrobot_dynamics(t, x, u, params=P):
    th1, th2, w1, w2 = x
    m1, m2, l1, lc1, lc2, I1, I2, g = (params[k] for k in ["m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"])
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * np.cos(th2)) + I1 + I2
    d2 = m2 * (lc2**2 + l1 * lc2 * np.cos(th2)) + I2
    phi2 = m2 * lc2 * g * np.cos(th1 + th2 - np.pi / 2)
    phi1 = (-m2 * l1 * lc2 * w2**2 * np.sin(th2) - 2 * m2 * l1 * lc2 * w1 * w2 * np.sin(th2)
            + (m1 * lc1 + m2 * l1) * g * np.cos(th1 - np.pi / 2) + phi2)
    den = m2 * lc2**2 + I2 - d2**2 / d1
    th2dd = (u + (d2 / d1) * phi1 - m2 * l1 * lc2 * w1**2 * np.sin(th2) - phi2) / den
    th1dd = -(d2 * th2dd + phi1) / d1
    return np.array([w1, w2, th1dd, th2dd])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--horizon", type=float, default=5.0)
    ap.add_argument("--timepts", type=int, default=21)
    ap.add_argument("--u-max", type=float, default=5.0)
    a = ap.parse_args()
    T = a.horizon
    sys_ = ct.nlsys(lambda t, x, u, params: acrobot_dynamics(t, x, u[0]), None, inputs=1, states=4, outputs=4, name="acrobot")
    x0 = np.zeros(4)
    xf = np.array([math.pi, 0.0, 0.0, 0.0])
    timepts = np.linspace(0.0, T, a.timepts)
    cost = opt.quadratic_cost(sys_, np.zeros((4, 4)), np.eye(1))
    constraints = [opt.input_range_constraint(sys_, [-a.u_max], [a.u_max])]
    terminal = [opt.state_range_constraint(sys_, xf, xf)]
    t0 = time.perf_counter()
    res = opt.solve_ocp(sys_, timepts, x0, cost, constraints, terminal_constraints=terminal, initial_guess=(x0, np.zeros(1)),
                        print_summary=False)
    dt = time.perf_counter() - t0
    u = np.asarray(res.inputs).reshape(-1)
    ufun = lambda t: np.interp(t, timepts, u)
    sim = solve_ivp(lambda t, x: acrobot_dynamics(t, x, ufun(t)), [0.0, T], x0, method="RK45", rtol=1e-10, atol=1e-12,
                    max_step=T / (a.timepts - 1) / 4)
    term = float(np.linalg.norm(sim.y[:, -1] - xf))
    # int u^2 dt of the linearly interpolated input (exact for piecewise-linear u).
    h = np.diff(timepts)
    cost_int = float(np.sum(h * (u[:-1] ** 2 + u[:-1] * u[1:] + u[1:] ** 2) / 3.0))
    out = {"solver": "python-control " + ct.__version__ + " solve_ocp (shooting, SLSQP)", "success": bool(res.success),
           "message": str(res.message), "cost": cost_int, "cost_reported": float(res.cost), "terminal_error": term,
           "max_abs_u": float(np.max(np.abs(u))), "solve_time_s": dt, "timepts": a.timepts}
    json.dump(out, sys.stdout)
    print()


if __name__ == "__main__":
    main()
