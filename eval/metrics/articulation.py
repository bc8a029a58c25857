"""Scores of a joint estimate against the simulator's joint (``eval/benchmark/run_articulation.py``).

The ground truth of a perception pair is its moving link's true rigid motion
(``eval.metrics.perception.relative_motion`` of the recorded link poses) read as a joint of the type the simulator
reports (``baselines.joint_estimation``): exact, since in a perception sequence only that joint moves.
- axis error: the angle between the estimated and the true axis lines, in degrees (0–90: an axis has no sign);
- axis position error (revolute pairs estimated revolute): the distance from the true axis point nearest the part to
  the estimated axis line, in metres;
- type accuracy: the estimated type is the simulator's;
- amount error (types equal): |estimated − true| motion, radians or metres.

:func:`keypoint_sources` says where a detector's keypoints leave the estimate: how many follow the part's true motion,
how many stay still (on the static base), how many do neither (a wrong correspondence), and the size of the
correspondence error against the motion itself.
"""

from __future__ import annotations

import numpy as np
from articulated_goal.baselines.joint_estimation import JointEstimate, joint_from_motion
from articulated_goal.eval.metrics.perception import FOLLOWING_DISTANCE, following, relative_motion
from scipy.spatial import cKDTree


def true_joint(seq: dict, source: int, target: int) -> JointEstimate:
    """The joint moved between frames ``source`` and ``target`` of perception sequence ``seq``."""
    T = relative_motion(seq["moving_link_pose"][source], seq["moving_link_pose"][target])
    part = seq["points"][source][seq["link_index"][source] == seq["moving_link"]]
    near = part.mean(axis=0) if len(part) else T[:3, 3]
    return joint_from_motion(T[:3, :3], T[:3, 3], near, joint_type=seq["joint_type"])


def keypoint_sources(seq: dict, source: int, target: int, kp_a: np.ndarray, kp_b: np.ndarray) -> dict:
    """Where keypoints ``kp_a`` → ``kp_b`` of a pair stand against its true motion, JSON-able: ``on_part`` (the
    source cloud's point nearest the keypoint is on the moving link), ``following``
    (``eval.metrics.perception.following``), ``still`` (moved less than ``FOLLOWING_DISTANCE``), ``wrong`` (the rest),
    and the medians over keypoints of the correspondence error and of the true displacement (m)."""
    T = relative_motion(seq["moving_link_pose"][source], seq["moving_link_pose"][target])
    moved = kp_a @ T[:3, :3].T + T[:3, 3]
    error = np.linalg.norm(moved - kp_b, axis=1)
    shift = np.linalg.norm(kp_b - kp_a, axis=1)
    nearest = cKDTree(seq["points"][source]).query(kp_a)[1]
    still = shift < FOLLOWING_DISTANCE
    follow = following(kp_a, kp_b, T)
    return {
        "on_part": int(np.sum(seq["link_index"][source][nearest] == seq["moving_link"])),
        "following": int(follow.sum()),
        "still": int(still.sum()),
        "wrong": int(np.sum(~follow & ~still)),
        "correspondence_error_m": float(np.median(error)),
        "true_displacement_m": float(np.median(np.linalg.norm(moved - kp_a, axis=1))),
    }


def axis_error_deg(estimate: JointEstimate, truth: JointEstimate) -> float:
    cos = abs(float(np.dot(estimate.axis, truth.axis)))
    return float(np.degrees(np.arccos(min(cos, 1.0))))


def axis_position_error(estimate: JointEstimate, truth: JointEstimate) -> float | None:
    """Distance (m) from the true axis point to the estimated axis line; None unless both are revolute."""
    if estimate.origin is None or truth.origin is None:
        return None
    rel = truth.origin - estimate.origin
    return float(np.linalg.norm(rel - (rel @ estimate.axis) * estimate.axis))


def joint_errors(estimate: JointEstimate, truth: JointEstimate) -> dict:
    """The scores of one estimate, JSON-able (None where a score does not apply)."""
    same_type = estimate.joint_type == truth.joint_type
    return {
        "type": estimate.joint_type,
        "type_correct": same_type,
        "axis_error_deg": axis_error_deg(estimate, truth),
        "axis_position_error_m": axis_position_error(estimate, truth),
        "amount_error": abs(estimate.amount - truth.amount) if same_type else None,
        "confidence": estimate.confidence,
    }
