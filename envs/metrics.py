"""Manipulation metrics, one implementation for every caller (docs/design.md §3.2).

- d_t = |q_t − q_goal| of the target joint, in its native unit (rad or m); d_0 at the start.
- Strict normalized distance = min(d_T, d_0) / d_0 (the 3D Implicit Transporter's clipped UMPNet metric,
  docs/paper_notes.md §5.7); success ⇔ < 0.1 (FlowBot3D's threshold). d_0 = 0 counts as 1.0 and no success.
- Paper rule (docs/paper_notes.md §5.6): the goal counts as reached, and the distance as 0 from then on, once the
  joint comes within τ of the goal or crosses it from either side, with τ = 0.1 rad (revolute) or 0.05 m (prismatic),
  capped at range / 3.5 (UMPNet ``get_init_boundary``). The released code keeps the true residual when the goal is
  reached exactly on the last step; this implementation applies the rule uniformly. Reported beside the strict metric.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SUCCESS_THRESHOLD = 0.1  # FlowBot3D success_threshold on the normalized distance
REACH_TOLERANCE = {"revolute": 0.1, "prismatic": 0.05}  # UMPNet get_init_boundary, rad / m
REACH_RANGE_DIVISOR = 3.5  # UMPNet: tolerance capped at range / 3.5


def normalized_distance(distance: float, d0: float) -> float:
    """min(d, d0) / d0; 1.0 when d0 is zero (nothing to do counts as not done, as the paper's code does)."""
    if not d0 > 0:
        return 1.0
    return float(min(distance, d0) / d0)


def reach_tolerance(joint_type: str, joint_range: float) -> float:
    if joint_type not in REACH_TOLERANCE:
        raise ValueError(f"joint_type must be one of {sorted(REACH_TOLERANCE)}, got {joint_type!r}")
    return float(min(REACH_TOLERANCE[joint_type], joint_range / REACH_RANGE_DIVISOR))


def reached_paper_rule(q_prev: float, q_now: float, q_goal: float, tolerance: float) -> bool:
    """UMPNet's reach test: within tolerance, or crossing the goal from either side."""
    return (
        (q_prev > q_goal and q_now < q_goal + tolerance)
        or (q_prev < q_goal and q_now > q_goal - tolerance)
        or abs(q_now - q_goal) < tolerance
    )


@dataclass
class EpisodeProgress:
    """Tracks one episode's target-joint trajectory and its metrics step by step."""

    q_goal: float
    q_start: float
    joint_type: str
    joint_range: float

    def __post_init__(self) -> None:
        self.d0 = abs(self.q_start - self.q_goal)
        self.tolerance = reach_tolerance(self.joint_type, self.joint_range)
        self.q_prev = self.q_start
        self.q_now = self.q_start
        self.reached_paper = False

    def update(self, q_now: float) -> float:
        """Record the target joint's new value; returns the decrease of d_t / d_0 over the step (the env's reward)."""
        before = self.relative_distance
        self.q_prev, self.q_now = self.q_now, float(q_now)
        if self.d0 > 0 and reached_paper_rule(self.q_prev, self.q_now, self.q_goal, self.tolerance):
            self.reached_paper = True
        return float(before - self.relative_distance)

    @property
    def distance(self) -> float:
        return abs(self.q_now - self.q_goal)

    @property
    def relative_distance(self) -> float:
        """d_t / d_0, not clipped (1.0 when d_0 is zero): its decreases sum to 1 − d_T / d_0 over an episode."""
        return self.distance / self.d0 if self.d0 > 0 else 1.0

    @property
    def normalized_distance(self) -> float:
        return normalized_distance(self.distance, self.d0)

    @property
    def normalized_distance_paper(self) -> float:
        return 0.0 if self.reached_paper else self.normalized_distance

    @property
    def success(self) -> bool:
        return self.normalized_distance < SUCCESS_THRESHOLD

    @property
    def progress(self) -> float:
        """Signed progress (q − q_start) / (q_goal − q_start): 1 at the goal, > 1 past it, < 0 moved away from it,
        which the unsigned distance cannot tell apart (0.0 when start and goal coincide)."""
        span = self.q_goal - self.q_start
        return float((self.q_now - self.q_start) / span) if span else 0.0

    @property
    def success_paper(self) -> bool:
        return self.normalized_distance_paper < SUCCESS_THRESHOLD


def score_trajectory(
    q: np.ndarray | list[float], q_goal: float, joint_type: str, joint_range: float
) -> dict[str, float | bool]:
    """Metrics of a whole target-joint trajectory q_0 … q_T (q_0 = start)."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 1 or len(q) < 1:
        raise ValueError("q must be a 1-D trajectory with at least the start value")
    progress = EpisodeProgress(q_goal, float(q[0]), joint_type, joint_range)
    for value in q[1:]:
        progress.update(float(value))
    return {
        "normalized_distance": progress.normalized_distance,
        "normalized_distance_paper": progress.normalized_distance_paper,
        "success": progress.success,
        "success_paper": progress.success_paper,
        "d0": progress.d0,
        "distance": progress.distance,
    }
