"""General Gymnasium wrappers for ``ArticulatedGoal-v0`` (``RecordEpisode`` is in ``envs.recording``).

``NormalizedSuctionActions``: ``Box(-1, 1, (6,))`` actions, for RL libraries that want one normalized flat Box
(stable-baselines3's PPO/SAC, ``evaluate_policy``). The env takes a world-frame point and attaches only within 3 cm of
the visible surface, which a Gaussian policy almost never hits early in training. The wrapper maps the first three
numbers into ``REACH_LOW..REACH_HIGH`` (the region the bundled objects occupy, with margin: pass other bounds for
other assets) and moves that point to the nearest point of the visible surface, so every action attaches
somewhere; the last three, times the drag limit (0.3 m), are the displacement.

    env = NormalizedSuctionActions(gym.make("ArticulatedGoal-v0", obs_mode="state"))
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from articulated_goal.envs.suction import MAX_DISPLACEMENT
from gymnasium import spaces

REACH_LOW = np.array([-0.8, -1.0, 0.0])  # m; the bundled objects span about [-0.6, 0.6] x [-0.8, 0.4] x [0, 1.1]
REACH_HIGH = np.array([0.8, 0.6, 1.2])


def to_env_action(
    action: np.ndarray, surface_points: np.ndarray, low: np.ndarray = REACH_LOW, high: np.ndarray = REACH_HIGH
) -> np.ndarray:
    """Map a normalized action (6,) in [-1, 1] to the env's action, snapping the point onto ``surface_points``."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (6,):
        raise ValueError(f"normalized action must have shape (6,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"normalized action contains NaN or inf: {a.tolist()}")
    a = np.clip(a, -1.0, 1.0)
    target = low + (a[:3] + 1.0) / 2.0 * (high - low)
    # The nearest surface point by squared distance, summed x + y + z in float64 as a k-d tree's query sums it: one
    # pass over the points costs a few percent of building the tree that a single query would use once.
    offset = np.asarray(surface_points, dtype=np.float64) - target
    offset *= offset
    k = int(np.argmin(offset.sum(axis=1)))
    return np.concatenate([surface_points[k], a[3:] * MAX_DISPLACEMENT]).astype(np.float32)


def normalized_action_space() -> spaces.Box:
    """``Box(-1, 1, (6,))``: the actions of :class:`NormalizedSuctionActions` (and of the SB3 agent trained on it)."""
    return spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)


class NormalizedSuctionActions(gym.ActionWrapper):
    """``ArticulatedGoal-v0`` with ``Box(-1, 1, (6,))`` actions (see the module docstring); ``low``/``high``: the
    world-frame box the point part of an action spans."""

    def __init__(self, env: gym.Env, low: np.ndarray = REACH_LOW, high: np.ndarray = REACH_HIGH):
        super().__init__(env)
        if not hasattr(type(env.unwrapped), "surface_points"):
            raise ValueError("NormalizedSuctionActions needs an ArticulatedGoal-v0 env")
        self.low, self.high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        if self.low.shape != (3,) or self.high.shape != (3,) or not np.all(self.low < self.high):
            raise ValueError(f"low and high must be 3 numbers with low < high, got {low} and {high}")
        self.action_space = normalized_action_space()

    def action(self, action: np.ndarray) -> np.ndarray:
        goal_env: Any = self.env.unwrapped  # one with surface_points (__init__ checked), which Env does not declare
        return to_env_action(action, goal_env.surface_points, self.low, self.high)
