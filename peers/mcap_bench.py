"""Python timing peer for the bags benchmark (issue 6).

usage: mcap_bench.py BAG_A.mcap BAG_B.mcap [--repeat N]

Times, best of N:
  read_metrics_s: read bag A with mcap + mcap_ros2 (read_ros2_messages), build the joint-state
                  series and compute the same core metrics with numpy (int u^2 dt with the torque
                  held over each step, peak |u|, tip height min/mean/max, first time in the
                  upright region);
  compare_s:      the same for both bags plus the three matplotlib figures as SVG (when
                  matplotlib is installed; otherwise null);
  write_10k_s:    writing 10 000 JointState messages with mcap_ros2's Writer.
Prints one JSON object; the metric values are included so the run can be checked.
"""
import io
import json
import sys
import tempfile
import time

import numpy as np


def series(path):
    from mcap_ros2.reader import read_ros2_messages

    t, x, u = [], [], []
    with open(path, "rb") as f:
        for m in read_ros2_messages(f, topics=["/joint_states"]):
            js = m.ros_msg
            t.append(js.header.stamp.sec + js.header.stamp.nanosec * 1e-9)
            x.append([js.position[0], js.position[1], js.velocity[0], js.velocity[1]])
            u.append(js.effort[1])
    return np.array(t) - t[0], np.array(x), np.array(u)


def metrics(t, x, u):
    dt = np.diff(t)
    int_u2 = float(np.sum(u[:-1] ** 2 * dt))
    tip = -np.cos(x[:, 0]) - np.cos(x[:, 0] + x[:, 1])
    e1 = (x[:, 0] - np.pi + np.pi) % (2 * np.pi) - np.pi
    e2 = (x[:, 1] + np.pi) % (2 * np.pi) - np.pi
    inside = (np.abs(e1) < 0.25) & (np.abs(e2) < 0.5) & (np.abs(x[:, 2]) < 1) & (np.abs(x[:, 3]) < 1)
    first = float(t[np.argmax(inside)]) if inside.any() else None
    return {"int_u2": int_u2, "peak_abs_u": float(np.max(np.abs(u))), "tip_min": float(tip.min()),
            "tip_mean": float(tip.mean()), "tip_max": float(tip.max()), "time_to_reach_s": first}


def figures(runs, out_dir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for name, cols in [("control_inputs", [None]), ("angles", [0, 1]), ("tip_height", ["tip"])]:
        fig, axes = plt.subplots(len(cols), 1, squeeze=False)
        for ax, c in zip(axes[:, 0], cols):
            for i, (t, x, u) in enumerate(runs):
                y = u if c is None else (-np.cos(x[:, 0]) - np.cos(x[:, 0] + x[:, 1]) if c == "tip" else x[:, c])
                ax.plot(t, y, label=f"run {i}")
            ax.legend()
        fig.savefig(f"{out_dir}/{name}.svg")
        plt.close(fig)


def write_10k(path):
    from mcap_ros2.writer import Writer

    schema_text = "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n" \
        "================================================================================\nMSG: std_msgs/Header\n" \
        "builtin_interfaces/Time stamp\nstring frame_id\n" \
        "================================================================================\nMSG: builtin_interfaces/Time\n" \
        "int32 sec\nuint32 nanosec\n"
    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("sensor_msgs/msg/JointState", schema_text)
        for k in range(10_000):
            w.write_message("/joint_states", schema, {
                "header": {"stamp": {"sec": k // 10000, "nanosec": (k % 10000) * 100000}, "frame_id": ""},
                "name": ["shoulder", "elbow"], "position": [k * 1e-3, 0.0], "velocity": [0.0, 0.0], "effort": [0.0, 0.0]},
                log_time=k, publish_time=k)
        w.finish()


def best(fn, n):
    b = float("inf")
    out = None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        b = min(b, time.perf_counter() - t0)
    return b, out


def main():
    a, b = sys.argv[1], sys.argv[2]
    n = int(sys.argv[sys.argv.index("--repeat") + 1]) if "--repeat" in sys.argv else 3
    rm_s, m = best(lambda: metrics(*series(a)), n)
    try:
        import matplotlib  # noqa: F401
        with tempfile.TemporaryDirectory() as d:
            cmp_s, _ = best(lambda: figures([series(a), series(b)], d), n)
    except ImportError:
        cmp_s = None
    with tempfile.TemporaryDirectory() as d:
        w_s, _ = best(lambda: write_10k(f"{d}/w.mcap"), n)
    print(json.dumps({"read_metrics_s": rm_s, "compare_s": cmp_s, "write_10k_s": w_s, "metrics": m}))


if __name__ == "__main__":
    main()
