"""The UMPNet-style model as a closed-loop benchmark Policy.

Each step, as UMPNet in manipulation mode (docs/paper_notes.md §8.4): the position affordance per point times the
goal-difference mask (``common.goal_mask``); candidate directions from the Fibonacci sphere, scored by sign ×
relu(magnitude) toward the goal and refined by one CEM round; points whose drag changed nothing are not tried again
until something moves. The search over the best points and the drag lengths is the Where2Act-style policy's
(``baselines.pair_policy.DragSearchPolicy``); docs/paper_notes.md §11 says where this departs from UMPNet.

One addition, ``damping``: when a drag moved the scene and took it farther from the goal (the clouds' gap to the goal,
``policies.keypoint_plus.goal_gap``, grew by more than ``GAP_RISE``), a next drag against it (negative dot product)
halves that drag and every later one, down to ``MIN_SCALE``. Without it the loop swings about goals near a joint
limit: pressed into the limit, pulled out by a third of the range or more, pressed in again (docs/results.md,
"umpnet").
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from articulated_goal.baselines.pair_policy import DragSearchPolicy, pair_policy_entry
from articulated_goal.baselines.umpnet.model import UMPNetModel
from articulated_goal.policies.base import Decision

# keypoint+'s overshoot factors (halve, down to a quarter) and gap test, not tuned for this policy
from articulated_goal.policies.keypoint_plus import GAP_RISE, MIN_SCALE, OVERSHOOT_SCALE, goal_gap


class UMPNetPolicy(DragSearchPolicy):
    model_class = UMPNetModel

    def __init__(self, checkpoint: str | Path, seed: int = 0, goal_mask: bool = True, damping: bool = True):
        super().__init__(checkpoint, seed, goal_mask)
        self.damping = damping
        self.scale = 1.0
        self._previous: np.ndarray | None = None  # the last drag
        self._gap: float | None = None
        self._gap_grew = False

    def reset(self, obs: dict, info: dict) -> None:
        super().reset(obs, info)
        self.scale, self._previous, self._gap, self._gap_grew = 1.0, None, None, False

    def act(self, obs: dict) -> np.ndarray:
        if self.damping:
            gap = goal_gap(np.asarray(obs["pointcloud"], np.float64), np.asarray(obs["goal_pointcloud"], np.float64))
            self._gap_grew = self._gap is not None and gap > self._gap * (1 + GAP_RISE)
            self._gap = gap
        return super().act(obs)

    def choose(self, inputs: tuple[torch.Tensor, torch.Tensor], weight: np.ndarray, points: np.ndarray) -> Decision:
        choice = super().choose(inputs, weight, points)
        if not self.damping or choice.displacement is None:
            return choice
        reversed_ = self._previous is not None and float(choice.displacement @ self._previous) < 0
        if self.failed.moved and self._gap_grew and reversed_:
            self.scale = max(MIN_SCALE, self.scale * OVERSHOOT_SCALE)
        displacement = choice.displacement * self.scale
        self._previous = displacement
        return replace(choice, displacement=displacement, scale=self.scale)


SHIPPED_CHECKPOINT = "umpnet.pt"  # in the package data (common.resources)
POLICY_ENTRIES = {
    "umpnet": pair_policy_entry(
        UMPNetPolicy,
        SHIPPED_CHECKPOINT,
        "UMPNet-style position affordance + arrow-of-time direction scores with CEM",
        baseline=True,
    ),
    "umpnet-undamped": pair_policy_entry(
        UMPNetPolicy, SHIPPED_CHECKPOINT, "umpnet without its damping of reversed drags (ablation)", damping=False
    ),
}
