#!/usr/bin/env python3
"""Times Cyclone DDS's Python serializer on the messages of benches/cdr.rs (same values), for the
speed ratio in BENCHMARKS.md. Types are generated from the .msg files as in cdr_cyclone.py.

stdout: ``{"<case>": {"serialize_s": per call, "deserialize_s": per call, "bytes": n}, ...}``
(best of 5 repeats of N calls each).
"""
import json
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from cdr_cyclone import Types  # noqa: E402
from cyclonedds.idl._support import Endianness  # noqa: E402

CASES = {
    "joint_state": ("sensor_msgs", "JointState", {
        "header": {"stamp": {"sec": 12, "nanosec": 340_000_000}, "frame_id": ""},
        "name": ["shoulder", "elbow"], "position": [3.1, -0.05], "velocity": [0.2, 0.01], "effort": [1.5, 0.0]}),
    "hybrid_status": ("acrobot_msgs", "HybridStatus", {
        "header": {"stamp": {"sec": 12, "nanosec": 340_000_000}, "frame_id": ""}, "mode": "balance",
        "active_candidate": "lqr", "effort": 1.5, "state_stamp": {"sec": 12, "nanosec": 320_000_000},
        "switch_count": 1, "last_switch_stamp": {"sec": 4, "nanosec": 0}, "candidates": ["lqr", "mpc"],
        "candidate_age": [0.0, 0.02], "candidate_stale": [False, False], "fallback": False,
        "fallback_reason": 0, "fallback_detail": ""}),
}


def best(f, n):
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            f()
        times.append((time.perf_counter() - t0) / n)
    return min(times)


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 5000
    types = Types()
    out = {}
    for case, (pkg, name, value) in CASES.items():
        obj = types.build(pkg, name, value)
        cls = types.get(pkg, name)[1]
        data = obj.serialize(endianness=Endianness.Little, use_version_2=False)
        out[case] = {
            "serialize_s": best(lambda: obj.serialize(endianness=Endianness.Little, use_version_2=False), n),
            "deserialize_s": best(lambda: cls.deserialize(data), n),
            "bytes": len(data),
        }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
