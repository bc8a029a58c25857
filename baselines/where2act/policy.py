"""The Where2Act-style model as a closed-loop benchmark Policy.

Each step: actionability per point, multiplied by UMPNet's manipulation-mode mask (points whose surroundings differ
between the current and the goal cloud, docs/paper_notes.md §8.4); the best points are scored by the critic over the
Fibonacci directions × the configured drag lengths, refined by one CEM round (UMPNet's), and the best (point,
direction, length) is executed (``baselines.pair_policy.DragSearchPolicy``). Points whose drag changed nothing are
not tried again until something moves.
"""

from __future__ import annotations

from articulated_goal.baselines.pair_policy import DragSearchPolicy, pair_policy_entry
from articulated_goal.baselines.where2act.model import Where2ActModel


class Where2ActPolicy(DragSearchPolicy):
    model_class = Where2ActModel


SHIPPED_CHECKPOINT = "where2act.pt"  # in the package data (common.resources)
POLICY_ENTRIES = {
    "where2act": pair_policy_entry(
        Where2ActPolicy,
        SHIPPED_CHECKPOINT,
        "Where2Act-style actionability + goal-conditioned critic with CEM",
        baseline=True,
    )
}
