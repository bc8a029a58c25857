"""The Where2Act-style model as a closed-loop benchmark Policy.

Each step: actionability per point, multiplied by UMPNet's manipulation-mode mask (points whose surroundings differ
between the current and the goal cloud, reference notes §1.10); the ``TOP_POINTS`` best points are scored by the
critic over the Fibonacci directions × the configured drag lengths, refined by one CEM round (UMPNet's), and the
best (point, direction, length) is executed. Points whose drag changed nothing are not tried again until something
moves.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from baselines.closed_loop import FailedPoints
from baselines.directions import cem_directions
from baselines.model_checkpoint import load_model_checkpoint
from baselines.pair_encoder import prepare_pair
from baselines.where2act.model import FORMAT, Where2ActConfig, Where2ActModel

TOP_POINTS = 8
DIFF_DISTANCE = 0.02  # m: a current point with no goal point this close lies on a part that must move
OFF_MASK_WEIGHT = 0.05  # actionability factor of points outside the mask (kept as a fallback)


def load_where2act(path: str | Path) -> Where2ActModel:
    model, _ = load_model_checkpoint(path, FORMAT, lambda c: Where2ActModel(Where2ActConfig.from_dict(c)))
    return model


class Where2ActPolicy:
    def __init__(self, checkpoint: str | Path, seed: int = 0):
        self.model = load_where2act(checkpoint)
        self.lengths = torch.tensor(self.model.cfg.lengths, dtype=torch.float32)
        self.failed = FailedPoints()
        self.seed(seed)
        self.last: dict | None = None

    def seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, obs: dict, info: dict) -> None:
        self.failed.reset()
        self.last = None

    @torch.no_grad()
    def act(self, obs: dict) -> np.ndarray:
        cloud = np.asarray(obs["pointcloud"], dtype=np.float64)
        goal = np.asarray(obs["goal_pointcloud"], dtype=np.float64)
        self.failed.observe(cloud)
        pair = prepare_pair(cloud, goal, self.model.cfg.num_points, self.rng)
        logits, joint = self.model(torch.from_numpy(pair.current)[None], torch.from_numpy(pair.goal)[None])
        points = cloud[pair.current_index]
        differs = cKDTree(goal).query(points)[0] > DIFF_DISTANCE
        weight = np.where(differs, 1.0, OFF_MASK_WEIGHT) if differs.any() else np.ones(len(points))
        score = torch.sigmoid(logits[0]).numpy() * weight * self.failed.allowed(points)
        best = (-np.inf, 0, np.zeros(3), 0.0)
        for row in np.argsort(-score, kind="stable")[:TOP_POINTS]:
            feature = joint[0, row]

            def values(dirs: np.ndarray) -> torch.Tensor:
                """Predicted reward of each direction (k) × each length (m), (k, m)."""
                d = torch.from_numpy(dirs.astype(np.float32))
                k, m = len(d), len(self.lengths)
                return self.model.score(feature.expand(k * m, -1), d.repeat_interleave(m, 0),
                                        self.lengths.repeat(k)).view(k, m)

            direction, value = cem_directions(lambda dirs: values(dirs).max(dim=1).values.numpy(), self.rng)
            if value > best[0]:
                length = float(self.lengths[int(values(direction[None]).argmax())])
                best = (value, int(row), direction, length)
        value, row, direction, length = best
        self.failed.chose(cloud, points[row])
        self.last = {"point": points[row], "displacement": direction * length, "predicted_reward": value}
        return np.concatenate([points[row], direction * length]).astype(np.float32)
