"""The two interfaces of the benchmark: a policy, and the keypoint detector the keypoint policy runs on.

Contracts in ``docs/design.md`` (§ Contracts).
"""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """``seed`` and ``reset`` at the start of an episode, then ``act`` once per step.

    A keypoint policy also exposes what its last ``act`` decided, ``last`` (a dict, None before the first step), for
    videos and for measuring its keypoints against the ground truth (``eval/metrics/keypoint_diagnostics.py``): ``point``
    (the suction point) and ``displacement`` (the drag) of the action, and, when keypoints decided it,
    ``keypoints`` and ``goal_keypoints`` (the (m, 3) pair it used) and ``suction_keypoint`` (the row it chose).
    A step that acted on nothing has neither ``point`` nor ``displacement``.
    """

    def seed(self, seed: int) -> None: ...

    def reset(self, obs: Any, info: dict) -> None: ...

    def act(self, obs: Any) -> np.ndarray: ...


@runtime_checkable
class KeypointDetector(Protocol):
    """Corresponding keypoints of two observations of one object, world frame.

    ``detect(pc_a (N, 3), pc_b (M, 3), mask_a=None, mask_b=None) -> (kp_a (m, 3), kp_b (m, 3))``: row i of ``kp_a``
    corresponds to row i of ``kp_b``; fewer than m rows (none) when the detector finds fewer. ``mask_a`` and
    ``mask_b`` (boolean, one per point) are the ground-truth moving-part masks of the paper's "w/ mask" setting: a
    detector that takes them keeps only keypoints on the part. ``seed`` restarts the detector's random draws (a
    no-op for a deterministic one), so a pair or an episode gives the same keypoints whatever ran before it.
    ``needs_ground_truth``: call ``set_pair(T_gt, part_mask_a)`` before each ``detect`` (the perception oracle).
    """

    needs_ground_truth: bool

    def seed(self, seed: int) -> None: ...

    def detect(self, pc_a: np.ndarray, pc_b: np.ndarray, mask_a: np.ndarray | None = None,
               mask_b: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]: ...
