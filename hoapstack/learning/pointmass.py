"""A one-dimensional stand-in for the punching task, for testing learners and training fast.

Same observation (position [m], t [s]) and action (velocity [m/s]) as
:class:`hoapstack.learning.task.PunchEnv`, no robot: a point starts at 0 and
must be at ``target`` when the episode ends at ``t_end``, paid at the end by
c = -1000 (p - target)^2. ``momentum`` in the last info is a score in (0, 1]:
exp(-((p - target) / 0.01)^2).

``crash_marker``: path of a file; the first process to reset the environment
while the file does not exist creates it and dies (``os._exit``), to test that
a crashed rollout worker is restarted and its episode re-run. ``crash_at``: the
process dies on every reset whose position option ``com_offset`` equals it.
"""

from __future__ import annotations

import math
import os

import gymnasium as gym
import numpy as np


class PointMassEnv(gym.Env):
    """Drive a point to ``target`` [m] by ``t_end`` [s] with velocity commands."""

    metadata = {"render_modes": []}

    def __init__(self, target: float = 0.03, t_end: float = 1.0, dt: float = 0.05,
                 v_max: float = 0.1, crash_marker: str | None = None,
                 crash_at: float | None = None):
        self.target, self.t_end, self.dt, self.v_max = target, t_end, dt, v_max
        self.crash_marker, self.crash_at = crash_marker, crash_at
        self.observation_space = gym.spaces.Box(np.array([-1.0, 0.0]),
                                                np.array([1.0, t_end + dt]), dtype=np.float64)
        self.action_space = gym.spaces.Box(-v_max, v_max, shape=(1,), dtype=np.float64)
        self._p, self._k = 0.0, 0

    def _obs(self) -> np.ndarray:
        return np.array([self._p, self._k * self.dt])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if self.crash_marker and not os.path.exists(self.crash_marker):
            open(self.crash_marker, "w").close()
            os._exit(3)
        self._p = float((options or {}).get("com_offset", 0.0))
        if self.crash_at is not None and self._p == self.crash_at:
            os._exit(4)
        self._k = 0
        return self._obs(), {}

    def step(self, action):
        a = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], -self.v_max, self.v_max))
        self._p = float(np.clip(self._p + a * self.dt, -1.0, 1.0))
        self._k += 1
        done = self._k * self.dt >= self.t_end - 1e-9
        err = self._p - self.target
        reward = -1000.0 * err * err if done else 0.0
        info = {"momentum": math.exp(-((err / 0.01) ** 2)), "fell": False} if done else {}
        return self._obs(), reward, False, done, info
