"""A privileged oracle: suction on the target part, drag along the true articulation toward the goal.

It reads the target joint's axis and value from the environment (ground truth) and the part's points from the
privileged segmentation; it bounds what any policy can reach in the suite and proves each task solvable (like
FlowBot3D's ground-truth-flow agent).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from articulated_goal.common.geometry import farthest_from_axis, rotation_matrix
from articulated_goal.envs.articulated_goal_env import ArticulatedGoalEnv
from articulated_goal.envs.suction import MAX_DISPLACEMENT
from articulated_goal.policies.registration import PolicyEntry

MAX_TURN = np.pi / 2  # rad: the largest turn one drag asks of a revolute part


class OraclePolicy:
    """Ground-truth articulation policy; needs an env created with ``privileged=True``."""

    def __init__(self, env: gym.Env, max_displacement: float = MAX_DISPLACEMENT):
        # v0's class, or v1's (envs/maniskill_env.py), which has v0's privileged helpers: typed as v0's interface
        self.env: ArticulatedGoalEnv = env.unwrapped  # type: ignore[assignment]
        if not self.env.privileged or self.env.obs_mode != "pointcloud":
            raise ValueError("OraclePolicy needs ArticulatedGoal-v0 with privileged=True and obs_mode='pointcloud'")
        self.max_displacement = max_displacement

    def seed(self, seed: int) -> None:
        pass  # deterministic

    def reset(self, obs: dict, info: dict) -> None:
        pass

    def act(self, obs: dict) -> np.ndarray:
        env = self.env
        j = int(obs["target_joint"])
        q, q_goal = float(obs["qpos"][j]), float(obs["goal_qpos"][j])
        obj = env.object
        assert obj is not None  # act follows reset: an episode's object is loaded
        part = obj.link_of_joint[j]
        points = obs["pointcloud"][obs["segmentation"] == part].astype(np.float64)
        if len(points) == 0:  # the part is hidden: push where the policy would have to guess
            points = obs["pointcloud"].astype(np.float64)
        axis, origin = env.joint_axis_world()
        dq = q_goal - q
        if obj.joint_types[j] == "revolute":
            k, radius = farthest_from_axis(points, axis, origin)
            # Largest rotation whose chord fits the drag limit, so the target lies on the point's arc; at most a
            # quarter turn, since the chord of a half turn runs through the axis and turns nothing (a cap of 4 cm
            # radius fits a half turn into the drag limit).
            max_angle = min(MAX_TURN, 2 * np.arcsin(min(1.0, self.max_displacement / (2 * max(radius, 1e-6)))))
            angle = float(np.clip(dq, -max_angle, max_angle))
            rel = points[k] - origin
            u = rotation_matrix(axis, angle) @ rel - rel
        else:
            k = int(np.argmin(np.linalg.norm(points - points.mean(axis=0), axis=1)))
            u = axis * float(np.clip(dq, -self.max_displacement, self.max_displacement))
        return np.concatenate([points[k], u]).astype(np.float32)


def make_oracle(env: gym.Env, checkpoint: str | None, seed: int) -> OraclePolicy:
    return OraclePolicy(env)


POLICY_ENTRIES = {"oracle": PolicyEntry(make_oracle, {"privileged": True}, "ground-truth articulation (upper bound)")}
