"""A PointNet features extractor for the goal-conditioned point-cloud observation, for any SB3 ``MultiInputPolicy``.

    from articulated_goal.baselines.sb3_agent.features import PointCloudPairExtractor
    PPO("MultiInputPolicy", env, policy_kwargs={"features_extractor_class": PointCloudPairExtractor,
                                                "features_extractor_kwargs": {"width": 128}})

Input: the Dict observation ``{"pointcloud": (N, 3), "goal_pointcloud": (M, 3)}`` (other keys are ignored). Both
clouds are centred on the current cloud's bounding-box centre; each point gets one more channel, its distance to the
nearest point of the other cloud (large where the object must move: the part to grasp and where it must go). One
shared point MLP (4 → width/2 → width/2 → width) embeds the points of both clouds, max-pooled per cloud. Output:
``[max-pool(current), max-pool(goal), centre]``, ``2·width + 3`` numbers; the centre gives back the absolute position
the action space needs. Cost is O(N·M) for the nearest-neighbour distances: a few hundred points per cloud suit a CPU.
"""

from __future__ import annotations

import gymnasium as gym
import torch
import torch.nn as nn
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

RESIDUAL_SCALE = 10.0  # nearest-neighbour distances in units of 10 cm, so the channel is O(1) like the coordinates
CLOUD_KEYS = ("pointcloud", "goal_pointcloud")


class PointCloudPairExtractor(BaseFeaturesExtractor):
    """Shared PointNet over the current and goal clouds with cross-cloud residual channels (module docstring)."""

    def __init__(self, observation_space: gym.spaces.Dict, width: int = 128):
        missing = [k for k in CLOUD_KEYS if k not in getattr(observation_space, "spaces", {})]
        if missing:
            raise ValueError(
                f"PointCloudPairExtractor needs a Dict observation with keys {CLOUD_KEYS}; missing "
                f"{missing} (use ArticulatedGoal-v0 with obs_mode='pointcloud')"
            )
        for key in CLOUD_KEYS:
            shape = observation_space[key].shape
            if shape is None or len(shape) != 2 or shape[1] != 3:
                raise ValueError(f"observation {key!r} must have shape (N, 3), got {shape}")
        super().__init__(observation_space, features_dim=2 * width + 3)
        half = max(width // 2, 1)
        self.point_mlp = nn.Sequential(
            nn.Linear(4, half), nn.ReLU(), nn.Linear(half, half), nn.ReLU(), nn.Linear(half, width)
        )

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        current, goal = observations["pointcloud"], observations["goal_pointcloud"]
        centre = 0.5 * (current.amax(dim=1) + current.amin(dim=1))
        current, goal = current - centre[:, None], goal - centre[:, None]
        distance = torch.cdist(current, goal)
        current_residual = distance.min(dim=2).values.unsqueeze(-1) * RESIDUAL_SCALE
        goal_residual = distance.min(dim=1).values.unsqueeze(-1) * RESIDUAL_SCALE
        f_current = self.point_mlp(torch.cat([current, current_residual], -1)).amax(dim=1)
        f_goal = self.point_mlp(torch.cat([goal, goal_residual], -1)).amax(dim=1)
        return torch.cat([f_current, f_goal, centre], dim=-1)
