"""The Siamese point encoder of the learned manipulation baselines: per-point features of a (current, goal) pair.

Both baselines need to know, per point of the current cloud, how the scene must change there; Agrawal et al.'s
inverse model encodes both images with shared weights (docs/paper_notes.md §8.5). Here the encoder is the Transporter's
PointNet++ with cross-attention (:class:`transporter.pointnet2.PointNet2Cross`, cpu-preset widths): shared weights
for both clouds, and each cloud's coarse features attend to the other's. Each point also carries its offset to the
nearest point of the other cloud and that offset's length (``nearest_offsets``): zero where nothing changes, and on
a part that must move, a vector toward where the part is in the other state. Without them the heads must infer
per-point change from 64 coarse cross-attended centres: the Where2Act-style critic's validation MSE stayed at
0.231-0.233 over steps 250-500; with them it fell from 0.222 to 0.180 over steps 100-300 (same data and settings).
``prepare_pair`` resamples both clouds to a fixed point count and normalizes them by their joint bounding box (the
Transporter's frame).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn as nn
from articulated_goal.common.checkpoint import load_model_checkpoint
from articulated_goal.common.limits import MAX_POINTS, MAX_WIDTH, check_count
from articulated_goal.transporter.config import CPU_MODEL, ModelConfig, dataclass_from_dict
from articulated_goal.transporter.normalize import resample_indices, shared_frame, to_normalized
from articulated_goal.transporter.pointnet2 import PointNet2Cross

ENCODER = CPU_MODEL  # SA 128/64 centres, FP to 32 features per point


@dataclass
class PreparedPair:
    """A resampled, normalized (current, goal) pair; ``current_index`` maps rows back to the input cloud."""

    current: np.ndarray  # (n, 3) normalized
    goal: np.ndarray  # (n, 3) normalized
    current_index: np.ndarray  # (n,) rows of the input current cloud
    center: np.ndarray  # (3,) world
    scale: float  # world metres per normalized unit


def prepare_pair(
    current: np.ndarray, goal: np.ndarray, num_points: int, rng: np.random.Generator, include: int | None = None
) -> PreparedPair:
    """Resample both clouds to ``num_points`` (``include``: a row of ``current`` that must be kept) and normalize."""
    for name, pc in (("current", current), ("goal", goal)):
        if pc.ndim != 2 or pc.shape[1] != 3 or len(pc) == 0 or not np.isfinite(pc).all():
            raise ValueError(f"{name} cloud must be a non-empty, finite (N, 3) array, got shape {pc.shape}")
    ci = resample_indices(len(current), num_points, rng)
    if include is not None and include not in ci:
        ci[rng.integers(num_points)] = include
    gi = resample_indices(len(goal), num_points, rng)
    cur, gl = current[ci], goal[gi]
    center, scale = shared_frame([cur, gl])
    return PreparedPair(to_normalized(cur, center, scale), to_normalized(gl, center, scale), ci, center, scale)


def nearest_offsets(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per point of ``a`` (B, n, 3): [offset to the nearest point of ``b``, its length] (B, n, 4); and of ``b``."""
    distance = torch.cdist(a, b)
    to_b = b.gather(1, distance.argmin(dim=2, keepdim=True).expand(-1, -1, 3)) - a
    to_a = a.gather(1, distance.argmin(dim=1).unsqueeze(-1).expand(-1, -1, 3)) - b
    return (
        torch.cat([to_b, to_b.norm(dim=-1, keepdim=True)], -1),
        torch.cat([to_a, to_a.norm(dim=-1, keepdim=True)], -1),
    )


class PairEncoder(nn.Module):
    """(current (B, n, 3), goal (B, n, 3)) normalized -> per-point features of each (B, n, C), global (B, 2C)."""

    def __init__(self, cfg: ModelConfig = ENCODER):
        super().__init__()
        self.net = PointNet2Cross(cfg, extra_features=4)
        self.point_dim = cfg.fp1[-1]
        self.global_dim = 2 * self.point_dim

    def forward(self, current: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        f_current, f_goal = self.net(current, goal, nearest_offsets(current, goal))
        return f_current, f_goal, torch.cat([f_current.amax(dim=1), f_goal.amax(dim=1)], dim=-1)


class PairModel(nn.Module):
    """A learned baseline on the shared pair encoder. Subclasses add their heads (``joint_dim`` wide inputs) and name
    their checkpoint format and config dataclass, which :meth:`load` uses:
    ``class InverseModel(PairModel, format="articulated-goal/inverse", config=InverseConfig)``."""

    FORMAT: str
    Config: type[Any]  # the config dataclass: num_points, hidden, ...

    def __init_subclass__(cls, format: str, config: type, **kwargs: Any):
        super().__init_subclass__(**kwargs)
        cls.FORMAT, cls.Config = format, config

    def __init__(self, cfg: Any):
        super().__init__()
        self.cfg = cfg
        self.encoder = PairEncoder()
        self.joint_dim = self.encoder.point_dim + self.encoder.global_dim

    def features(self, current: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """-> per-point features (B, n, C), global features (B, G), joint [point, global] features (B, n, C + G)."""
        f, _, g = self.encoder(current, goal)
        return f, g, torch.cat([f, g[:, None].expand(-1, f.shape[1], -1)], dim=-1)

    @classmethod
    def load(cls, path: str | Path) -> PairModel:
        """The model of a checkpoint written by the baselines' trainer (``CheckpointError`` if it is not one)."""

        def build(config: dict) -> PairModel:
            cfg = dataclass_from_dict(cls.Config, config, f"{cls.FORMAT} config")
            check_count(cfg.num_points, MAX_POINTS, "config 'num_points'")  # before anything is allocated
            check_count(cfg.hidden, MAX_WIDTH, "config 'hidden'")
            return cls(cfg)

        model, _ = load_model_checkpoint(path, cls.FORMAT, build)
        return model


def mlp(*widths: int) -> nn.Sequential:
    """Linear layers with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(widths)):
        layers.append(nn.Linear(a, b))
        if i < len(widths) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)
