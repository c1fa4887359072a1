"""Independent re-implementation of the RL hybrid (issue 8) for tests/tests/hybrid_rl.rs.

Reads one JSON object on stdin:
  {"swingup": dir, "balance": dir, "level": c_in, "lqr_q": [4], "lqr_r": r,
   "starts": [[4], ...], "duration": T, "hold": 10, "probe_states": [[4], ...]}
and prints one JSON object:
  {"probe_torques": {"swingup": [...], "balance": [...]}, "s_matrix": [[4]x4],
   "runs": [{"success", "switch_time_s", "stayed_from_s", "region_reached_s", "events"}], "success_rate": f}

Nothing here comes from the Rust code: the policies run in numpy straight from the
safetensors file and the sidecar's documented formula; the plant is the course notebook's
`acrobot_dynamics` integrated with scipy's solve_ivp (RK45, tight tolerances) with the
torque held over each control period; S is python-control's `lqr` on the linearization
(central finite differences of the notebook dynamics at the upright); the switching rule
is the one the issue describes (course region as gate and V = e'Se <= c_in; back to
swing-up outside 1.5x the region or V > 4 c_in, after a 0.5 s dwell).
"""

import json
import sys

import control as ctl
import numpy as np
from safetensors.numpy import load_file
from scipy.integrate import solve_ivp

P = dict(m1=1.0, m2=1.0, l1=1.0, l2=1.0, lc1=0.5, lc2=0.5, I1=1.0, I2=1.0, g=9.81)


def acrobot_dynamics(t, x, u, params=P):
    """The course notebook's acrobot_dynamics, verbatim in substance."""
    th1, th2, omega1, omega2 = x
    m1, m2, l1, lc1, lc2, I1, I2, g = (params[k] for k in ["m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g"])
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * np.cos(th2)) + I1 + I2
    d2 = m2 * (lc2**2 + l1 * lc2 * np.cos(th2)) + I2
    phi2 = m2 * lc2 * g * np.cos(th1 + th2 - np.pi / 2)
    phi1 = (-m2 * l1 * lc2 * omega2**2 * np.sin(th2) - 2 * m2 * l1 * lc2 * omega1 * omega2 * np.sin(th2)
            + (m1 * lc1 + m2 * l1) * g * np.cos(th1 - np.pi / 2) + phi2)
    den = m2 * lc2**2 + I2 - d2**2 / d1
    th2_dd = (u + (d2 / d1) * phi1 - m2 * l1 * lc2 * omega1**2 * np.sin(th2) - phi2) / den
    th1_dd = -(d2 * th2_dd + phi1) / d1
    return np.array([omega1, omega2, th1_dd, th2_dd])


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


class NumpyPolicy:
    """policy.json's `numpy` recipe."""

    def __init__(self, d):
        side = json.load(open(f"{d}/policy.json"))
        assert side["activation"] == "tanh", side["activation"]
        t = load_file(f"{d}/{side['weights']}")
        n = len(side["architecture"]["pi"])
        self.layers = [(t[f"mlp_extractor.policy_net.{2 * k}.weight"], t[f"mlp_extractor.policy_net.{2 * k}.bias"]) for k in range(n)]
        self.head = (t["action_net.weight"], t["action_net.bias"])
        self.norm = side["obs_normalization"]
        sp = side["action_space"]
        self.low, self.high = sp["low"][0], sp["high"][0]
        self.dt = side["task"]["acrobot"]["dt"]

    def __call__(self, x):
        obs = np.array([np.cos(x[0]), np.sin(x[0]), np.cos(x[1]), np.sin(x[1]), x[2], x[3]], dtype=np.float32)
        o = obs.astype(np.float64)
        if self.norm is not None:
            n = self.norm
            o = np.clip((o - np.array(n["mean"])) / np.sqrt(np.array(n["var"]) + n["epsilon"]), -n["clip_obs"], n["clip_obs"])
        h = o.astype(np.float32)
        for w, b in self.layers:
            h = np.tanh(w @ h + b)
        z = self.head[0] @ h + self.head[1]
        return float(np.clip(z[0], self.low, self.high))


def lqr_s(q, r):
    x0, u0 = np.array([np.pi, 0.0, 0.0, 0.0]), 0.0
    h = 1e-6
    a = np.zeros((4, 4))
    for i in range(4):
        e = np.zeros(4)
        e[i] = h
        a[:, i] = (acrobot_dynamics(0, x0 + e, u0) - acrobot_dynamics(0, x0 - e, u0)) / (2 * h)
    b = ((acrobot_dynamics(0, x0, u0 + h) - acrobot_dynamics(0, x0, u0 - h)) / (2 * h)).reshape(4, 1)
    _, s, _ = ctl.lqr(a, b, np.diag(q), np.array([[r]]))
    return np.asarray(s)


def in_region(x, scale=1.0):
    return (abs(wrap(x[0] - np.pi)) < 0.25 * scale and abs(wrap(x[1])) < 0.5 * scale
            and abs(x[2]) < 1.0 * scale and abs(x[3]) < 1.0 * scale)


def run(x0, sw, ba, s, level, duration, hold, u_max=5.0):
    dt = sw.dt
    n = int(round(duration / dt))
    x = np.array(x0, dtype=float)
    mode, last_switch, events = "swingup", None, []
    xs, ts = [x.copy()], [0.0]
    for k in range(n):
        t = k * dt
        e = np.array([wrap(x[0] - np.pi), wrap(x[1]), x[2], x[3]])
        v = e @ s @ e
        dwell_ok = last_switch is None or t - last_switch >= 0.5
        new = mode
        if mode == "swingup" and in_region(x) and v <= level:
            new = "stabilize"
        elif mode == "stabilize" and dwell_ok and (not in_region(x, 1.5) or v > 4 * level):
            new = "swingup"
        if new != mode:
            mode, last_switch = new, t
            events.append((t, mode))
        u = float(np.clip((sw if mode == "swingup" else ba)(x), -u_max, u_max))
        sol = solve_ivp(lambda _t, y: acrobot_dynamics(_t, y, u), [t, t + dt], x, method="RK45", rtol=1e-9, atol=1e-10)
        x = sol.y[:, -1]
        xs.append(x.copy())
        ts.append((k + 1) * dt)
    switches = [t for t, m in events if m == "stabilize"]
    # The study's success definition, written from its text: the run ends within
    # eps = (0.1, 0.1, 0.5, 0.5) of upright (angles wrapped), the final uninterrupted stay in
    # the course region lasts >= hold, and the hybrid is in stabilize at every decision of
    # the last `hold` seconds.
    inside = [in_region(xx) for xx in xs]
    reached = next((tt for tt, ok in zip(ts, inside) if ok), None)
    stayed_from = None
    if inside[-1]:
        k0 = len(inside) - 1
        while k0 > 0 and inside[k0 - 1]:
            k0 -= 1
        stayed_from = ts[k0]
    held = ts[-1] - stayed_from if stayed_from is not None else 0.0
    xf = xs[-1]
    ef = [abs(wrap(xf[0] - np.pi)), abs(wrap(xf[1])), abs(xf[2]), abs(xf[3])]
    near = all(e < tol for e, tol in zip(ef, [0.1, 0.1, 0.5, 0.5]))
    modes_at = []  # the mode decided at each control time
    m = "swingup"
    ev = iter(events)
    nxt = next(ev, None)
    for k in range(n):
        while nxt is not None and nxt[0] <= k * dt + 1e-12:
            m = nxt[1]
            nxt = next(ev, None)
        modes_at.append((k * dt, m))
    window = [mm for tt, mm in modes_at if tt >= ts[-1] - hold - 1e-9]
    stabilizing = bool(window) and all(mm == "stabilize" for mm in window)
    success = reached is not None and held >= hold - 1e-9 and near and stabilizing
    return {"success": bool(success), "switch_time_s": switches[0] if switches else None,
            "stayed_from_s": stayed_from, "region_reached_s": reached,
            "events": [[tt, mm] for tt, mm in events]}


def main():
    req = json.load(sys.stdin)
    sw, ba = NumpyPolicy(req["swingup"]), NumpyPolicy(req["balance"])
    s = lqr_s(req["lqr_q"], req["lqr_r"])
    probes = req.get("probe_states", [])
    out = {
        "probe_torques": {"swingup": [sw(np.array(x)) for x in probes], "balance": [ba(np.array(x)) for x in probes]},
        "s_matrix": s.tolist(),
    }
    runs = [run(x0, sw, ba, s, req["level"], req["duration"], req.get("hold", 10.0)) for x0 in req.get("starts", [])]
    out["runs"] = runs
    out["success_rate"] = sum(r["success"] for r in runs) / len(runs) if runs else None
    print(json.dumps(out))


if __name__ == "__main__":
    main()
