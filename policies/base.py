"""The two interfaces of the benchmark: a policy, and the keypoint detector the keypoint policy runs on.

Contracts in ``docs/design.md`` (§ Contracts).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True, eq=False)  # eq=False: arrays have no truth value to compare by
class Decision:
    """What a policy decided at one step, for videos and for measuring its keypoints against the ground truth
    (``eval/metrics/keypoint_diagnostics.py``); it only reports, the action is what ``act`` returned.

    ``point`` (the suction point) and ``displacement`` (the drag) of the action, both None for a step that acted on
    nothing; when keypoints decided it, ``keypoints`` and ``goal_keypoints`` (the (m, 3) pair it used, m may be 0)
    and ``suction_keypoint`` (the row it chose). The rest says how the step came about: ``gave_up`` (every keypoint
    failed: the policy stops), ``retry_round`` (how many times all m keypoints had failed before this step),
    ``scale`` (the step length factor after overshoots), ``undo`` / ``settle`` / ``faint`` (``keypoint+``'s steps
    that no keypoint decided: undoing an overshoot, the settling line search, a part of a few points), and
    ``predicted_score`` (a learned baseline's score of its drag).
    """

    point: np.ndarray | None = None
    displacement: np.ndarray | None = None
    keypoints: np.ndarray | None = None
    goal_keypoints: np.ndarray | None = None
    suction_keypoint: int | None = None
    gave_up: bool = False
    retry_round: int = 0
    scale: float = 1.0
    undo: bool = False
    settle: bool = False
    faint: bool = False
    predicted_score: float | None = None

    def __post_init__(self) -> None:
        if (self.point is None) != (self.displacement is None):
            raise ValueError("a Decision has both a point and a displacement (an action) or neither")
        if (self.keypoints is None) != (self.goal_keypoints is None):
            raise ValueError("a Decision has both keypoints and goal_keypoints (the pair it used) or neither")
        if self.suction_keypoint is not None and (self.keypoints is None or self.point is None):
            raise ValueError("a Decision's suction_keypoint needs its keypoints and the action it chose")

    @property
    def acts(self) -> bool:
        """Whether the step acted on something (a suction point and a drag)."""
        return self.point is not None


@runtime_checkable
class Policy(Protocol):
    """``seed`` and ``reset`` at the start of an episode, then ``act`` once per step.

    A policy that can say what it decided (a :class:`DecidingPolicy`: the keypoint policies and the learned
    baselines) exposes it too.
    """

    def seed(self, seed: int) -> None: ...

    def reset(self, obs: Any, info: dict) -> None: ...

    def act(self, obs: Any) -> np.ndarray: ...


@runtime_checkable
class DecidingPolicy(Policy, Protocol):
    """A :class:`Policy` with ``decision``: what its last ``act`` decided (None after ``reset``, before the first
    step), read by videos (the keypoints it used) and by the keypoint diagnostics."""

    decision: Decision | None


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

    def detect(
        self, pc_a: np.ndarray, pc_b: np.ndarray, mask_a: np.ndarray | None = None, mask_b: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]: ...


class GroundTruthDetector(KeypointDetector, Protocol):
    """A :class:`KeypointDetector` whose ``needs_ground_truth`` is true: ``set_pair(T_gt (4, 4), part_mask_a)``, the
    pair's true motion of the moving part and its mask in ``pc_a``, before each ``detect``."""

    def set_pair(self, T_gt: np.ndarray, part_mask_a: np.ndarray) -> None: ...
