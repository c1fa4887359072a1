"""Times stable-baselines3 PPO on Acrobot-v1 with SB3's defaults (MlpPolicy 64-64 tanh, n_steps 2048,
batch 64, 10 epochs, lr 3e-4, gamma 0.99, gae_lambda 0.95, clip 0.2), torch on 1 thread, DummyVecEnv —
the reference for `cargo bench -p acrobot_rl --bench sb3` (PPO env steps/s, rollout + update).

Runs in .venv-bench (scripts/setup-bench-venv), not .venv-peers: torch is several GB.

usage: sb3_bench.py [--envs 1,8] [--iters 2] [--warmup 1] [--seed 0]
stdout: {"sb3_version", "torch_version", "torch_threads", "runs": [{"n_envs", "timesteps",
         "seconds", "steps_per_s"}], "sb3_ppo_steps_per_s_<n>env": ...}

Timing: one warm-up iteration (`learn(n_envs * n_steps)`), then `iters` more iterations are timed
(wall clock around `learn(..., reset_num_timesteps=False)`), so model construction, the first
rollout's allocations and torch's lazy init are excluded.
"""
import argparse
import json
import time

import torch

torch.set_num_threads(1)
torch.set_num_interop_threads(1)

import gymnasium as gym  # noqa: E402
import stable_baselines3  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402


def time_ppo(n_envs, iters, warmup, seed):
    env = make_vec_env("Acrobot-v1", n_envs=n_envs, seed=seed, vec_env_cls=DummyVecEnv)
    model = PPO("MlpPolicy", env, n_steps=2048, batch_size=64, n_epochs=10, seed=seed, device="cpu", verbose=0)
    per_iter = n_envs * model.n_steps
    if warmup:
        model.learn(warmup * per_iter)
    t0 = time.perf_counter()
    model.learn(iters * per_iter, reset_num_timesteps=False)
    dt = time.perf_counter() - t0
    env.close()
    steps = iters * per_iter
    return {"n_envs": n_envs, "timesteps": steps, "seconds": dt, "steps_per_s": steps / dt}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", default="1,8")
    ap.add_argument("--iters", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    out = {
        "sb3_version": stable_baselines3.__version__,
        "torch_version": torch.__version__,
        "gymnasium_version": gym.__version__,
        "torch_threads": torch.get_num_threads(),
        "iters": a.iters,
        "runs": [],
    }
    for n in [int(s) for s in a.envs.split(",") if s]:
        r = time_ppo(n, a.iters, a.warmup, a.seed)
        out["runs"].append(r)
        out[f"sb3_ppo_steps_per_s_{n}env"] = r["steps_per_s"]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
