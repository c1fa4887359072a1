"""Times Gymnasium's Acrobot-v1 (gym.make, so with TimeLimit + checkers, as users run it)
stepping the same action pattern as our bench; also the raw AcrobotEnv.

usage: gym_bench.py [STEPS]   stdout: {"gym_make_steps_per_s", "raw_env_steps_per_s", "steps"}
"""
import json
import sys
import time

import gymnasium as gym
from gymnasium.envs.classic_control.acrobot import AcrobotEnv


def run(env, steps):
    env.reset(seed=0)
    t0 = time.perf_counter()
    for i in range(steps):
        _, _, term, trunc, _ = env.step((i // 3) % 3)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def main():
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 50_000
    made = run(gym.make("Acrobot-v1"), steps)
    raw = run(AcrobotEnv(), steps)
    print(json.dumps({"gym_make_steps_per_s": made, "raw_env_steps_per_s": raw, "steps": steps}))


if __name__ == "__main__":
    main()
