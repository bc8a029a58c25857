"""Whether an episode's goal can be seen: how much of the goal render differs from the start render
(docs/design.md §3.12).

A point-cloud policy knows the goal only through the goal cloud. A cap turned about its own symmetry axis, a wheel
spun in place, a button pressed less than the cameras can resolve: their goal clouds look like their start clouds,
and no policy could tell what to do. The benchmark protocol therefore drops (and counts) episodes whose goal is not
observable, and draws the next one (:func:`reset_observable`).

The measure is taken on the full-resolution fused renders of the goal and start states (the clouds the observations
are sampled from, so sampling plays no part): both are thinned to one point per ``VOXEL`` cube, and a point of one
render *differs* when the other render has no point within ``TOLERANCE``. Rendering is deterministic and noise-free,
so identical geometry differs nowhere; a faceted round part of radius r and n sides turned about its axis moves its
surface by at most r(1 − cos(π/n)), under a millimetre for 24 sides and 10 cm, far inside the tolerance. The differing
area is the number of differing voxels of both renders times a voxel's face; a goal is observable when it reaches
``MIN_DIFFERING_AREA``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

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
        return (self.goal_voxels + self.start_voxels) * VOXEL**2

    @property
    def observable(self) -> bool:
        return self.area >= MIN_DIFFERING_AREA


def thin(points: np.ndarray, voxel: float = VOXEL) -> np.ndarray:
    """One point (the first) per ``voxel`` cube of ``points`` (K, 3)."""
    keys = voxel_keys(points, voxel)
    if not len(keys):
        return np.asarray(points)[:0]
    lo = keys.min(0)
    first, _ = _voxels(keys, lo, keys.max(0) - lo + 1)
    return np.asarray(points)[np.sort(first)]


def goal_difference(goal_points: np.ndarray, start_points: np.ndarray) -> GoalDifference:
    """The :class:`GoalDifference` of two full-resolution renders (K, 3) of one object."""
    goal_keys, start_keys = voxel_keys(goal_points), voxel_keys(start_points)
    if not len(goal_keys) or not len(start_keys):
        return GoalDifference(len(thin(goal_points)), len(thin(start_points)))
    lo = np.minimum(goal_keys.min(0), start_keys.min(0))
    span = np.maximum(goal_keys.max(0), start_keys.max(0)) - lo + 1
    (goal_first, goal_voxels), (start_first, start_voxels) = (_voxels(k, lo, span) for k in (goal_keys, start_keys))
    # thinned as thin() thins, in voxel order (a count does not depend on the order)
    goal, start = np.asarray(goal_points)[goal_first], np.asarray(start_points)[start_first]
    return GoalDifference(
        _unmatched(goal, _members(goal_voxels, start_voxels), start),
        _unmatched(start, _members(start_voxels, goal_voxels), goal),
    )


def voxel_keys(points: np.ndarray, voxel: float = VOXEL) -> np.ndarray:
    """The integer coordinates (K, 3) of the ``voxel`` cube holding each of ``points``."""
    return np.floor(np.asarray(points, dtype=np.float64) / voxel).astype(np.int64).reshape(-1, 3)


def _voxels(keys: np.ndarray, lo: np.ndarray, span: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The index of the first point of each voxel of ``keys`` and the voxel's number in the box (``lo``,
    ``lo + span``), in ascending voxel numbers. Each point's voxel number and index are packed into one integer and
    sorted: one sort of integers, where the unique rows of the keys (a sort of rows) cost a benchmark episode more
    than its reset."""
    count = len(keys)
    if float(np.prod(span.astype(np.float64))) * count >= 2.0**62:
        raise ValueError(f"{count} points spanning {span.tolist()} voxels: too many to thin")
    offset = keys - lo
    packed = np.sort(((offset[:, 0] * span[1] + offset[:, 1]) * span[2] + offset[:, 2]) * count + np.arange(count))
    voxel = packed // count
    first = np.concatenate([[True], voxel[1:] != voxel[:-1]])
    return packed[first] - voxel[first] * count, voxel[first]


def _members(voxels: np.ndarray, others: np.ndarray) -> np.ndarray:
    """Which of the (ascending, distinct) voxel numbers ``voxels`` are among the (ascending, distinct) ``others``."""
    at = np.minimum(np.searchsorted(others, voxels), len(others) - 1)
    return others[at] == voxels


def _unmatched(points: np.ndarray, shares_a_voxel: np.ndarray, other: np.ndarray) -> int:
    """How many of ``points`` have no point of ``other`` within ``TOLERANCE``. One that shares its voxel with a
    point of ``other`` has one (a voxel's diagonal, 8.7 mm, is inside the tolerance); the others, the changed
    surface and its rim, are looked up in a k-d tree of ``other`` (built unbalanced: twice as fast, and the points a
    bounded query finds do not depend on the tree's shape)."""
    rest = points[~shares_a_voxel]
    if not len(rest):
        return 0
    distance, _ = cKDTree(other, balanced_tree=False, compact_nodes=False).query(rest, distance_upper_bound=TOLERANCE)
    return int(np.isinf(distance).sum())


def reset_observable(
    env, rng: np.random.Generator, category: str, seed: int, before_reset: Callable[[int], None] | None = None
):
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
    raise RuntimeError(f"{category}: no observable goal in {MAX_DRAWS} episode draws (docs/design.md §3.12)")
