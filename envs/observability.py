"""Whether an episode's goal can be seen: how much of the goal render differs from the start render
(docs/design.md §3.11).

A point-cloud policy knows the goal only through the goal cloud. A cap turned about its own symmetry axis, a wheel
spun in place, a button pressed less than the cameras can resolve: their goal clouds look like their start clouds,
and no policy could tell what to do. The benchmark protocol therefore drops (and counts) episodes whose goal is not
observable, and draws the next one (:func:`reset_observable`).

The measure is taken on the full-resolution fused renders of the goal and start states (the clouds the observations
are sampled from, so sampling plays no part): both are thinned to one point per ``VOXEL`` cube, and a point of one
render *differs* when the other render has no point within ``TOLERANCE``. Rendering is deterministic and noise-free,
so identical geometry differs nowhere; a faceted round part of radius r and n sides turned about its axis moves its
surface by at most r(1 − cos(π/n)), under a millimetre for 24 sides and 10 cm, far inside the tolerance. The differing area is the number of differing voxels of both renders
times a voxel's face; a goal is observable when it reaches ``MIN_DIFFERING_AREA``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

VOXEL = 0.005  # m: one point per 5 mm cube of each render, so the count measures area, not pixel density
TOLERANCE = 0.01  # m: a point differs when the other render has none this close (2 voxels)
MIN_DIFFERING_AREA = 5e-4  # m²: 20 voxels of 5 mm, a 2.2 cm square seen changed in the two renders together
MAX_DRAWS = 50  # episode draws before a category is declared to have no observable goal


@dataclass(frozen=True)
class GoalDifference:
    """How the goal render differs from the start render: differing voxels of each and their area."""

    goal_voxels: int  # goal-render voxels with no start point within TOLERANCE
    start_voxels: int  # start-render voxels with no goal point within TOLERANCE

    @property
    def area(self) -> float:
        """Differing surface, m² (voxel count times a voxel's face)."""
        return (self.goal_voxels + self.start_voxels) * VOXEL ** 2

    @property
    def observable(self) -> bool:
        return self.area >= MIN_DIFFERING_AREA


def thin(points: np.ndarray, voxel: float = VOXEL) -> np.ndarray:
    """One point (the first) per ``voxel`` cube of ``points`` (K, 3). The cube's three indices are packed into one
    integer, since ``np.unique`` over rows sorts them as records, four times slower at a render's 100,000 points."""
    points = np.asarray(points)
    if not len(points):
        return points
    keys = np.floor(points.astype(np.float64) / voxel).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    _, first = np.unique((keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2], return_index=True)
    return points[np.sort(first)]


def goal_difference(goal_points: np.ndarray, start_points: np.ndarray) -> GoalDifference:
    """The :class:`GoalDifference` of two full-resolution renders (K, 3) of one object."""
    goal, start = thin(goal_points), thin(start_points)
    if not len(goal) or not len(start):
        return GoalDifference(len(goal), len(start))
    # (unbalanced trees: the same neighbours, built in half the time on thinned renders)
    d_goal, _ = cKDTree(start, balanced_tree=False).query(goal, distance_upper_bound=TOLERANCE)
    d_start, _ = cKDTree(goal, balanced_tree=False).query(start, distance_upper_bound=TOLERANCE)
    return GoalDifference(int(np.isinf(d_goal).sum()), int(np.isinf(d_start).sum()))


def reset_observable(env, rng: np.random.Generator, category: str, seed: int,
                     before_reset: Callable[[int], None] | None = None):
    """Draw episodes of ``category`` from ``rng`` and reset ``env`` (a Gymnasium env of ``ArticulatedGoal-v0``,
    wrapped or not) into each under ``seed`` until one's goal is observable; returns ``(obs, info, spec, dropped)``,
    ``dropped`` the number of draws set aside. ``before_reset(k)`` runs before the reset of draw ``k`` (a recorder
    names the episode, or discards the dropped one). ``RuntimeError`` after :data:`MAX_DRAWS` draws without one."""
    task = env.unwrapped
    for dropped in range(MAX_DRAWS):
        spec = task.sample_episode_spec(rng, category)
        if before_reset is not None:
            before_reset(dropped)
        obs, info = env.reset(seed=seed, options={"episode": spec})
        if task.goal_difference().observable:
            return obs, info, spec, dropped
    raise RuntimeError(f"{category}: no observable goal in {MAX_DRAWS} episode draws (docs/design.md §3.11)")
