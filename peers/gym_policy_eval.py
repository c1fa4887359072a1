"""Run one of our policy files with numpy only, in the real Gymnasium Acrobot-v1 (+ the
course's wrappers as the sidecar's task says), deterministic actions.

usage: gym_policy_eval.py POLICY_DIR EPISODES SEED    (episode i: env.reset(seed=SEED + i))
stdout: {"mean_reward", "std_reward", "success_rate", "mean_length", "episodes", "rewards", "lengths"}
"""
import json
import os
import sys

import numpy as np
from safetensors.numpy import load_file

from gym_wrappers import make_env


def load(policy_dir):
    side = json.load(open(os.path.join(policy_dir, "policy.json")))
    assert side["format"] == "acrobot-rl-policy/1", side["format"]
    assert side["activation"] == "tanh"
    w = load_file(os.path.join(policy_dir, side["weights"]))
    n_hidden = len(side["architecture"]["pi"])
    layers = [(w[f"mlp_extractor.policy_net.{2 * k}.weight"], w[f"mlp_extractor.policy_net.{2 * k}.bias"]) for k in range(n_hidden)]
    head = (w["action_net.weight"], w["action_net.bias"])
    norm = side.get("obs_normalization")
    dist = side["distribution"]

    def act(obs):
        o = np.asarray(obs, dtype=np.float32)
        if norm is not None:
            o = np.clip((o.astype(np.float64) - np.array(norm["mean"])) / np.sqrt(np.array(norm["var"]) + norm["epsilon"]),
                        -norm["clip_obs"], norm["clip_obs"]).astype(np.float32)
        h = o
        for W, b in layers:
            h = np.tanh(W @ h + b)
        z = head[0] @ h + head[1]
        if dist["type"] == "categorical":
            return int(np.argmax(z))
        return np.clip(z, np.array(dist["low"], dtype=np.float32), np.array(dist["high"], dtype=np.float32))

    return side, act


def main():
    policy_dir, episodes, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    side, act = load(policy_dir)
    task = side["task"]
    rewards, lengths, succ = [], [], 0
    for i in range(episodes):
        env, base = make_env(task)
        obs, _ = env.reset(seed=seed + i)
        total, n = 0.0, 0
        while True:
            obs, r, term, trunc, _ = env.step(act(obs))
            total += float(r)
            n += 1
            if term or trunc:
                c1, s1, c2, s2 = [float(v) for v in obs[:4]]
                h = np.float32(-obs[0] - (obs[0] * obs[2] - obs[1] * obs[3]))
                kind = task.get("reward", {"kind": "gym"})["kind"]
                if kind == "gym":
                    succ += int(term)
                elif kind == "ocp":
                    succ += int(h >= task["reward"]["success_height_threshold"])
                else:
                    succ += int(h >= task["reward"]["success_height"])
                break
        rewards.append(total)
        lengths.append(n)
    r = np.array(rewards)
    print(json.dumps({"mean_reward": float(r.mean()), "std_reward": float(r.std()), "success_rate": succ / episodes,
                      "mean_length": float(np.mean(lengths)), "episodes": episodes, "rewards": rewards,
                      "lengths": lengths}))


if __name__ == "__main__":
    main()
