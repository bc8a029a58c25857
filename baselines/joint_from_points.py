"""Joint estimation from the raw points where two clouds differ, alone or together with a detector's keypoints.

The baseline beside ``baselines.joint_estimation``: UMPNet's goal-difference mask (``common.goal_mask``) keeps the
points of each cloud with no point of the other nearby, which is mostly the moving part in its two poses; ICP
(``common.geometry.icp``, from the centroid shift) aligns the first set onto the second, and the motion found gives
the joint as for keypoints. A slide is refitted by ICP without rotation: the fitted rotation of a partly seen part is
noise that tilts the slide's direction. Confidence is the share of the first set that lands within the mask's
distance of the second.

:func:`estimate_joint_with_difference` joins the two readings where each measured better on the tuning splits
(docs/results.md, "Joint estimation from keypoints"): the type from the slide test (:func:`slide_type`), else from
the turn of the keypoints and of the differing points started from the keypoints' motion; the motion of that type
from the differing points alone.
"""

from __future__ import annotations

import math

import numpy as np
from articulated_goal.baselines.joint_estimation import (
    JOINT_TYPES,
    ROTATION_THRESHOLD,
    JointEstimate,
    estimate_joint,
    joint_from_motion,
    snap_upright,
)
from articulated_goal.common.geometry import as_points, hidden_from, icp, kabsch, rotation_angle_axis, slide_landing
from articulated_goal.common.goal_mask import DIFF_DISTANCE, differs
from articulated_goal.envs.cameras import CAMERA_EYES

MIN_POINTS = 3
TYPE_THRESHOLD = 0.15  # rad, of the mean turn of keypoints and differing points: chosen on the val split
SLIDE_LANDED = 0.7  # a slide along the differing points' shift lands this share of them: prismatic (val split)
TURN_LANDED = 0.6  # no slide lands this share: revolute (val split); in between the turn decides
LANDING_LONGEST = 0.4  # m, the longest slide tried (the benchmark's drawers and lids move less)
SEEN_SLIDE_LANDED = 0.75  # a level slide lands this share of what the cameras could see: prismatic (tuning splits)
LEVEL_DIRECTIONS = 72  # level directions tried, every 5° (the objects stand upright, drawers slide level)
SLIDE_SAMPLE = 400  # differing points per side the level search slides (every k-th point)
TRIM = 0.03  # m: the pairs that enter the ICP that checks a level slide for a turn


def estimate_joint_from_difference(
    pc_a,
    pc_b,
    joint_type: str | None = None,
    upright: bool = False,
    theta_threshold: float = ROTATION_THRESHOLD,
    landing: bool = False,
) -> JointEstimate:
    """The joint of the part that moved between clouds ``pc_a`` and ``pc_b`` (n, 3), from their differing points;
    ``joint_type`` given, the motion of that type, else revolute when the rigid fit turns more than
    ``theta_threshold`` (``landing``: where :func:`slide_share` does not decide, as in
    :func:`estimate_joint_with_difference`); ``upright``: the axis snapped as
    ``baselines.joint_estimation.snap_upright`` does. With fewer than three differing points on either side, no motion
    (prismatic, amount 0, confidence 0)."""
    if joint_type is not None and joint_type not in JOINT_TYPES:
        raise ValueError(f"joint_type must be one of {JOINT_TYPES} or None, got {joint_type!r}")
    pc_a, pc_b = as_points(pc_a, "pc_a"), as_points(pc_b, "pc_b")
    src, dst = differing_points(pc_a, pc_b)
    if len(src) < MIN_POINTS or len(dst) < MIN_POINTS:
        return JointEstimate("prismatic", np.array([0.0, 0.0, 1.0]), None, 0.0, 0.0)
    if joint_type is None and landing:
        joint_type = slide_type(pc_a, pc_b, src, dst)
    return fit_joint(src, dst, joint_type, upright, theta_threshold)


def differing_points(pc_a, pc_b) -> tuple[np.ndarray, np.ndarray]:
    """The points of cloud ``pc_a`` with no point of ``pc_b`` nearby, and those of ``pc_b`` with none of ``pc_a``."""
    pc_a, pc_b = as_points(pc_a, "pc_a"), as_points(pc_b, "pc_b")
    return pc_a[differs(pc_a, pc_b)], pc_b[differs(pc_b, pc_a)]


def fit_joint(
    src: np.ndarray,
    dst: np.ndarray,
    joint_type: str | None = None,
    upright: bool = False,
    theta_threshold: float = ROTATION_THRESHOLD,
) -> JointEstimate:
    """The joint of the motion carrying points ``src`` onto ``dst`` (``estimate_joint_from_difference``)."""
    revolute = joint_type == "revolute"
    if joint_type != "prismatic":
        R, t, dist = icp(src, dst)
        revolute = revolute or rotation_angle_axis(R)[0] > theta_threshold
    if not revolute:
        R, t, dist = icp(src, dst, rigid=False)
    estimate = joint_from_motion(
        R,
        t,
        src.mean(axis=0),
        joint_type="revolute" if revolute else "prismatic",
        confidence=float(np.mean(dist < DIFF_DISTANCE)),
    )
    return snap_upright(estimate, src, src @ R.T + t) if upright else estimate


def slide_share(pc_a: np.ndarray, pc_b: np.ndarray, src: np.ndarray, dst: np.ndarray) -> float:
    """How well one slide carries the differing points ``src`` of cloud ``pc_a`` onto their pose ``dst`` in ``pc_b``:
    the best share of ``common.geometry.slide_landing`` along the shift between their centroids. A drawer or a lid
    lifted straight up lands whole after its slide; a turned door lands on no slide."""
    shift = dst.mean(axis=0) - src.mean(axis=0)
    length = float(np.linalg.norm(shift))
    if length < 1e-9:
        return 0.0
    return float(slide_landing(src, dst, pc_a, pc_b, shift / length, LANDING_LONGEST)[1].max())


def level_slide(
    pc_a: np.ndarray, pc_b: np.ndarray, src: np.ndarray, dst: np.ndarray, eyes=CAMERA_EYES
) -> tuple[float, np.ndarray]:
    """(share, shift): the level slide that best carries the differing points ``src`` of cloud ``pc_a`` onto ``dst``
    in ``pc_b`` and back, counting only the points the other cloud's cameras at ``eyes`` could have seen
    (``common.geometry.hidden_from``) unless they land, over ``LEVEL_DIRECTIONS`` directions. An opened drawer hides
    the front below it and shows its sides and inside: counted whole, about a third of its differing points land on
    its true slide (docs/results.md, "Joint estimation from keypoints")."""
    src, dst = (points[:: math.ceil(len(points) / SLIDE_SAMPLE)] for points in (src, dst))
    hidden = hidden_from(src, pc_b, eyes), hidden_from(dst, pc_a, eyes)
    best, shift = 0.0, np.zeros(3)
    for angle in np.arange(LEVEL_DIRECTIONS) * 2 * np.pi / LEVEL_DIRECTIONS:
        direction = np.array([np.cos(angle), np.sin(angle), 0.0])
        shifts, shares = slide_landing(src, dst, pc_a, pc_b, direction, LANDING_LONGEST, hidden)
        i = int(shares.argmax())
        if shares[i] > best:
            best, shift = float(shares[i]), shifts[i] * direction
    return best, shift


def slide_type(pc_a: np.ndarray, pc_b: np.ndarray, src: np.ndarray, dst: np.ndarray, eyes=CAMERA_EYES) -> str | None:
    """The type the slide test decides: prismatic when a slide along the differing points' shift lands
    ``SLIDE_LANDED`` of them (:func:`slide_share`), or a level slide lands ``SEEN_SLIDE_LANDED`` of what the cameras
    could see (:func:`level_slide`) and ICP from it, on the pairs nearer than ``TRIM``, turns less than θ_thr;
    revolute when neither holds and no slide along the shift lands ``TURN_LANDED``; None in between."""
    share = slide_share(pc_a, pc_b, src, dst)
    if share >= SLIDE_LANDED:
        return "prismatic"
    seen, shift = level_slide(pc_a, pc_b, src, dst, eyes)
    if (
        seen >= SEEN_SLIDE_LANDED
        and rotation_angle_axis(icp(src, dst, start=(np.eye(3), shift), trim=TRIM)[0])[0] < ROTATION_THRESHOLD
    ):
        return "prismatic"
    return "revolute" if share < TURN_LANDED else None


def estimate_joint_with_difference(kp_a, kp_b, pc_a, pc_b) -> JointEstimate:
    """The joint from keypoints ``kp_a`` → ``kp_b`` and the differing points of clouds ``pc_a`` → ``pc_b``: prismatic
    when a slide along the differing points' shift lands ``SLIDE_LANDED`` of them (:func:`slide_share`), revolute when
    none lands ``TURN_LANDED``; in between revolute when the mean of two turn angles exceeds ``TYPE_THRESHOLD``, the
    keypoints' (upright prior) and the differing points' by ICP from the keypoints' motion. Then the motion of that
    type fitted to the differing points as :func:`estimate_joint_from_difference` fits it, upright. Without three
    differing points on either side, the keypoints' estimate."""
    kp_a, kp_b = as_points(kp_a, "kp_a"), as_points(kp_b, "kp_b")
    pc_a, pc_b = as_points(pc_a, "pc_a"), as_points(pc_b, "pc_b")
    src, dst = differing_points(pc_a, pc_b)
    if len(src) < MIN_POINTS or len(dst) < MIN_POINTS:
        return estimate_joint(kp_a, kp_b, upright=True)
    decided = slide_type(pc_a, pc_b, src, dst)
    if decided is not None:
        return fit_joint(src, dst, decided, upright=True)
    keypoints = estimate_joint(kp_a, kp_b, theta_threshold=0.0, upright=True)
    R = icp(src, dst, start=kabsch(kp_a, kp_b))[0]
    turn = 0.5 * (keypoints.amount + rotation_angle_axis(R)[0]) if keypoints.joint_type == "revolute" else 0.0
    return fit_joint(src, dst, "revolute" if turn > TYPE_THRESHOLD else "prismatic", upright=True)
