"""The inverse model as a closed-loop benchmark Policy: each step, predict (point, direction, length) toward the goal."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from baselines.closed_loop import FailedPoints
from baselines.directions import fibonacci_sphere
from baselines.inverse.model import FORMAT, InverseConfig, InverseModel
from baselines.model_checkpoint import load_model_checkpoint
from baselines.pair_encoder import prepare_pair
from envs.suction import MAX_DISPLACEMENT

MIN_LENGTH = 0.02  # m; a predicted length below this would move nothing measurable


def load_inverse(path: str | Path) -> InverseModel:
    model, _ = load_model_checkpoint(path, FORMAT, lambda c: InverseModel(InverseConfig.from_dict(c)))
    return model


class InversePolicy:
    def __init__(self, checkpoint: str | Path, seed: int = 0):
        self.model = load_inverse(checkpoint)
        self.directions = fibonacci_sphere(self.model.cfg.num_directions)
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
        self.failed.observe(cloud)
        pair = prepare_pair(cloud, np.asarray(obs["goal_pointcloud"], np.float64), self.model.cfg.num_points, self.rng)
        logits, f, g = self.model(torch.from_numpy(pair.current)[None], torch.from_numpy(pair.goal)[None])
        points = cloud[pair.current_index]
        logits = logits[0].masked_fill(~torch.from_numpy(self.failed.allowed(points)), float("-inf"))
        row = int(logits.argmax())
        dir_logits, length = self.model.action(f[:, row], g)
        direction = self.directions[int(dir_logits.argmax())]
        length = float(np.clip(length.item(), MIN_LENGTH, MAX_DISPLACEMENT))
        self.failed.chose(cloud, points[row])
        self.last = {"point": points[row], "displacement": direction * length}
        return np.concatenate([points[row], direction * length]).astype(np.float32)
