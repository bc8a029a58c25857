"""Joint estimation from the raw points where two clouds differ, alone or with a keypoint detector's joint type.

The baseline beside ``policies.joint_estimation``: UMPNet's goal-difference mask (``policies.goal_mask``) keeps the
points of each cloud with no point of the other nearby, which is mostly the moving part in its two poses; ICP
(nearest neighbours, then ``common.geometry.kabsch``, from the centroid shift) aligns the first set onto the second,
and the motion found gives the joint as for keypoints. A slide is refitted by ICP without rotation: the fitted
rotation of a partly seen part is noise that tilts the slide's direction. Confidence is the share of the first set
that lands within the mask's distance of the second.

:func:`estimate_joint_with_difference` joins the two readings where each measured better on the tuning split
(docs/results.md, "Joint estimation from keypoints"): the type from the keypoints (upright prior), the motion of
that type from the differing points.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from articulated_goal.common.geometry import as_points, kabsch, rotation_angle_axis
from articulated_goal.policies.goal_mask import DIFF_DISTANCE, differs
from articulated_goal.policies.joint_estimation import (
    JOINT_TYPES, ROTATION_THRESHOLD, JointEstimate, estimate_joint, joint_from_motion, snap_upright)

ICP_ITERATIONS = 50
ICP_TOLERANCE = 1e-7  # m, change of the mean residual that ends the iterations
MIN_POINTS = 3


def icp(src: np.ndarray, dst: np.ndarray, rigid: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R, t, residuals): the motion carrying ``src`` onto ``dst`` by ICP from the centroid shift, a rigid motion
    or (``rigid=False``) a translation; residuals are each moved source point's distance to ``dst``."""
    tree = cKDTree(dst)
    R, t = np.eye(3), dst.mean(axis=0) - src.mean(axis=0)
    previous = np.inf
    for _ in range(ICP_ITERATIONS):
        dist, idx = tree.query(src @ R.T + t)
        if rigid:
            R, t = kabsch(src, dst[idx])
        else:
            t = np.mean(dst[idx] - src, axis=0)
        if previous - dist.mean() < ICP_TOLERANCE:
            break
        previous = dist.mean()
    return R, t, tree.query(src @ R.T + t)[0]


def estimate_joint_from_difference(pc_a, pc_b, joint_type: str | None = None, upright: bool = False,
                                   theta_threshold: float = ROTATION_THRESHOLD) -> JointEstimate:
    """The joint of the part that moved between clouds ``pc_a`` and ``pc_b`` (n, 3), from their differing points;
    ``joint_type`` given, the motion of that type, else revolute when the rigid fit turns more than
    ``theta_threshold``; ``upright``: the axis snapped as ``policies.joint_estimation.snap_upright`` does. With fewer
    than three differing points on either side, no motion (prismatic, amount 0, confidence 0)."""
    pc_a, pc_b = as_points(pc_a, "pc_a"), as_points(pc_b, "pc_b")
    if joint_type is not None and joint_type not in JOINT_TYPES:
        raise ValueError(f"joint_type must be one of {JOINT_TYPES} or None, got {joint_type!r}")
    src, dst = pc_a[differs(pc_a, pc_b)], pc_b[differs(pc_b, pc_a)]
    if len(src) < MIN_POINTS or len(dst) < MIN_POINTS:
        return JointEstimate("prismatic", np.array([0.0, 0.0, 1.0]), None, 0.0, 0.0)
    revolute = joint_type == "revolute"
    if joint_type != "prismatic":
        R, t, dist = icp(src, dst)
        revolute = revolute or rotation_angle_axis(R)[0] > theta_threshold
    if not revolute:
        R, t, dist = icp(src, dst, rigid=False)
    estimate = joint_from_motion(R, t, src.mean(axis=0), joint_type="revolute" if revolute else "prismatic",
                                 confidence=float(np.mean(dist < DIFF_DISTANCE)))
    return snap_upright(estimate, src, src @ R.T + t) if upright else estimate


def estimate_joint_with_difference(kp_a, kp_b, pc_a, pc_b) -> JointEstimate:
    """The type that keypoints ``kp_a`` → ``kp_b`` give under the upright prior, the motion of that type that the
    differing points of clouds ``pc_a`` → ``pc_b`` give under the same prior."""
    joint_type = estimate_joint(kp_a, kp_b, upright=True).joint_type
    return estimate_joint_from_difference(pc_a, pc_b, joint_type=joint_type, upright=True)
