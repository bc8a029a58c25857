"""Perception metrics of correspondent keypoints (paper §4.3; definitions as in reference notes §4.2).

For a pair (source state, target state) of one sequence, the ground truth is the rigid motion of the swept joint's
moving link, T = pose_tgt · pose_src⁻¹. With predicted keypoints kp_src[i] ↔ kp_tgt[i] (world frame, metres):

- CKD_i = ‖kp_tgt[i] − T·kp_src[i]‖; ACKD = mean_i CKD_i;
- RR@r = fraction of keypoints with CKD_i < r (the paper's r = 0.1 m; 0.05 m is also reported);
- ADD = mean over the moving part's source points x of ‖T̂·x − T·x‖, where T̂ is the Kabsch fit of
  kp_src → kp_tgt (not normalized by object size, as in the authors' code).

A detector that returns no keypoint scores the authors' penalty: RR 0, ACKD and ADD 0.5 m (reference notes §4.2).
This is the one implementation; the policy and the Transporter's losses may call :func:`kabsch` too.
"""
from __future__ import annotations

import numpy as np

RR_THRESHOLDS = (0.1, 0.05)  # metres; 0.1 is the paper's (tools/eval_repeat.py --inlier_radius default)
EMPTY_PENALTY = 0.5  # metres, ACKD and ADD of a pair without keypoints (tools/eval_repeat.py)


def _points(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def _transform(T, name: str = "T") -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 homogeneous matrix, got shape {T.shape}")
    return T


def kabsch(src, dst, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (3, 3) and translation t (3,) minimising Σ w_i ‖R·src_i + t − dst_i‖² (no scale, no reflection).

    Safe on degenerate sets: a single point, identical points or collinear points give a valid rotation (the
    least-squares problem then has many solutions; SVD picks one) and never NaN; an empty set gives the identity.
    """
    src, dst = _points(src, "src"), _points(dst, "dst")
    if src.shape != dst.shape:
        raise ValueError(f"src and dst must have the same shape, got {src.shape} and {dst.shape}")
    if len(src) == 0:
        return np.eye(3), np.zeros(3)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape != (len(src),) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError("weights must be finite, non-negative, one per point, and not all zero")
    w = w / w.sum()
    c_src, c_dst = w @ src, w @ dst
    H = (src - c_src).T @ ((dst - c_dst) * w[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0  # reflection correction; det 0 (rank-deficient) -> keep
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, c_dst - R @ c_src


def to_matrix(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def relative_motion(pose_src, pose_tgt) -> np.ndarray:
    """The world-frame motion T = pose_tgt · pose_src⁻¹ that carries the link from the source to the target state."""
    return _transform(pose_tgt, "pose_tgt") @ np.linalg.inv(_transform(pose_src, "pose_src"))


def apply(T, x) -> np.ndarray:
    T, x = _transform(T), _points(x, "points")
    return x @ T[:3, :3].T + T[:3, 3]


def keypoint_errors(kp_src, kp_tgt, T_gt) -> np.ndarray:
    """CKD_i = ‖kp_tgt[i] − T_gt·kp_src[i]‖ per keypoint (metres)."""
    kp_src, kp_tgt = _points(kp_src, "kp_src"), _points(kp_tgt, "kp_tgt")
    if kp_src.shape != kp_tgt.shape:
        raise ValueError(f"kp_src and kp_tgt must have the same shape, got {kp_src.shape} and {kp_tgt.shape}")
    return np.linalg.norm(kp_tgt - apply(T_gt, kp_src), axis=1)


def ackd(kp_src, kp_tgt, T_gt) -> float:
    e = keypoint_errors(kp_src, kp_tgt, T_gt)
    return float(e.mean()) if len(e) else EMPTY_PENALTY


def repeatability(kp_src, kp_tgt, T_gt, threshold: float = RR_THRESHOLDS[0]) -> float:
    e = keypoint_errors(kp_src, kp_tgt, T_gt)
    return float(np.mean(e < threshold)) if len(e) else 0.0


def add(kp_src, kp_tgt, T_gt, part_points_src) -> float:
    """Mean ‖T̂·x − T_gt·x‖ over the moving part's source points x, T̂ = Kabsch(kp_src → kp_tgt)."""
    x = _points(part_points_src, "part_points_src")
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
