"""The ground-truth oracle: m points spread over the moving part of the source cloud and their true positions in
the target. An upper bound for every detector, and a check of the metric code (ACKD = 0, ADD ≈ 0).

It needs the pair's ground truth: call ``set_pair(T_gt, part_mask_a)`` before ``detect``, with ``T_gt`` the 4x4
world-frame motion of the moving link from A to B (``eval.metrics.perception.relative_motion``) and ``part_mask_a`` the
boolean moving-part mask of ``pc_a``. Points are chosen by farthest-point sampling from a seeded start, so the
Kabsch fit of ADD is well conditioned; ``pc_b`` is not used. :class:`GroundTruthKeypoints` feeds it from an env's
ground truth, so the keypoint policy can run on it.
"""

from __future__ import annotations

from functools import partial

import numpy as np
from articulated_goal.baselines.detectors.base import DEFAULT_NUM_KEYPOINTS, check_cloud, check_mask, empty
from articulated_goal.baselines.detectors.corrupted import CorruptedDetector, Corruption
from articulated_goal.policies.base import KeypointDetector, Policy
from articulated_goal.policies.keypoint import KeypointPolicy
from articulated_goal.policies.keypoint_plus import KeypointPlusPolicy
from articulated_goal.policies.registration import DetectorEntry, PolicyEntry


def farthest_point_indices(points: np.ndarray, m: int, start: int) -> np.ndarray:
    chosen = [start]
    dist = np.linalg.norm(points - points[start], axis=1)
    for _ in range(min(m, len(points)) - 1):
        chosen.append(int(dist.argmax()))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return np.asarray(chosen, dtype=int)


class OracleDetector:
    needs_ground_truth = True

    def __init__(self, num_keypoints: int = DEFAULT_NUM_KEYPOINTS, seed: int = 0) -> None:
        self.num_keypoints = int(num_keypoints)
        self.seed(seed)
        self._pair: tuple[np.ndarray, np.ndarray] | None = None

    def seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def set_pair(self, T_gt, part_mask_a) -> None:
        T = np.asarray(T_gt, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"T_gt must be a finite 4x4 matrix, got shape {T.shape}")
        self._pair = (T, np.asarray(part_mask_a))

    def detect(self, pc_a, pc_b, mask_a=None, mask_b=None) -> tuple[np.ndarray, np.ndarray]:
        if self._pair is None:
            raise RuntimeError("the oracle detector needs the ground truth: call set_pair(T_gt, part_mask_a) first")
        pc_a = check_cloud(pc_a, "pc_a")
        T, part = self._pair
        idx = np.flatnonzero(check_mask(part, len(pc_a), "part_mask_a"))
        if len(idx) == 0:
            return empty()
        pts = pc_a[idx]
        kp_a = pts[farthest_point_indices(pts, self.num_keypoints, int(self.rng.integers(len(pts))))]
        return kp_a, kp_a @ T[:3, :3].T + T[:3, 3]


class GroundTruthKeypoints:
    """The oracle on an ``ArticulatedGoal-v0`` env's ground truth, for the keypoint policy (its upper bound):
    keypoints on the target part of the current cloud and where the true motion to the goal takes them."""

    needs_ground_truth = False  # it reads the ground truth from the env itself

    def __init__(self, env, num_keypoints: int = DEFAULT_NUM_KEYPOINTS, seed: int = 0):
        self.env = env.unwrapped
        if not hasattr(self.env, "target_motion_to_goal"):
            raise ValueError("GroundTruthKeypoints needs an ArticulatedGoal-v0 env")
        self.oracle = OracleDetector(num_keypoints, seed)

    def seed(self, seed: int) -> None:
        self.oracle.seed(seed)

    def detect(
        self, pc_a: np.ndarray, pc_b: np.ndarray, mask_a: np.ndarray | None = None, mask_b: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Masks are not needed: the part is the env's target part."""
        mask = self.env.part_labels_of(pc_a) == self.env.target_link
        self.oracle.set_pair(self.env.target_motion_to_goal(), mask)
        return self.oracle.detect(pc_a, pc_b)


def ground_truth_keypoint_policy(
    plus: bool, corruption: Corruption | None, env, checkpoint: str | None, seed: int
) -> Policy:
    """The keypoint policy (``plus``: ``keypoint+``) on ground-truth keypoints, corrupted by ``corruption``."""
    detector: KeypointDetector = GroundTruthKeypoints(env, seed=seed)
    if corruption is not None:
        detector = CorruptedDetector(detector, corruption, seed)
    return KeypointPlusPolicy(detector, seed=seed) if plus else KeypointPolicy(detector)


def _ground_truth_entry(plus: bool, description: str) -> PolicyEntry:
    return PolicyEntry(
        partial(ground_truth_keypoint_policy, plus, None),
        {},
        description,
        corrupted=partial(_corrupted_entry, plus, description),
    )


def _corrupted_entry(plus: bool, description: str, text: str) -> PolicyEntry:
    """The entry of "NAME@``text``": ``Corruption.parse(text)`` (``ValueError`` naming a bad item) of its keypoints."""
    corruption = Corruption.parse(text)
    return PolicyEntry(
        partial(ground_truth_keypoint_policy, plus, corruption), {}, f"{description}, corrupted ({corruption.label()})"
    )


DETECTOR_ENTRIES = {"oracle": DetectorEntry(OracleDetector)}
POLICY_ENTRIES = {
    "oracle-kp": _ground_truth_entry(False, "the keypoint policy on ground-truth keypoints"),
    "oracle-kp+": _ground_truth_entry(True, "keypoint+ on ground-truth keypoints"),
}
