"""In-episode keypoint accuracy: the error of what a keypoint policy acted on, against the simulator's ground truth.

The ground truth is the correspondence of the ground-truth oracle (``baselines/detectors/oracle.py``): the target
part's rigid motion T from its current pose to the goal's (``target_motion_to_goal``), applied to the points that
lie on that part (``part_labels_of``); every other point stays where it is (the protocol keeps the other joints
equal in start and goal, docs/design.md §5.1). It is read before the step, for the state the policy observed,
and only observed: nothing here reaches the policy.

Per step, from the policy's ``decision`` (``policies.base.Decision``: the keypoints it used, the chosen keypoint, the
suction point and the drag):

- ``ackd``, ``add``, ``rr@0.1``, ``rr@0.05``, ``n_keypoints``: the perception metrics of the live (current, goal)
  keypoint pair (``eval.metrics.perception.pair_metrics``, T and the target part's points of the current cloud), so they
  compare with the perception benchmark's pair ACKD / ADD;
- ``following``: the fraction of the pair's keypoints that follow the target part
  (``eval.metrics.perception.following``: moved, and within 3 cm of where the true motion takes them), the error the
  noise curve singles out;
- ``chosen``, ``chosen_error`` (its CKD, m), ``chosen_on_part``: the keypoint that decided suction and drag;
- ``suction_on_part``, ``true_displacement``: where the ground truth takes the suction point (zero off the part);
- ``flow`` and ``flow_direction_error_deg``, ``flow_length_ratio``: the chosen keypoint's flow k_goal − k_cur, the
  displacement the detector predicts for the suction point, against its true displacement; ``flow_away``: that
  flow points away from the true displacement (more than 90° off), a step that moves the part the wrong way;
- ``drag``, ``drag_direction_error_deg``, ``drag_length_ratio``: the same for the commanded drag (after the
  rotation tangent, the gain and the clip: what the policy did with the prediction).

Angles and ratios are None where the true displacement is shorter than ``MIN_DISPLACEMENT`` (the suction point is
off the target part, or the part is at its goal). Steps whose action came from no keypoints (``keypoint+``'s undo and
settling steps) keep the suction and drag fields only; a step with no decision (the policy gave up, or the detector
found nothing) records None.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from articulated_goal.eval.metrics.perception import (
    RR_THRESHOLDS,
    ackd,
    apply,
    following,
    keypoint_errors,
    pair_metrics,
    repeatability,
)
from articulated_goal.policies.base import DecidingPolicy, Decision

MIN_DISPLACEMENT = 1e-4  # m: a shorter true displacement has no direction to compare with
# Episode means of these per-step fields; the length ratios get medians (a ratio to a small true displacement is
# unbounded, one such step would decide a mean).
MEAN_FIELDS = (
    "ackd",
    "add",
    "rr@0.1",
    "following",
    "chosen_error",
    "chosen_on_part",
    "suction_on_part",
    "flow_direction_error_deg",
    "flow_away",
    "drag_direction_error_deg",
)
MEDIAN_FIELDS = ("flow_length_ratio", "drag_length_ratio")


@dataclass(frozen=True)
class GroundTruth:
    """The target part's motion to the goal (4×4, world) and which points lie on the part, for one state."""

    motion: np.ndarray
    on_part: Callable[[np.ndarray], np.ndarray]  # (n, 3) points -> (n,) bool

    @classmethod
    def of(cls, env) -> GroundTruth:
        """Read from an ``ArticulatedGoal-v0`` env in its current state (the privileged helpers, docs/design.md
        §3.1), as ``GroundTruthKeypoints`` reads it."""
        env = env.unwrapped
        target = env.target_link
        return cls(
            np.asarray(env.target_motion_to_goal(), np.float64), lambda points: env.part_labels_of(points) == target
        )

    def goal_positions(self, points: np.ndarray, on: np.ndarray | None = None) -> np.ndarray:
        """Where the goal state has ``points`` (n, 3) of the current state: moved by the motion on the part,
        unchanged elsewhere; ``on`` is their on-part mask when already known (one label look-up per step)."""
        points = np.asarray(points, np.float64).reshape(-1, 3)
        on = np.asarray(self.on_part(points) if on is None else on, bool)
        return np.where(on[:, None], apply(self.motion, points), points) if len(points) else points

    def displacements(self, points: np.ndarray, on: np.ndarray | None = None) -> np.ndarray:
        """The true displacement of each of ``points`` to the goal (zero off the target part)."""
        points = np.asarray(points, np.float64).reshape(-1, 3)
        return self.goal_positions(points, on) - points


def direction_error_deg(predicted: np.ndarray, true: np.ndarray) -> float | None:
    """Angle (degrees) between a predicted and the true displacement; None when either has no direction."""
    p, t = np.linalg.norm(predicted), np.linalg.norm(true)
    if t < MIN_DISPLACEMENT or p < 1e-12:
        return None
    return float(np.degrees(np.arccos(np.clip(predicted @ true / (p * t), -1.0, 1.0))))


def length_ratio(predicted: np.ndarray, true: np.ndarray) -> float | None:
    """‖predicted‖ / ‖true‖ (1 = the right length, > 1 too long); None when the true displacement is ~0."""
    t = np.linalg.norm(true)
    return None if t < MIN_DISPLACEMENT else float(np.linalg.norm(predicted) / t)


def _vector(v: np.ndarray) -> list[float]:
    return [float(x) for x in v]


def step_diagnostics(truth: GroundTruth, decision: Decision | None, cloud: np.ndarray) -> dict[str, Any] | None:
    """The errors of one step's ``decision`` on the current ``cloud`` (module docstring)."""
    if decision is None or not decision.acts:
        return None
    point = np.asarray(decision.point, np.float64).reshape(1, 3)
    drag = np.asarray(decision.displacement, np.float64)
    s = decision.suction_keypoint
    kp_cur = np.asarray(decision.keypoints, np.float64).reshape(-1, 3) if s is not None else np.zeros((0, 3))
    cloud = np.asarray(cloud, np.float64).reshape(-1, 3) if s is not None else np.zeros((0, 3))
    on = np.asarray(truth.on_part(np.concatenate([point, kp_cur, cloud])), bool)  # one label look-up
    on_point, on_kp, on_cloud = on[0], on[1 : 1 + len(kp_cur)], on[1 + len(kp_cur) :]
    true = truth.displacements(point, on[:1])[0]
    out: dict[str, Any] = {
        "suction_on_part": bool(on_point),
        "true_displacement": _vector(true),
        "drag": _vector(drag),
        "drag_direction_error_deg": direction_error_deg(drag, true),
        "drag_length_ratio": length_ratio(drag, true),
    }
    if s is None:
        return out
    kp_goal = np.asarray(decision.goal_keypoints, np.float64).reshape(-1, 3)
    part = cloud[on_cloud]
    if len(part):
        out.update(pair_metrics(kp_cur, kp_goal, truth.motion, part))
    else:  # no point of the part in view: ADD has nothing to average over
        out.update(
            ackd=ackd(kp_cur, kp_goal, truth.motion),
            add=None,
            n_keypoints=len(kp_cur),
            **{f"rr@{r:g}": repeatability(kp_cur, kp_goal, truth.motion, r) for r in RR_THRESHOLDS},
        )
    out["following"] = float(following(kp_cur, kp_goal, truth.motion).mean())
    flow = kp_goal[s] - kp_cur[s]
    chosen_error = keypoint_errors(kp_cur[s : s + 1], kp_goal[s : s + 1], truth.motion)[0]
    angle = direction_error_deg(flow, true)
    out.update(
        chosen=int(s),
        chosen_error=float(chosen_error),
        chosen_on_part=bool(on_kp[s]),
        flow=_vector(flow),
        flow_direction_error_deg=angle,
        flow_away=None if angle is None else angle > 90.0,
        flow_length_ratio=length_ratio(flow, true),
    )
    return out


def episode_diagnostics(steps: list[dict | None]) -> dict[str, Any]:
    """Episode summary of the per-step diagnostics: ``steps`` (with a decision), ``keypoint_steps`` (decided by
    keypoints), the means of ``MEAN_FIELDS`` and the medians of ``MEDIAN_FIELDS`` over the steps that have them
    (None where none has)."""
    decided = [s for s in steps if s]
    out: dict[str, Any] = {"steps": len(decided), "keypoint_steps": sum("chosen" in s for s in decided)}
    for names, reduce in ((MEAN_FIELDS, np.mean), (MEDIAN_FIELDS, np.median)):
        for name in names:
            values = [float(s[name]) for s in decided if s.get(name) is not None]
            out[name] = float(reduce(values)) if values else None
    return out


class EpisodeDiagnostics:
    """Collects one episode's diagnostics: call :meth:`observe` after ``policy.act`` and before ``env.step``."""

    def __init__(self, env, policy) -> None:
        if not isinstance(policy, DecidingPolicy):
            raise ValueError(
                f"{type(policy).__name__} exposes no decision (a `decision` attribute, "
                f"policies.base.DecidingPolicy); keypoint diagnostics need a keypoint policy"
            )
        self.env, self.policy = env, policy
        self.steps: list[dict | None] = []

    def observe(self, obs: dict) -> dict | None:
        """The diagnostics of the decision the policy just took on ``obs``, recorded and returned."""
        step = step_diagnostics(GroundTruth.of(self.env), self.policy.decision, obs["pointcloud"])
        self.steps.append(step)
        return step

    def summary(self) -> dict[str, Any]:
        return episode_diagnostics(self.steps)
