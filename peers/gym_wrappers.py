"""The course notebook's Acrobot wrappers (Task 5.2 / 5.3), verbatim in behaviour.

Shared by the gym_* peers. Source: the course notebook's ContinuousAcrobotActionWrapper,
AcrobotOCPRewardWrapper and AcrobotSwingUpWrapper cells.
"""
import gymnasium as gym
import numpy as np
from gymnasium import spaces


class ContinuousAcrobotActionWrapper(gym.Wrapper):
    def __init__(self, env, torque_limit=5.0):
        super().__init__(env)
        self.torque_limit = float(torque_limit)
        self.action_space = spaces.Box(
            low=np.array([-self.torque_limit], dtype=np.float32),
            high=np.array([self.torque_limit], dtype=np.float32),
            dtype=np.float32,
        )
        self.unwrapped.last_u = 0.0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.unwrapped.last_u = 0.0
        return obs, info

    def step(self, action):
        if isinstance(action, np.ndarray):
            u = float(action.squeeze())
        else:
            u = float(action)
        u = np.clip(u, -self.torque_limit, self.torque_limit)
        self.unwrapped.last_u = u
        orig_avail = self.env.unwrapped.AVAIL_TORQUE.copy()
        self.env.unwrapped.AVAIL_TORQUE[:] = [u, u, u]
        obs, reward, terminated, truncated, info = self.env.step(1)
        self.env.unwrapped.AVAIL_TORQUE[:] = orig_avail
        return obs, reward, terminated, truncated, info


class AcrobotOCPRewardWrapper(gym.Wrapper):
    def __init__(self, env, Q_u=1.0, height_weight=5.0, terminal_bonus=200.0,
                 failure_penalty=0.0, success_height_threshold=1.8):
        super().__init__(env)
        self.Q_u = float(Q_u)
        self.height_weight = float(height_weight)
        self.terminal_bonus = float(terminal_bonus)
        self.failure_penalty = float(failure_penalty)
        self.success_height_threshold = float(success_height_threshold)

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        u = float(getattr(self.env.unwrapped, "last_u", 0.0))
        cos_th1, sin_th1, cos_th2, sin_th2, th1_dot, th2_dot = obs
        height = -cos_th1 - (cos_th1 * cos_th2 - sin_th1 * sin_th2)
        height_reward = self.height_weight * height
        control_cost = self.Q_u * (u ** 2)
        velocity_penalty = 0.01 * (th1_dot**2 + th2_dot**2)
        reward = height_reward - control_cost - velocity_penalty
        if height >= self.success_height_threshold:
            terminated = True
            reward += self.terminal_bonus
        else:
            terminated = False
        if truncated and self.failure_penalty != 0.0:
            reward -= self.failure_penalty
        return obs, reward, terminated, truncated, info


class AcrobotSwingUpWrapper(gym.Wrapper):
    def __init__(self, env, height_weight=10.0, control_cost=0.1, success_height=1.8,
                 success_bonus=100.0, downward_penalty=5.0, keep_base_termination=True):
        super().__init__(env)
        # Not in the notebook (which always keeps it): False ignores Acrobot-v1's own h > 1 termination.
        self.keep_base_termination = keep_base_termination
        self.height_weight = height_weight
        self.control_cost = control_cost
        self.success_height = success_height
        self.success_bonus = success_bonus
        self.downward_penalty = downward_penalty

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, info

    def _is_downward(self, th1):
        e_th1_down = min(np.abs(th1), np.abs(th1 - 2 * np.pi))
        return e_th1_down < 0.5

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        cos_th1, sin_th1, cos_th2, sin_th2, th1_dot, th2_dot = obs
        th1 = np.arctan2(sin_th1, cos_th1)
        height = -cos_th1 - (cos_th1 * cos_th2 - sin_th1 * sin_th2)
        u = float(getattr(self.env.unwrapped, "last_u", 0.0))
        height_reward = self.height_weight * height
        downward_cost = 0.0
        if self._is_downward(th1):
            downward_cost = self.downward_penalty
        control_penalty = self.control_cost * (u**2)
        reward = height_reward - downward_cost - control_penalty
        if not self.keep_base_termination:
            terminated = False
        if height >= self.success_height:
            terminated = True
            reward += self.success_bonus
        return obs, reward, terminated, truncated, info


def make_env(task: dict):
    """Build the course's env stack from our TaskConfig JSON (policy sidecar `task`)."""
    ac = task.get("acrobot", {})
    max_steps = task.get("max_episode_steps", 500)
    env = gym.make("Acrobot-v1", max_episode_steps=max_steps) if max_steps else gym.make("Acrobot-v1").unwrapped
    u = env.unwrapped
    if ac:
        assert abs(ac.get("dt", 0.2) - 0.2) < 1e-15 and abs(ac["params"]["g"] - 9.8) < 1e-15, "peer supports the Gymnasium plant only"
    if task.get("torque_limit") is not None:
        env = ContinuousAcrobotActionWrapper(env, torque_limit=task["torque_limit"])
    r = task.get("reward", {"kind": "gym"})
    if r["kind"] == "ocp":
        env = AcrobotOCPRewardWrapper(env, Q_u=r["q_u"], height_weight=r["height_weight"], terminal_bonus=r["terminal_bonus"],
                                      failure_penalty=r["failure_penalty"], success_height_threshold=r["success_height_threshold"])
    elif r["kind"] == "swing_up":
        env = AcrobotSwingUpWrapper(env, height_weight=float(r["height_weight"]), control_cost=float(r["control_cost"]),
                                    success_height=float(r["success_height"]), success_bonus=float(r["success_bonus"]),
                                    downward_penalty=float(r["downward_penalty"]),
                                    keep_base_termination=r.get("keep_base_termination", True))
    return env, u
