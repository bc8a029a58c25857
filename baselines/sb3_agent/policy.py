"""The trained SB3 agent as a benchmark Policy (docs/design.md §3.5).

Actions are sampled from PPO's Gaussian policy (seeded per episode), as in training, not its mean: the mean is a
function of the observation, and a drag that moves nothing leaves the observation unchanged, so the mean policy
repeats that drag for the rest of the episode (docs/results.md gives the benchmark numbers of both).
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from articulated_goal.baselines.sb3_agent.agent import env_kwargs, load_agent
from articulated_goal.common.resources import checkpoint_path
from articulated_goal.envs.articulated_goal_env import observation_space
from articulated_goal.envs.wrappers import to_env_action
from articulated_goal.policies.registration import PolicyEntry


class SB3Policy:
    """Actions of a PPO checkpoint (sampled, or the mean with ``deterministic=True``), through the action adapter."""

    def __init__(
        self, env: gym.Env, checkpoint: str | Path, deterministic: bool = False, seed: int = 0, trust: bool = False
    ):
        self.env: Any = env.unwrapped  # one with surface_points (checked below), which gym.Env does not declare
        if not hasattr(type(self.env), "surface_points"):
            raise ValueError("SB3Policy needs an ArticulatedGoal-v0 env")
        self.policy = load_agent(checkpoint, env.observation_space, trust)  # trust: unpickle (agent.py)
        self.deterministic = deterministic
        self.seed(seed)

    def seed(self, seed: int) -> None:
        from stable_baselines3.common.utils import set_random_seed

        set_random_seed(seed)  # torch (and numpy, random), which the Gaussian sampling draws from, as PPO's seeding

    def reset(self, obs, info: dict) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        action, _ = self.policy.predict(obs, deterministic=self.deterministic)
        return to_env_action(action, self.env.surface_points)


def make_sb3_policy(shipped: str, env: gym.Env, checkpoint: str | None, seed: int, trust: bool = False) -> SB3Policy:
    """The agent of ``checkpoint`` (None: the shipped file ``shipped``, ``common.resources``)."""
    return SB3Policy(env, checkpoint_path(checkpoint, shipped), seed=seed, trust=trust)


def load_sb3_checkpoint(obs_mode: str, shipped: str, checkpoint: str | None, trust: bool = False):
    """What ``make_sb3_policy`` loads, which must be an agent of the observations of ``obs_mode``."""
    return load_agent(checkpoint_path(checkpoint, shipped), observation_space(**env_kwargs(obs_mode)), trust)


def _entry(obs_mode: str, shipped: str, description: str) -> PolicyEntry:
    return PolicyEntry(
        partial(make_sb3_policy, shipped),
        env_kwargs(obs_mode),
        description,
        partial(load_sb3_checkpoint, obs_mode, shipped),
        pickled_checkpoint=True,
        baseline=True,
    )


POLICY_ENTRIES = {
    "sb3": _entry("pointcloud", "sb3_ppo.zip", "stable-baselines3 PPO on point clouds (PointNet extractor)"),
    "sb3-state": _entry(
        "state", "sb3_ppo_state.zip", "stable-baselines3 PPO on the privileged state vector (RL upper bound)"
    ),
}
