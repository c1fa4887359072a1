#!/usr/bin/env python3
"""URDF reference: yourdfpy parses our generated acrobot URDF and computes its forward kinematics.

stdin: ``{"urdf": "<robot ...>", "configs": [[theta1, theta2], ...]}``
stdout: ``{"valid": bool, "links": {name: {"mass", "com_origin" (4x4), "inertia" (3x3)} | null},
"joints": {name: {"type", "parent", "child", "axis", "origin" (4x4), "limit": {...} | null}},
"configs": [{"cfg": [..], "poses": {frame: 4x4 pose in base_link}, "edges": {"parent->child": 4x4}}],
"actuated": [joint names], "version": ...}``
"""
import importlib.metadata
import json
import sys
import tempfile

import numpy as np
from yourdfpy import URDF


def mat(m):
    return np.asarray(m, dtype=float).tolist()


def main():
    req = json.load(sys.stdin)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf") as f:
        f.write(req["urdf"])
        f.flush()
        robot = URDF.load(f.name, build_scene_graph=True, load_meshes=False, build_collision_scene_graph=False)
    links = {}
    for name, link in robot.link_map.items():
        i = link.inertial
        origin = i.origin if i is not None and i.origin is not None else np.eye(4)
        links[name] = None if i is None else {"mass": i.mass, "com_origin": mat(origin), "inertia": mat(i.inertia)}
    joints = {}
    for name, j in robot.joint_map.items():
        lim = j.limit
        joints[name] = {
            "type": j.type, "parent": j.parent, "child": j.child,
            "axis": None if j.axis is None else mat(j.axis), "origin": mat(j.origin),
            "limit": None if lim is None else {"lower": lim.lower, "upper": lim.upper,
                                               "effort": lim.effort, "velocity": lim.velocity},
        }
    configs = []
    for cfg in req["configs"]:
        robot.update_cfg({name: np.float64(q) for name, q in zip(robot.actuated_joint_names, cfg)})
        poses = {frame: mat(robot.get_transform(frame, "base_link")) for frame in ("link1", "link2", "tip")}
        edges = {f"{j.parent}->{j.child}": mat(robot.get_transform(j.child, j.parent))
                 for j in robot.joint_map.values()}
        configs.append({"cfg": cfg, "poses": poses, "edges": edges})
    print(json.dumps({
        "valid": bool(robot.validate()),
        "links": links,
        "joints": joints,
        "configs": configs,
        "actuated": list(robot.actuated_joint_names),
        "version": importlib.metadata.version("yourdfpy"),
    }))


if __name__ == "__main__":
    main()
