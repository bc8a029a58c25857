"""A normalized action space for RL agents: ``[-1, 1]^6`` → the env's (suction point, displacement).

The env takes a world-frame point and attaches only within 3 cm of the surface, which a Gaussian policy almost never
hits early in training (SB3 wants one flat Box). The adapter maps the first three
numbers into ``REACH_LOW..REACH_HIGH`` (the region the bundled objects occupy, with margin) and moves that point to
the nearest point of the visible surface, so every action attaches somewhere; the last three, times the drag limit,
are the displacement.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from scipy.spatial import cKDTree

from envs.suction import MAX_DISPLACEMENT

REACH_LOW = np.array([-0.8, -1.0, 0.0])  # m; the bundled objects span about [-0.6, 0.6] x [-0.8, 0.4] x [0, 1.1]
REACH_HIGH = np.array([0.8, 0.6, 1.2])


def to_env_action(action: np.ndarray, surface_points: np.ndarray) -> np.ndarray:
    """Map a normalized action (6,) in [-1, 1] to the env's action, snapping the point onto ``surface_points``."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (6,):
        raise ValueError(f"normalized action must have shape (6,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"normalized action contains NaN or inf: {a.tolist()}")
    a = np.clip(a, -1.0, 1.0)
    target = REACH_LOW + (a[:3] + 1.0) / 2.0 * (REACH_HIGH - REACH_LOW)
    _, k = cKDTree(surface_points).query(target)
    return np.concatenate([surface_points[k], a[3:] * MAX_DISPLACEMENT]).astype(np.float32)


class NormalizedSuctionActions(gym.ActionWrapper):
    """``ArticulatedGoal-v0`` with ``Box(-1, 1, (6,))`` actions (see the module docstring)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        if not hasattr(type(env.unwrapped), "surface_points"):
            raise ValueError("NormalizedSuctionActions needs an ArticulatedGoal-v0 env")
        self.action_space = spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)

    def action(self, action: np.ndarray) -> np.ndarray:
        return to_env_action(action, self.env.unwrapped.surface_points)
