"""Reference for the Acrobot-v1 port: real Gymnasium (+ the course's wrappers), step by step.

stdin: {"cases": [{"task": {TaskConfig JSON}, "initial_state": [4], "actions": [...]}
                  | {..., "torques": [...]}],
        "seeds": [int, ...]}
stdout: {"gymnasium": version, "cases": [[{"obs", "reward", "terminated", "truncated", "state"}, ...]],
         "resets": [{"seed", "obs", "state"}]}
Episodes stop at the first terminated/truncated step.
"""
import json
import sys

import gymnasium as gym
import numpy as np

from gym_wrappers import make_env


def main():
    req = json.load(sys.stdin)
    out_cases = []
    for case in req.get("cases", []):
        env, base = make_env(case["task"])
        env.reset(seed=0)
        base.state = np.array(case["initial_state"], dtype=np.float64)
        seq = case.get("actions")
        cont = seq is None
        if cont:
            seq = case["torques"]
        steps = []
        for a in seq:
            obs, r, term, trunc, _ = env.step(np.array([a], dtype=np.float32) if cont and case.get("as_array") else (float(a) if cont else int(a)))
            steps.append({"obs": [float(v) for v in obs], "reward": float(r), "terminated": bool(term), "truncated": bool(trunc),
                          "state": [float(v) for v in base.state]})
            if term or trunc:
                break
        out_cases.append(steps)
    resets = []
    for s in req.get("seeds", []):
        env = gym.make("Acrobot-v1")
        obs, _ = env.reset(seed=int(s))
        resets.append({"seed": s, "obs": [float(v) for v in obs], "state": [float(v) for v in env.unwrapped.state]})
    print(json.dumps({"gymnasium": gym.__version__, "cases": out_cases, "resets": resets}))


if __name__ == "__main__":
    main()
