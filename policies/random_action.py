"""A random-action policy: suction on a random observed point, drag in a random direction by the maximum step.

The floor of every comparison table: what an agent that knows nothing about articulation achieves.
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.suction import MAX_DISPLACEMENT
from articulated_goal.policies.registration import PolicyEntry


class RandomActionPolicy:
    def __init__(self, seed: int | None = None, max_displacement: float = MAX_DISPLACEMENT):
        self.rng = np.random.default_rng(seed)
        self.max_displacement = max_displacement

    def seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, obs: dict, info: dict) -> None:
        pass

    def act(self, obs: dict) -> np.ndarray:
        cloud = obs["pointcloud"]
        point = cloud[self.rng.integers(len(cloud))]
        direction = self.rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        return np.concatenate([point, direction * self.max_displacement]).astype(np.float32)


def make_random_action(env, checkpoint: str | None, seed: int) -> RandomActionPolicy:
    return RandomActionPolicy(seed)


POLICY_ENTRIES = {
    "random-action": PolicyEntry(make_random_action, {}, "random point, random direction (floor)", baseline=True)
}
