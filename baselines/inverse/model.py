"""The inverse model (Agrawal et al. 2016, "Learning to Poke by Poking"), adapted to suction on point clouds.

Agrawal et al. encode the current and the next image with a shared (Siamese) network and classify the poke that links
them: location, angle and length, each discretized (docs/paper_notes.md §8.5). Here: the shared encoder is
:class:`baselines.pair_encoder.PairEncoder`; the location is a per-point classification over the current cloud (a soft
target: every point within ``soft_radius`` of the suction point); the drag direction is regressed as a vector (MSE to
the unit direction, normalized at test time) and so is the length. Direction and length are read from the feature of the
suction point (the true one in training, the predicted one at test time). Regression rather than Agrawal's angle bins: a
constrained part reveals only the component of the drag along its path, so many directions explain one transition; the
regressed vector is their mean, the direction along the path, where a classifier's arg-max picks one arbitrary member of
the set (a 64-bin classifier stayed at chance: docs/results.md, learned baselines). Agrawal et al.'s forward model (a
regularizer of the feature space) is left out: the training signal here is already dense (one label per point).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from articulated_goal.baselines.interactions import InteractionData
from articulated_goal.baselines.pair_encoder import PairModel, mlp, prepare_pair

FORMAT = "articulated-goal/inverse"


@dataclass(frozen=True)
class InverseConfig:
    num_points: int = 512  # per cloud; ~0.6 s per batch of 16 on one core (1024: ~2x)
    soft_radius: float = 0.05  # m: points this close to the suction point share the location label
    hidden: int = 128
    length_weight: float = 10.0  # lengths are O(0.1 m); MSE × 10 keeps the term comparable to the two CEs


class InverseModel(PairModel, format=FORMAT, config=InverseConfig):
    def __init__(self, cfg: InverseConfig = InverseConfig()):
        super().__init__(cfg)
        self.point_head = mlp(self.joint_dim, cfg.hidden, 1)
        self.action_head = mlp(self.joint_dim, cfg.hidden, cfg.hidden, 4)

    def forward(self, current: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """-> point logits (B, n), per-point features (B, n, C), global features (B, G)."""
        f, g, joint = self.features(current, goal)
        return self.point_head(joint).squeeze(-1), f, g

    def action(self, point_features: torch.Tensor, g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, C), (B, G) -> direction vector (B, 3) (not normalized), length (B,) in metres."""
        out = self.action_head(torch.cat([point_features, g], dim=-1))
        return out[:, :3], out[:, 3]


def make_batch(
    data: InteractionData, indices: np.ndarray, rng: np.random.Generator, cfg: InverseConfig
) -> dict[str, torch.Tensor]:
    """Hindsight examples: goal = the cloud after the interaction."""
    cur, goal, target, point, dirs, lengths = [], [], [], [], [], []
    for k in indices:
        before, p = data.before(k), int(data.point_index[k])
        pair = prepare_pair(before, data.after(k), cfg.num_points, rng, include=p)
        near = np.linalg.norm(before[pair.current_index] - before[p], axis=1) <= cfg.soft_radius
        row = int(np.flatnonzero(pair.current_index == p)[0])
        near[row] = True
        cur.append(pair.current)
        goal.append(pair.goal)
        target.append(near / near.sum())
        point.append(row)
        dirs.append(data.direction[k])
        lengths.append(data.length[k])
    return {
        "current": torch.from_numpy(np.stack(cur)),
        "goal": torch.from_numpy(np.stack(goal)),
        "point_target": torch.from_numpy(np.stack(target).astype(np.float32)),
        "point": torch.tensor(point),
        "direction": torch.from_numpy(np.array(dirs, dtype=np.float32)),
        "length": torch.tensor(np.array(lengths), dtype=torch.float32),
    }


def loss(model: InverseModel, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    logits, f, g = model(batch["current"], batch["goal"])
    point_loss = -(batch["point_target"] * F.log_softmax(logits, dim=-1)).sum(-1).mean()
    fp = f[torch.arange(len(f)), batch["point"]]
    direction, length = model.action(fp, g)
    dir_loss = F.mse_loss(direction, batch["direction"], reduction="none").sum(-1).mean()
    length_loss = F.mse_loss(length, batch["length"])
    with torch.no_grad():
        cosine = F.cosine_similarity(direction, batch["direction"], dim=-1).mean()
        hit = batch["point_target"][torch.arange(len(f)), logits.argmax(-1)] > 0
    return {
        "loss": point_loss + dir_loss + model.cfg.length_weight * length_loss,
        "point": point_loss,
        "direction": dir_loss,
        "length": length_loss,
        "direction_cosine": cosine,
        "point_hit": hit.float().mean(),
    }
