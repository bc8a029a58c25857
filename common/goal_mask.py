"""UMPNet's manipulation-mode mask: favour suction points where the current and the goal cloud differ.

In manipulation mode UMPNet multiplies its position affordance by a mask of the pixels whose position differs
between the current and the goal image (docs/paper_notes.md §8.4): the part to move is where the two states disagree.
On clouds: a current point with no goal point within ``DIFF_DISTANCE`` differs.
"""

from __future__ import annotations

import numpy as np
from articulated_goal.common.geometry import kd_tree

DIFF_DISTANCE = 0.02  # m
OFF_MASK_WEIGHT = 0.05  # weight of points outside the mask: kept as a fallback, not excluded


def differs(points: np.ndarray, reference: np.ndarray, distance: float = DIFF_DISTANCE) -> np.ndarray:
    """Boolean per point of ``points`` (n, 3): no point of ``reference`` lies within ``distance``."""
    return kd_tree(reference).query(points)[0] > distance


def goal_difference_weight(points: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Per point of ``points`` (n, 3): 1 where it differs from the ``goal`` cloud, else ``OFF_MASK_WEIGHT``
    (all 1 when nothing differs)."""
    mask = differs(points, goal)
    if not mask.any():
        return np.ones(len(points))
    return np.where(mask, 1.0, OFF_MASK_WEIGHT)
