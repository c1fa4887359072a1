"""Times one action of a policy file in numpy (the sidecar's recipe), for the Rust
policy-inference benchmark (acrobot_rl/benches/policy_inference.rs). Prints one JSON object:
{"numpy_us_per_action": f, "n": n, "policy": dir}. Usage: policy_inference_bench.py DIR [N]."""

import json
import sys
import time

import numpy as np
from safetensors.numpy import load_file


def main():
    d = sys.argv[1]
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 20000
    side = json.load(open(f"{d}/policy.json"))
    t = load_file(f"{d}/{side['weights']}")
    k = len(side["architecture"]["pi"])
    layers = [(t[f"mlp_extractor.policy_net.{2 * i}.weight"], t[f"mlp_extractor.policy_net.{2 * i}.bias"]) for i in range(k)]
    wa, ba = t["action_net.weight"], t["action_net.bias"]
    nm = side["obs_normalization"]
    mean, std = np.array(nm["mean"]), np.sqrt(np.array(nm["var"]) + nm["epsilon"])
    lo, hi = side["action_space"]["low"][0], side["action_space"]["high"][0]
    rng = np.random.default_rng(0)
    xs = rng.uniform(-3, 3, size=(n, 4))

    def act(x):
        obs = np.array([np.cos(x[0]), np.sin(x[0]), np.cos(x[1]), np.sin(x[1]), x[2], x[3]], dtype=np.float32)
        h = np.clip((obs - mean) / std, -nm["clip_obs"], nm["clip_obs"]).astype(np.float32)
        for w, b in layers:
            h = np.tanh(w @ h + b)
        return float(np.clip((wa @ h + ba)[0], lo, hi))

    for x in xs[:200]:
        act(x)
    t0 = time.perf_counter()
    for x in xs:
        act(x)
    dt = time.perf_counter() - t0
    print(json.dumps({"numpy_us_per_action": 1e6 * dt / n, "n": n, "policy": d}))


if __name__ == "__main__":
    main()
