"""The joint that moves a part, read off the part's rigid motion between two observations.

A revolute joint turns its part about a fixed line; a prismatic one slides it along a direction. The rigid motion
x ↦ R·x + t that carries the part's keypoints from one cloud to the other (``common.geometry.kabsch``) therefore
gives the joint: a rotation of angle θ about unit axis a passes through the points p with (I − R)·p = t − (t·a)·a, a
line (its point nearest the keypoints is reported); without rotation, t itself is the slide. The type is revolute
when θ exceeds the keypoint policy's θ_thr (the paper's 0.1 rad, ``policies.keypoint``), the same rule by which that
policy decides between a rotation tangent and a straight drag.

Two additions, each measured on the perception pairs (docs/results.md, "Joint estimation from keypoints"):

- ``upright=True`` — the objects stand on the floor and only turn about the vertical (docs/design.md §5.1), and their
  joints are the furniture's: hinges and slides vertical or horizontal. The fitted axis is snapped to the vertical
  when within ``UPRIGHT_SNAP`` of it, else laid into the horizontal plane, and a rotation's angle and axis point are
  refitted about the snapped direction (:func:`rotation_about`). A prior on the world, not on the keypoints.
- :func:`estimate_joint_ransac` — keypoints that follow no common rigid motion (a base keypoint among the part's,
  a wrong correspondence) are left out by a consensus of minimal three-keypoint fits before the joint is read.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from articulated_goal.common.geometry import as_points, kabsch, rotation_angle_axis
from articulated_goal.policies.keypoint import ROTATION_THRESHOLD

JOINT_TYPES = ("revolute", "prismatic")
UP = np.array([0.0, 0.0, 1.0])  # the world's vertical (envs: z up)
UPRIGHT_SNAP = np.radians(45.0)  # an axis within this of the vertical is vertical, else horizontal (the midpoint)
RANSAC_INLIER = 0.5  # a keypoint agrees with a motion within this fraction of the keypoints' median displacement
RANSAC_MIN_INLIER = 0.02  # m, the agreement distance for (nearly) still keypoints: a cloud's resampling noise
RANSAC_MAX_SUBSETS = 200  # minimal subsets tried; all of them for up to 11 keypoints (C(11, 3) = 165)


@dataclass(frozen=True)
class JointEstimate:
    """A joint as seen from one motion of its part (world frame).

    ``axis``: unit rotation axis (revolute) or slide direction (prismatic), oriented so that ``amount`` ≥ 0;
    ``origin``: a point on the rotation axis, the one nearest the part (revolute; None for prismatic);
    ``amount``: the motion between the two observations, radians or metres; ``confidence`` in [0, 1]: the share of
    the keypoints' motion that one rigid motion explains (1 − RMS residual / RMS displacement).
    """

    joint_type: str
    axis: np.ndarray
    origin: np.ndarray | None
    amount: float
    confidence: float


def joint_from_motion(
    R: np.ndarray,
    t: np.ndarray,
    near: np.ndarray,
    joint_type: str | None = None,
    theta_threshold: float = ROTATION_THRESHOLD,
    confidence: float = 1.0,
) -> JointEstimate:
    """The joint of the rigid motion (R, t); ``near`` picks the point of a rotation axis; ``joint_type`` forces the
    type (the simulator's, for ground truth), else it is revolute when the angle exceeds ``theta_threshold``."""
    R, t, near = np.asarray(R, float), np.asarray(t, float), np.asarray(near, float)
    angle, axis = rotation_angle_axis(R)
    if joint_type is None:
        joint_type = "revolute" if angle > theta_threshold else "prismatic"
    if joint_type not in JOINT_TYPES:
        raise ValueError(f"joint_type must be one of {JOINT_TYPES}, got {joint_type!r}")
    if joint_type == "prismatic":
        length = float(np.linalg.norm(t))
        direction = t / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
        return JointEstimate("prismatic", direction, None, length, confidence)
    along = float(t @ axis)
    p0 = np.linalg.lstsq(np.eye(3) - R, t - along * axis, rcond=None)[0]
    origin = p0 + float((near - p0) @ axis) * axis
    return JointEstimate("revolute", axis, origin, float(angle), confidence)


def _check_keypoints(kp_a, kp_b) -> tuple[np.ndarray, np.ndarray]:
    kp_a, kp_b = as_points(kp_a, "kp_a"), as_points(kp_b, "kp_b")
    if kp_a.shape != kp_b.shape or len(kp_a) < 3:
        raise ValueError(
            f"joint estimation needs two sets of at least 3 corresponding keypoints, got {kp_a.shape} and {kp_b.shape}"
        )
    return kp_a, kp_b


def estimate_joint(kp_a, kp_b, theta_threshold: float = ROTATION_THRESHOLD, upright: bool = False) -> JointEstimate:
    """The joint of the part whose keypoints move from ``kp_a`` (m, 3) to ``kp_b`` (m, 3), rows corresponding;
    ``upright``: snap the axis to the vertical or the horizontal (module docstring).

    Three keypoints at least; ``ValueError`` otherwise. A detector's keypoints off the moving part (on the static
    base) pull the fit towards no motion; the confidence falls with them.
    """
    kp_a, kp_b = _check_keypoints(kp_a, kp_b)
    R, t = kabsch(kp_a, kp_b)
    residual = np.sqrt(np.mean(np.sum((kp_a @ R.T + t - kp_b) ** 2, axis=1)))
    motion = np.sqrt(np.mean(np.sum((kp_b - kp_a) ** 2, axis=1)))
    confidence = float(np.clip(1.0 - residual / motion, 0.0, 1.0)) if motion > 1e-12 else 0.0
    estimate = joint_from_motion(R, t, kp_a.mean(axis=0), theta_threshold=theta_threshold, confidence=confidence)
    return snap_upright(estimate, kp_a, kp_b) if upright else estimate


def upright_axis(axis: np.ndarray) -> np.ndarray:
    """``axis`` snapped to ±vertical within ``UPRIGHT_SNAP`` of it, else its direction in the horizontal plane."""
    axis = np.asarray(axis, float)
    up = float(axis @ UP)
    if abs(up) >= np.cos(UPRIGHT_SNAP):
        return UP * np.sign(up)
    level = axis - up * UP
    return level / np.linalg.norm(level)


def rotation_about(kp_a: np.ndarray, kp_b: np.ndarray, axis: np.ndarray) -> tuple[float, np.ndarray]:
    """The signed angle (right-handed about ``axis``) and the axis point (nearest the keypoints' centroid) of the
    rotation about direction ``axis`` that best carries ``kp_a`` to ``kp_b``: the 2-D Procrustes fit of their
    projections on the plane normal to ``axis``. A turn too small to place its centre gives the centroid."""
    e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    basis = np.stack([e1, np.cross(axis, e1)])
    a2, b2 = kp_a @ basis.T, kp_b @ basis.T
    ca, cb = a2.mean(axis=0), b2.mean(axis=0)
    H = (a2 - ca).T @ (b2 - cb)
    angle = float(np.arctan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1]))
    c, s = np.cos(angle), np.sin(angle)
    R2 = np.array([[c, -s], [s, c]])
    centroid = kp_a.mean(axis=0)
    if abs(angle) < 1e-6:
        return angle, centroid
    centre = np.linalg.solve(np.eye(2) - R2, cb - R2 @ ca)
    return angle, centre @ basis + (centroid @ axis) * axis


def snap_upright(estimate: JointEstimate, kp_a: np.ndarray, kp_b: np.ndarray) -> JointEstimate:
    """``estimate`` with its axis snapped (:func:`upright_axis`); a slide keeps its displacement along the snapped
    direction, a rotation is refitted about it (:func:`rotation_about`); amount ≥ 0 by orienting the axis."""
    axis = upright_axis(estimate.axis)
    if estimate.joint_type == "prismatic":
        along = float(np.mean(kp_b - kp_a, axis=0) @ axis)
        return JointEstimate("prismatic", axis * (np.sign(along) or 1.0), None, abs(along), estimate.confidence)
    angle, origin = rotation_about(kp_a, kp_b, axis)
    return JointEstimate("revolute", axis * (np.sign(angle) or 1.0), origin, abs(angle), estimate.confidence)


def consensus(kp_a, kp_b, max_subsets: int = RANSAC_MAX_SUBSETS, seed: int = 0) -> np.ndarray:
    """Boolean per keypoint: the largest set that one rigid motion carries within the agreement distance
    (``RANSAC_INLIER`` of the median displacement, at least ``RANSAC_MIN_INLIER``), over the rigid motions of
    three-keypoint subsets (all of them, or ``max_subsets`` drawn with ``seed``); ties go to the smaller summed
    residual. All keypoints when no subset gathers more than three."""
    kp_a, kp_b = _check_keypoints(kp_a, kp_b)
    m = len(kp_a)
    tolerance = max(RANSAC_INLIER * float(np.median(np.linalg.norm(kp_b - kp_a, axis=1))), RANSAC_MIN_INLIER)
    subsets = list(itertools.combinations(range(m), 3))
    if len(subsets) > max_subsets:
        rng = np.random.default_rng(seed)
        subsets = [subsets[i] for i in rng.choice(len(subsets), max_subsets, replace=False)]
    best, best_key = np.ones(m, bool), (3, -np.inf)
    for subset in subsets:
        R, t = kabsch(kp_a[list(subset)], kp_b[list(subset)])
        residual = np.linalg.norm(kp_a @ R.T + t - kp_b, axis=1)
        inliers = residual < tolerance
        key = (int(inliers.sum()), -float(np.minimum(residual, tolerance).sum()))
        if key > best_key:
            best, best_key = inliers, key
    return best


def estimate_joint_ransac(
    kp_a, kp_b, theta_threshold: float = ROTATION_THRESHOLD, upright: bool = False, seed: int = 0
) -> JointEstimate:
    """:func:`estimate_joint` on the keypoints of the :func:`consensus` only; the confidence is that fit's times
    the share of the keypoints it kept."""
    kp_a, kp_b = _check_keypoints(kp_a, kp_b)
    keep = consensus(kp_a, kp_b, seed=seed)
    estimate = estimate_joint(kp_a[keep], kp_b[keep], theta_threshold, upright)
    return JointEstimate(
        estimate.joint_type, estimate.axis, estimate.origin, estimate.amount, estimate.confidence * float(keep.mean())
    )
