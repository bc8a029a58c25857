"""Where2Act-style affordance (Mo et al. 2021) made goal-conditioned: actionability per point, critic per action.

Where2Act (docs/paper_notes.md §9.2): a PointNet++ per-point backbone; a critic scoring (point feature, action
direction) with BCE on interaction outcomes; an actionability head per point. Here the backbone is the shared
:class:`baselines.pair_encoder.PairEncoder`, so point features see the goal cloud; the critic scores (point feature,
global pair feature, direction, length) by regressing the reward of the interaction, the decrease of the normalized
distance to the goal (UMPNet's direction net likewise regresses a magnitude, docs/paper_notes.md §8.4), so it can prefer
the drag that lands on the goal over one that overshoots; actionability is Where2Act's: the probability that pulling at
the point (in a random direction) moves a part. The critic learns from the episodes' own goals only, with rewards of
either sign: hindsight goals (the state reached, reward 1) carry that reward for whatever direction they are shown with,
so they teach nothing about directions and let the critic score the goal alone (docs/results.md gives the measurement).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from articulated_goal.baselines.interactions import InteractionData, drag_batch
from articulated_goal.baselines.pair_encoder import PairModel, mlp, prepare_pair

FORMAT = "articulated-goal/where2act"


@dataclass(frozen=True)
class Where2ActConfig:
    num_points: int = 512
    hidden: int = 128
    critic_weight: float = 5.0  # rewards are O(0.1-1): MSE × 5 keeps the term comparable to the BCE
    lengths: tuple[float, ...] = (0.05, 0.1, 0.15, 0.2, 0.3)  # m, drag lengths the policy scores


class Where2ActModel(PairModel, format=FORMAT, config=Where2ActConfig):
    def __init__(self, cfg: Where2ActConfig = Where2ActConfig()):
        super().__init__(cfg)
        self.actionability = mlp(self.joint_dim, cfg.hidden, 1)
        self.critic = mlp(self.joint_dim + 4, cfg.hidden, cfg.hidden, 1)

    def forward(self, current: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """-> actionability logits (B, n), per-point joint features [point, global] (B, n, C + G)."""
        _, _, joint = self.features(current, goal)
        return self.actionability(joint).squeeze(-1), joint

    def score(self, joint_features: torch.Tensor, directions: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """Predicted reward of dragging the point(s) of ``joint_features`` (…, C + G) by ``directions`` (…, 3) ×
        ``lengths`` (…,)."""
        return self.critic(torch.cat([joint_features, directions, lengths[..., None]], dim=-1)).squeeze(-1)


def make_batch(
    data: InteractionData, indices: np.ndarray, rng: np.random.Generator, cfg: Where2ActConfig
) -> dict[str, torch.Tensor]:
    cur, goal, point, reward = [], [], [], []
    for k in indices:
        p = int(data.point_index[k])
        pair = prepare_pair(data.before(k), data.goal(k), cfg.num_points, rng, include=p)
        cur.append(pair.current)
        goal.append(pair.goal)
        point.append(int(np.flatnonzero(pair.current_index == p)[0]))
        reward.append(float(np.clip(data.reward[k], -1.0, 1.0)))
    return {
        **drag_batch(data, indices, cur, goal, point),
        "reward": torch.tensor(reward, dtype=torch.float32),
    }


def loss(model: Where2ActModel, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    logits, joint = model(batch["current"], batch["goal"])
    rows = torch.arange(len(logits))
    act = F.binary_cross_entropy_with_logits(logits[rows, batch["point"]], batch["moved"])
    predicted = model.score(joint[rows, batch["point"]], batch["direction"], batch["length"])
    critic = F.mse_loss(predicted, batch["reward"])
    with torch.no_grad():
        act_acc = ((logits[rows, batch["point"]] > 0).float() == batch["moved"]).float().mean()
        sign_acc = ((predicted > 0.05) == (batch["reward"] > 0.05)).float().mean()
    return {
        "loss": act + model.cfg.critic_weight * critic,
        "actionability": act,
        "critic": critic,
        "actionability_acc": act_acc,
        "critic_sign_acc": sign_acc,
    }
