"""The trained SB3 agent as a benchmark Policy (DESIGN §3.5)."""
from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from baselines.sb3_agent.action_adapter import to_env_action
from baselines.sb3_agent.agent import load_agent


class SB3Policy:
    """Deterministic actions of a PPO checkpoint, mapped through the normalized action adapter."""

    def __init__(self, env: gym.Env, checkpoint: str | Path):
        self.env = env.unwrapped
        if not hasattr(type(self.env), "surface_points"):
            raise ValueError("SB3Policy needs an ArticulatedGoal-v0 env")
        self.model = load_agent(checkpoint, env.observation_space)

    def seed(self, seed: int) -> None:
        pass  # deterministic actions

    def reset(self, obs, info: dict) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        action, _ = self.model.predict(obs, deterministic=True)
        return to_env_action(action, self.env.surface_points)
