"""The inverse model as a closed-loop benchmark Policy: each step, predict (point, direction, length) toward the goal.

The point is the arg-max of the location head after UMPNet's manipulation-mode mask (``common.goal_mask``, as the
Where2Act-style policy uses it) and after removing points whose drag changed nothing (``baselines.pair_policy``).
"""

from __future__ import annotations

import numpy as np
import torch
from articulated_goal.baselines.inverse.model import InverseModel
from articulated_goal.baselines.pair_policy import PairPolicy, pair_policy_entry
from articulated_goal.envs.suction import MAX_DISPLACEMENT
from articulated_goal.policies.base import Decision

MIN_LENGTH = 0.02  # m; a predicted length below this would move nothing measurable


class InversePolicy(PairPolicy):
    model_class = InverseModel
    model: InverseModel  # what PairPolicy loads from model_class

    def choose(self, inputs: tuple[torch.Tensor, torch.Tensor], weight: np.ndarray, points: np.ndarray) -> Decision:
        logits, f, g = self.model(*inputs)
        row = int(np.argmax(torch.softmax(logits[0], dim=0).numpy() * weight))
        vector, length = self.model.action(f[:, row], g)
        direction = vector[0].numpy().astype(np.float64)
        direction /= max(float(np.linalg.norm(direction)), 1e-9)
        return Decision(points[row], direction * float(np.clip(length.item(), MIN_LENGTH, MAX_DISPLACEMENT)))


SHIPPED_CHECKPOINT = "inverse.pt"  # in the package data (common.resources)
POLICY_ENTRIES = {
    "inverse": pair_policy_entry(
        InversePolicy, SHIPPED_CHECKPOINT, "Agrawal et al.'s inverse model on (current, goal) clouds", baseline=True
    ),
    "inverse-nomask": pair_policy_entry(
        InversePolicy,
        SHIPPED_CHECKPOINT,
        "the inverse model without UMPNet's goal-difference mask (ablation)",
        goal_mask=False,
    ),
}
