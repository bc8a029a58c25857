"""Perception metrics of correspondent keypoints (paper §4.3; definitions as in docs/paper_notes.md §4.2).

For a pair (source state, target state) of one sequence, the ground truth is the rigid motion of the swept joint's
moving link, T = pose_tgt · pose_src⁻¹. With predicted keypoints kp_src[i] ↔ kp_tgt[i] (world frame, metres):

- CKD_i = ‖kp_tgt[i] − T·kp_src[i]‖; ACKD = mean_i CKD_i;
- RR@r = fraction of keypoints with CKD_i < r (the paper's r = 0.1 m; 0.05 m is also reported);
- ADD = mean over the moving part's source points x of ‖T̂·x − T·x‖, where T̂ is the Kabsch fit of
  kp_src → kp_tgt (not normalized by object size, as in the authors' code).

A detector that returns no keypoint scores the authors' penalty: RR 0, ACKD and ADD 0.5 m (docs/paper_notes.md §4.2).
The Kabsch fit is ``common.geometry.kabsch``, the one the keypoint policy uses.
"""

from __future__ import annotations

import numpy as np
from articulated_goal.common.geometry import as_points, kabsch, to_matrix

RR_THRESHOLDS = (0.1, 0.05)  # metres; 0.1 is the paper's (tools/eval_repeat.py --inlier_radius default)
EMPTY_PENALTY = 0.5  # metres, ACKD and ADD of a pair without keypoints (tools/eval_repeat.py)
FOLLOWING_DISTANCE = 0.03  # m: a keypoint within this of where the true motion takes it follows the part, one that
# moved less is still (policies.keypoint's CHANGE_DISTANCE, the clouds' resampling noise)


def _transform(T, name: str = "T") -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 homogeneous matrix, got shape {T.shape}")
    return T


def relative_motion(pose_src, pose_tgt) -> np.ndarray:
    """The world-frame motion T = pose_tgt · pose_src⁻¹ that carries the link from the source to the target state."""
    return _transform(pose_tgt, "pose_tgt") @ np.linalg.inv(_transform(pose_src, "pose_src"))


def apply(T, x) -> np.ndarray:
    T, x = _transform(T), as_points(x, "points")
    return x @ T[:3, :3].T + T[:3, 3]


def keypoint_errors(kp_src, kp_tgt, T_gt) -> np.ndarray:
    """CKD_i = ‖kp_tgt[i] − T_gt·kp_src[i]‖ per keypoint (metres)."""
    kp_src, kp_tgt = as_points(kp_src, "kp_src"), as_points(kp_tgt, "kp_tgt")
    if kp_src.shape != kp_tgt.shape:
        raise ValueError(f"kp_src and kp_tgt must have the same shape, got {kp_src.shape} and {kp_tgt.shape}")
    return np.linalg.norm(kp_tgt - apply(T_gt, kp_src), axis=1)


def ackd(kp_src, kp_tgt, T_gt) -> float:
    e = keypoint_errors(kp_src, kp_tgt, T_gt)
    return float(e.mean()) if len(e) else EMPTY_PENALTY


def following(kp_src, kp_tgt, T_gt) -> np.ndarray:
    """Per keypoint: it moved by at least ``FOLLOWING_DISTANCE`` and landed within that of where T_gt takes it,
    i.e. it follows the moving part (a still keypoint on the base does not count)."""
    shift = np.linalg.norm(as_points(kp_tgt, "kp_tgt") - as_points(kp_src, "kp_src"), axis=1)
    return (keypoint_errors(kp_src, kp_tgt, T_gt) < FOLLOWING_DISTANCE) & (shift >= FOLLOWING_DISTANCE)


def repeatability(kp_src, kp_tgt, T_gt, threshold: float = RR_THRESHOLDS[0]) -> float:
    e = keypoint_errors(kp_src, kp_tgt, T_gt)
    return float(np.mean(e < threshold)) if len(e) else 0.0


def add(kp_src, kp_tgt, T_gt, part_points_src) -> float:
    """Mean ‖T̂·x − T_gt·x‖ over the moving part's source points x, T̂ = Kabsch(kp_src → kp_tgt)."""
    x = as_points(part_points_src, "part_points_src")
    if len(x) == 0:
        raise ValueError("ADD needs at least one point of the moving part")
    if len(np.asarray(kp_src).reshape(-1, 3)) == 0:
        return EMPTY_PENALTY
    T_hat = to_matrix(*kabsch(kp_src, kp_tgt))
    return float(np.linalg.norm(apply(T_hat, x) - apply(T_gt, x), axis=1).mean())


def pair_metrics(kp_src, kp_tgt, T_gt, part_points_src) -> dict[str, float]:
    """All metrics of one pair: ``ackd``, ``rr@0.1``, ``rr@0.05``, ``add`` and ``n_keypoints``."""
    kp_src = np.asarray(kp_src, dtype=np.float64).reshape(-1, 3)
    kp_tgt = np.asarray(kp_tgt, dtype=np.float64).reshape(-1, 3)
    out = {"ackd": ackd(kp_src, kp_tgt, T_gt)}
    out.update({f"rr@{r:g}": repeatability(kp_src, kp_tgt, T_gt, r) for r in RR_THRESHOLDS})
    out["add"] = add(kp_src, kp_tgt, T_gt, part_points_src)
    out["n_keypoints"] = len(kp_src)
    return out
