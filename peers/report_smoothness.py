"""Independent torque-smoothness numbers of a recorded run (issue 8, Task 6 discussion).

usage: report_smoothness.py FILE.mcap

Reads the bag with `mcap` + `mcap_ros2` (not our reader) and computes with numpy, from the
applied torque u_k = /joint_states effort[1] at stamps t_k (relative to the first):
  max_du, max_du_t   max |u_{k+1} - u_k| and t_{k+1} where it happens (first maximum)
  p95_du             the sorted nonzero |du| at index floor(0.95 (n - 1) + 0.5)
  total_variation    sum |du|
  switch_t           first change of /hybrid/status mode (stamp relative to the first joint state)
  switch_du          max |du| over pairs with t_{k+1} in [switch_t, switch_t + 0.06]
Non-finite |du| are skipped. Prints one JSON object.
"""
import json
import sys

import numpy as np
from mcap_ros2.reader import read_ros2_messages


def main():
    path = sys.argv[1]
    t, u, hyb = [], [], []
    with open(path, "rb") as f:
        for m in read_ros2_messages(f, topics=["/joint_states", "/hybrid/status"]):
            msg = m.ros_msg
            ts = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if m.channel.topic == "/joint_states":
                t.append(ts)
                u.append(msg.effort[1])
            else:
                hyb.append((ts, msg.mode))
    t0 = t[0]
    t = np.array(t) - t0
    u = np.array(u)
    du = np.abs(np.diff(u))
    tk = t[1:]
    ok = np.isfinite(du)
    du, tk = du[ok], tk[ok]
    out = {"max_du": 0.0, "max_du_t": 0.0, "p95_du": 0.0, "total_variation": float(du.sum()), "switch_t": None, "switch_du": None}
    if du.size and du.max() > 0:
        k = int(np.argmax(du))
        out["max_du"], out["max_du_t"] = float(du[k]), float(tk[k])
    nz = np.sort(du[du > 0])
    if nz.size:
        out["p95_du"] = float(nz[int(np.floor(0.95 * (nz.size - 1) + 0.5))])
    for (a, ma), (b, mb) in zip(hyb, hyb[1:]):
        if ma != mb:
            out["switch_t"] = b - t0
            break
    if out["switch_t"] is not None:
        s = out["switch_t"]
        w = (tk >= s - 1e-9) & (tk <= s + 0.06)
        if w.any():
            out["switch_du"] = float(du[w].max())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
