"""Actions of one of our policy files for a sequence of measured states, with numpy only,
following the sidecar (policies/README.md): observation [cos th1, sin th1, cos th2, sin th2,
dth1, dth2] of each state, the observation/torque stack when the sidecar has
`observation_history` (layout and reset rule from the sidecar), VecNormalize, the tanh MLP.

usage: policy_actions.py POLICY_DIR < {"states": [[th1, th2, w1, w2], ...]}
       (the states are consecutive control periods of one run, the first one starts it)
stdout: {"actions": [u0, u1, ...], "obs_dim": n}
"""
import json
import sys

import numpy as np

from gym_policy_eval import load


def observation(x):
    th1, th2, w1, w2 = x
    return np.array([np.cos(th1), np.sin(th1), np.cos(th2), np.sin(th2), w1, w2], dtype=np.float32)


def run(policy_dir, states):
    side, act = load(policy_dir)
    hist = side.get("observation_history")
    k = hist["k"] if hist else None
    obs_list, u_list, out = [], [], []
    for x in states:
        o = observation(x)
        if k is None:
            full = o
        else:
            if not obs_list:  # reset: every slot the first observation, torques 0
                obs_list, u_list = [o] * k, [np.float32(0.0)] * k
            else:  # newest first: drop the oldest, push the torque just commanded and o
                obs_list = [o] + obs_list[:-1]
                u_list = [np.float32(out[-1])] + u_list[:-1]
            full = np.concatenate(obs_list + [np.array(u_list, dtype=np.float32)])
        assert full.shape[0] == side["obs_dim"], (full.shape, side["obs_dim"])
        a = act(full)
        out.append(float(np.asarray(a).reshape(-1)[0]))
    return out, side["obs_dim"]


def main():
    states = json.load(sys.stdin)["states"]
    actions, d = run(sys.argv[1], states)
    print(json.dumps({"actions": actions, "obs_dim": d}))


if __name__ == "__main__":
    main()
