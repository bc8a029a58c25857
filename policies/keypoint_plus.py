"""``keypoint+``: the paper's keypoint policy (``policies/keypoint.py``) made to use every step it has.

The same detector and the same step (largest-flow keypoint, rotation tangent or flow, length λ·‖F‖), refined by
elements, each switched by the ``Options`` field of its name (all off: the paper's policy):

- ``retry`` — never give up while steps remain: after the m keypoints failed in turn, each round re-detects, holds a
  random point within ``SUCTION_RADIUS`` of the keypoint and drags ``RETRY_LENGTH_FACTORS`` times as far.
- ``overshoot`` (off by default) — a turned-around flow or a gap to the goal (:func:`goal_gap`) grown by ``GAP_RISE``
  makes later steps ``OVERSHOOT_SCALE`` times shorter (to ``MIN_SCALE``); a grown gap undoes the last drag (``_undo``).
- ``mask`` — suction on the part that must move: the largest connected region of the points where the clouds differ
  (``common/goal_mask.py``), within ``SUCTION_RADIUS`` of the keypoint or else nearest it (:func:`suction_point`).
- ``mask_detect`` — the detector sees only the differing points (the paper's "w/ mask" setting, the goal-difference
  mask in place of ground truth), while at least ``MIN_MASK_POINTS`` of them make the differences reliable.
- ``orient`` — a drag that opposes the shift from the current cloud's differing points to the goal's is turned
  around: the detector's correspondences can flip sign from one observation to the next, the differences do not.
- ``shift_bound`` — a drag whose keypoints fit no rotation is at most the regions' shift (:func:`region_shift`).
- ``region_drag`` — the held point goes where the rigid motion of the part's region onto its goal region takes it
  (:func:`region_motion`), no farther than the keypoints' step; the long way round where a limit blocks the short
  way (:class:`OtherWayRound`).
- ``land_bound`` — a drag is no longer than the slide along it that lands the part on its goal pose (:func:`landing`).
- ``settle`` — once nothing differs reliably (a part pressed against a limit within ``MASK_DISTANCE`` of its goal)
  but the last drag moved the scene, a line search along that drag instead of detecting (``_settle``).
- ``scale`` — the masks' distance follows how far the part still has to move (:func:`at_scale`: ``MASK_DISTANCE``,
  else the coarsest reliable of ``FINE_DISTANCES``), with the points a part's region needs (:data:`Floor`) fixed at
  the first look; a faint part is held by its region alone (``_faint``).

It sees what the non-privileged policies see: the two clouds, the detector's keypoints, its own actions and how the
observation changed after them. Why each element and constant is what it is, with the measurements and the variants
tried and not kept: docs/results.md, "Failure analysis and `keypoint+`", "`keypoint+`: the choices behind each
element" and "Small parts in `keypoint+`".
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import cached_property, partial
from typing import Literal

import numpy as np
from articulated_goal.common.geometry import (
    circle_through,
    icp,
    kd_tree,
    rotation_matrix,
    signed_angle,
    slide_landing,
    surface_distance,
)
from articulated_goal.common.goal_mask import differs
from articulated_goal.envs.suction import MAX_DISPLACEMENT, clip_displacement
from articulated_goal.policies.base import Decision, KeypointDetector
from articulated_goal.policies.keypoint import (
    DEFAULT_GAIN,
    NO_OP_ACTION,
    ROTATION_THRESHOLD,
    changed,
    drag_direction,
    load_transporter,
    rotating,
)
from articulated_goal.policies.registration import PolicyEntry
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

# Both masks' distance, not the baselines' 2 cm: two samples of one surface are often 2 cm apart, and at 2 cm the
# differing points lay off the target part far more often (docs/results.md, "Failure analysis and `keypoint+`")
MASK_DISTANCE = 0.04  # m
MIN_MASK_POINTS = 50  # fewer differing points than this: nothing reliable differs, detect on the full clouds
# Finer distances for a task whose part moves less than MASK_DISTANCE (``scale``), coarsest first, measured to the
# other cloud's local surface (``common.geometry.surface_distance``), and the region each cloud's differing points
# must form there, above the regions two samples of one state form (docs/results.md, "Small parts in `keypoint+`").
FINE_DISTANCES = (0.03, 0.02, 0.015, 0.01)  # m
DISTANCES = (MASK_DISTANCE, *FINE_DISTANCES)
MIN_REGION_POINTS = 25
# A part so small that no distance finds MIN_REGION_POINTS of it in the first observation (a printer's key) is held
# to the noise floor instead: regions of sampling noise shrink with the square of the distance, so
# SMALL_FINEST_POINTS at the finest distance, falling as that square to no fewer than SMALL_PART_POINTS.
SMALL_PART_POINTS = 12
SMALL_FINEST_POINTS = 15  # a small part's floor at the finest distance, within its noise regions' 12-22 points
# A part that no distance finds SMALL_PART_POINTS of in the first look (a knob's pointer fin, a key on a front face)
# is faint: the largest region of FAINT_POINTS at a fine distance is the best guess there is.
FAINT_POINTS = 3
COUNTERPART_NEIGHBOURS = 2  # points of a cloud that stand for each point of the other cloud's region (_counterpart)
SUCTION_RADIUS = 0.08  # m around the keypoint in which a point on the differing part is preferred to the nearest
COMPONENT_RADIUS = 0.03  # m: differing points this close belong to one region (moving_points)
RETRY_LENGTH_FACTORS = (2.0, 0.5)  # drag length factors of successive retry rounds (longer, then shorter)
OVERSHOOT_SCALE = 0.5  # step length factor after each detected overshoot
MIN_SCALE = 0.25  # the step length factor shrinks no further: steps this short still move a part off its limit
RETRY_MIN_LENGTH = 0.05  # m: a retry drags at least this far (a near-zero flow gives a drag that moves nothing)
GAP_CAP = 0.1  # m: a point's distance to the other cloud counts at most this much in the gap
GAP_RISE = 0.1  # the gap grew: more than 10% above the reference gap (resampling noise stays below)
GAP_MARGIN = 0.03  # m: the settling search's gap counts the points this near the part's regions (PartWindow)
CUT_SHORT = 0.8  # the held point travelled less than this fraction of its drag: a joint limit stopped it
SETTLE_FRACTION = 0.2  # first settling step: this fraction of the last drag's travel
SETTLE_MIN = 0.01  # m: settling steps drag at least this far
LAND_SHARE = 0.9  # the search stops at the first shift that lands this fraction of the best shift's share
LAND_MIN = 0.5  # no shift lands this share of the points: the drag is no slide of the part, nothing bounds it
MIN_TURN = np.radians(20.0)  # the part's region turned at least this much before a drag that moved nothing
# The points a part's differing region needs at a fine distance: ``regular`` MIN_REGION_POINTS, ``small`` a small
# part's noise floor, ``faint`` FAINT_POINTS (min_region_points); fixed at an episode's first look (``scale``).
Floor = Literal["regular", "small", "faint"]


@dataclass(frozen=True)
class Options:
    """The elements of ``keypoint+``, each on by default but ``overshoot``; all off, it acts as the paper's policy
    (``keypoint``)."""

    retry: bool = True
    overshoot: bool = False
    mask: bool = True
    mask_detect: bool = True
    orient: bool = True
    shift_bound: bool = True
    settle: bool = True
    region_drag: bool = True
    land_bound: bool = True
    scale: bool = True

    @classmethod
    def without(cls, name: str) -> Options:
        """The defaults with ``name`` off (the ablation's rows)."""
        return cls(**{cls._known(name): False})

    @classmethod
    def with_(cls, name: str) -> Options:
        """The defaults with ``name`` on (the ablation's row of an element that is off by default)."""
        return cls(**{cls._known(name): True})

    @classmethod
    def only(cls, name: str) -> Options:
        """The paper's policy with the one element ``name`` (what that element does alone)."""
        return cls(**{n: n == cls._known(name) for n in cls.names()})

    @classmethod
    def _known(cls, name: str) -> str:
        if name not in cls.names():
            raise ValueError(f"unknown keypoint+ element {name!r}; valid: {', '.join(cls.names())}")
        return name

    @staticmethod
    def names() -> tuple[str, ...]:
        return tuple(f.name for f in fields(Options))

    @staticmethod
    def default_on() -> tuple[str, ...]:
        """The elements on by default."""
        return tuple(n for n in Options.names() if getattr(Options(), n))


def goal_gap(cloud: np.ndarray, goal: np.ndarray) -> float:
    """Symmetric mean distance (each point's capped at ``GAP_CAP``) between the current and goal clouds: how far,
    as seen by the cameras, the scene is from the goal."""
    return two_way_gap(kd_tree(goal).query(cloud)[0], kd_tree(cloud).query(goal)[0])


def two_way_gap(to_goal: np.ndarray, to_cloud: np.ndarray) -> float:
    """The mean of each cloud's per-point distances to the other (each capped at ``GAP_CAP``), averaged both ways."""
    return float((np.minimum(to_goal, GAP_CAP).mean() + np.minimum(to_cloud, GAP_CAP).mean()) / 2)


@dataclass(frozen=True)
class PartWindow:
    """The ball about the part's regions in the current and goal clouds (with ``GAP_MARGIN``), in which the settling
    search measures the gap to the goal: over the whole scene a lever of a few centimetres a quarter of its way from
    its goal changes the gap by as little as resampling does (docs/results.md, "Small parts in `keypoint+`")."""

    centre: np.ndarray
    radius: float

    @classmethod
    def around(cls, *regions: np.ndarray) -> PartWindow:
        points = np.concatenate(regions)
        centre = points.mean(axis=0)
        return cls(centre, float(np.linalg.norm(points - centre, axis=1).max()) + GAP_MARGIN)

    def gap(self, cloud: np.ndarray, goal: np.ndarray) -> float:
        """The mean distance (each capped at ``GAP_CAP``) of each cloud's points inside the window to the other
        cloud's local surface (``common.geometry.surface_distance``), both ways: two samples of one surface lie on
        it, so the part's own motion is what the gap shows; the whole clouds' :func:`goal_gap` when either cloud
        has no point inside."""
        inside = [np.linalg.norm(points - self.centre, axis=1) <= self.radius for points in (cloud, goal)]
        if not all(mask.any() for mask in inside):
            return goal_gap(cloud, goal)
        return two_way_gap(surface_distance(cloud[inside[0]], goal)[0], surface_distance(goal[inside[1]], cloud)[0])


def largest_region(points: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Boolean per point: the largest connected region (``COMPONENT_RADIUS``) of the points ``mask`` selects."""
    selected = np.flatnonzero(mask)
    region = np.zeros(len(points), bool)
    if len(selected) == 0:
        return region
    pairs = cKDTree(points[selected]).query_pairs(COMPONENT_RADIUS, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(selected),) * 2)
    _, labels = connected_components(graph, directed=False)
    region[selected[labels == np.bincount(labels).argmax()]] = True
    return region


def moving_points(cloud: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Boolean per point of ``cloud``: the largest connected region of the points that lie more than
    ``MASK_DISTANCE`` from the goal cloud: the part that must move, without the smaller surfaces it uncovers (a
    raised lid shows the pot's inside, which the goal's lowered lid hides)."""
    return largest_region(cloud, differs(cloud, goal, MASK_DISTANCE))


def suction_point(
    cloud: np.ndarray,
    target: np.ndarray,
    moving: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    anywhere: bool = True,
) -> np.ndarray:
    """The observed point to hold for ``target``: given ``moving`` (the part that must move, :func:`moving_points`),
    its nearest point within ``SUCTION_RADIUS``, else (``anywhere``) its nearest point anywhere, else the nearest
    point; with ``rng`` a random one of the candidates within ``SUCTION_RADIUS``."""
    distance = np.linalg.norm(cloud - target, axis=1)
    candidates = np.flatnonzero(distance < SUCTION_RADIUS)
    if moving is not None:
        if moving[candidates].any():
            candidates = candidates[moving[candidates]]
        elif anywhere and moving.any():
            candidates = np.flatnonzero(moving)
            candidates = candidates[[np.argmin(distance[candidates])]]
    if len(candidates) == 0:
        return cloud[int(np.argmin(distance))]
    if rng is not None:
        return cloud[int(rng.choice(candidates))]
    return cloud[int(candidates[np.argmin(distance[candidates])])]


def region_shift(current: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """The shift from the part's region in the current cloud to its region in the goal cloud (the points
    :func:`moving_points` selects of each), centroid to centroid: for a part that translates out of its own
    footprint, its remaining displacement; None when either region has fewer than ``MIN_MASK_POINTS`` points."""
    if min(len(current), len(goal)) < MIN_MASK_POINTS:
        return None
    return goal.mean(axis=0) - current.mean(axis=0)


def region_motion(current: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rigid motion (R, t) that carries the part's region in the current cloud onto its region in the goal cloud
    (the points :func:`moving_points` selects of each): ICP from the centroid shift (``common.geometry.icp``)."""
    R, t, _ = icp(current, goal)
    return R, t


def landing(
    current: np.ndarray,
    goal: np.ndarray,
    cloud: np.ndarray,
    goal_cloud: np.ndarray,
    direction: np.ndarray,
    longest: float,
) -> float | None:
    """How far the part must slide along unit ``direction`` to land on its goal pose, or None: the first shift (up to
    ``longest``) whose share of landed points (``common.geometry.slide_landing``: the part's region in the current
    cloud, ``current``, slid onto the goal cloud and its region in the goal cloud, ``goal``, slid back onto the
    current cloud) reaches ``LAND_SHARE`` of the best shift's share, if that reaches ``LAND_MIN``. A sash sliding in
    its own plane differs only in two strips at its ends, whose centroids lie a sash's length apart, but its trailing
    strip lands on the goal's sash after exactly the slide."""
    shifts, share = slide_landing(current, goal, cloud, goal_cloud, direction, longest)
    if len(shifts) == 0 or share.max() < LAND_MIN:
        return None
    return float(shifts[np.argmax(share >= LAND_SHARE * share.max())])


@dataclass(frozen=True)
class OtherWayRound:
    """A part that turns about an axis through itself, blocked the short way round: its region's centroid at the
    first look, after the drags that moved it, and in the goal lie on one circle about that axis (``centre``,
    ``axis``); the goal lies the long way round, ``sense`` about the axis."""

    centre: np.ndarray
    axis: np.ndarray
    sense: float

    @classmethod
    def of(cls, first: np.ndarray, now: np.ndarray, goal: np.ndarray) -> OtherWayRound | None:
        """From the region's centroids at the first look, now and in the goal; None unless they lie on a circle
        smaller than ``SUCTION_RADIUS`` (an axis through the part, not a door's hinge) along which the part turned at
        least ``MIN_TURN``."""
        circle = circle_through(first, now, goal)
        if circle is None or circle[2] > SUCTION_RADIUS:
            return None
        centre, axis, _ = circle
        if abs(signed_angle(first - centre, now - centre, axis)) < MIN_TURN:
            return None
        return cls(centre, axis, -float(np.sign(signed_angle(now - centre, goal - centre, axis))))

    def turned(self, before: np.ndarray, now: np.ndarray) -> bool:
        """Whether the region's centroid turned at least half ``MIN_TURN`` about the axis from ``before`` to ``now``
        (``changed`` does not see a small part's turn)."""
        return abs(signed_angle(before - self.centre, now - self.centre, self.axis)) >= MIN_TURN / 2

    def drag(self, point: np.ndarray, now: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """The held point's way a quarter turn (at most what is left) the long way round, or None once the short way
        from the region's centroid ``now`` to the ``goal``'s turns the same way (the part passed the half turn)."""
        short = signed_angle(now - self.centre, goal - self.centre, self.axis)
        if np.sign(short) == self.sense:
            return None
        turn = self.sense * min(np.pi / 2, 2 * np.pi - abs(short))
        return self.centre + rotation_matrix(self.axis, turn) @ (point - self.centre) - point


@dataclass(frozen=True)
class Differences:
    """What differs between the current and goal clouds, found once per step for every element that reads it."""

    current: np.ndarray  # per current point: no goal point within the distance
    goal: np.ndarray  # per goal point: no current point within the distance
    moving_current: np.ndarray  # the largest connected region of ``current``: the part that must move
    moving_goal: np.ndarray  # the same in the goal cloud
    distance: float = MASK_DISTANCE
    least: int = MIN_MASK_POINTS  # differing points each cloud needs for the differences to be reliable

    @classmethod
    def of(
        cls, cloud: np.ndarray, goal: np.ndarray, distance: float = MASK_DISTANCE, floor: Floor = "regular"
    ) -> Differences:
        """At ``MASK_DISTANCE`` the points with no point of the other cloud that near; at a finer distance
        (``scale``) those or the points that far from its surface, and of them only the largest regions, since
        sampling alone makes scattered points differ there; the ``floor`` says how many points those regions need
        (:func:`min_region_points`)."""
        if distance >= MASK_DISTANCE:
            current, in_goal = differs(cloud, goal, distance), differs(goal, cloud, distance)
        else:
            current, in_goal = _off_surface(cloud, goal, distance), _off_surface(goal, cloud, distance)
        moving_current, moving_goal = largest_region(cloud, current), largest_region(goal, in_goal)
        if distance >= MASK_DISTANCE:
            return cls(current, in_goal, moving_current, moving_goal, distance, MIN_MASK_POINTS)
        least = min_region_points(distance, floor)
        moving_current = _counterpart(cloud, moving_current, goal[moving_goal], least)
        moving_goal = _counterpart(goal, moving_goal, cloud[moving_current], least)
        return cls(moving_current, moving_goal, moving_current, moving_goal, distance, least)

    @property
    def reliable(self) -> bool:
        """Enough differs to detect on and orient by: ``MIN_MASK_POINTS`` differing points in both clouds at
        ``MASK_DISTANCE``, regions of :func:`min_region_points` at a finer distance."""
        return min(self.current.sum(), self.goal.sum()) >= self.least

    @property
    def fine(self) -> bool:
        """Whether these are differences at a distance below ``MASK_DISTANCE`` (``scale``)."""
        return self.distance < MASK_DISTANCE


def min_region_points(distance: float, floor: Floor = "regular") -> int:
    """The points a differing region needs at a fine ``distance`` for a part of that ``floor`` (:data:`Floor`)."""
    if floor == "regular":
        return MIN_REGION_POINTS
    if floor == "faint":
        return FAINT_POINTS
    if floor != "small":
        raise ValueError(f"unknown floor {floor!r}; valid: regular, small, faint")
    return max(SMALL_PART_POINTS, int(np.ceil(SMALL_FINEST_POINTS * (min(FINE_DISTANCES) / distance) ** 2)))


def _counterpart(points: np.ndarray, region: np.ndarray, other: np.ndarray, least: int) -> np.ndarray:
    """``region`` of ``points``, or, when it has fewer than ``least`` points and the other cloud's region ``other``
    has not, the points nearest to ``other``'s (each one's ``COUNTERPART_NEIGHBOURS`` nearest): a part moved
    along its own surface's normal differs in one cloud only (a raised button's top has no counterpart in the
    pressed state, whose top lies against the raised one's sides), and this is where its surface lies in the cloud
    that shows no difference."""
    if region.sum() >= least or len(other) < least:
        return region
    counterpart = np.zeros(len(points), bool)
    counterpart[kd_tree(points).query(other, k=COUNTERPART_NEIGHBOURS)[1].ravel()] = True
    return counterpart


def _off_surface(points: np.ndarray, reference: np.ndarray, distance: float) -> np.ndarray:
    """Per point: farther than ``distance`` from ``reference``'s local surface, or than ``MASK_DISTANCE`` from its
    nearest point."""
    to_plane, to_point = surface_distance(points, reference)
    return (to_plane > distance) | (to_point > MASK_DISTANCE)


def at_scale(
    cloud: np.ndarray,
    goal: np.ndarray,
    coarsest: float,
    levels: tuple[float, ...] = DISTANCES,
    floor: Floor = "regular",
) -> Differences:
    """The clouds' :class:`Differences` at the coarsest of ``levels`` not above ``coarsest`` at which they are
    reliable, else at ``coarsest``: the distance follows how far the part still has to move (a button pressed
    2.5 cm differs at 2 cm, a flap near its goal at 1.5 cm), not a fixed size."""
    tried = []
    for distance in (d for d in levels if d <= coarsest):
        tried.append(Differences.of(cloud, goal, distance, floor))
        if tried[-1].reliable:
            return tried[-1]
    return tried[0] if tried else Differences.of(cloud, goal, coarsest, floor)


@dataclass(frozen=True)
class LastStep:
    """The step ``keypoint+`` took last, as the next step reads it."""

    cloud: np.ndarray  # the cloud it acted on
    point: np.ndarray  # the held point
    displacement: np.ndarray  # the drag
    gap: float  # the clouds' gap to the goal before it (:func:`goal_gap`; 0 when no element reads it)
    keypoint: int | None = None  # the suction keypoint of a keypoint step (``overshoot`` watches its flow)
    flow: np.ndarray | None = None  # that keypoint's flow
    settle: bool = False  # a step of the settling search
    goal_region: np.ndarray | None = None  # the goal's differing region the search holds near (``settle``)


@dataclass
class EpisodeState:
    """What ``keypoint+`` carries from step to step of one episode (new at each ``reset``)."""

    failures: int = 0  # consecutive steps that changed nothing
    scale: float = 1.0  # step length factor, shrunk by each overshoot
    distance: float = MASK_DISTANCE  # the difference distance (:func:`at_scale`), finer as the part nears its goal
    reliable: bool = False  # whether the differences were reliable at the last step that was not a faint part's
    floor: Floor = "regular"  # the points the part's region needs, fixed at the first look (``scale``)
    first_region: np.ndarray | None = None  # the part's region's centroid when first found (``region_drag``)
    turn: OtherWayRound | None = None  # the long way round, while it lasts
    turned: bool = False  # the long way was tried (once per episode)
    turn_from: np.ndarray | None = None  # the region's centroid at the last region drag
    window: PartWindow | None = None  # where the part's regions were at the last step that found them (``settle``)
    search_best: float = 0.0  # the settling search's least gap since its way was last set (``settle``)
    last_step: LastStep | None = None  # None before the episode's first step


@dataclass(frozen=True)
class Look:
    """One observation as a step reads it."""

    cloud: np.ndarray
    goal: np.ndarray
    diff: Differences
    gap: float  # the clouds' gap to the goal (:func:`goal_gap`; 0 when no element reads it)
    moved: bool  # the last step moved the scene (False at the first step)
    moving: np.ndarray | None  # per point of ``cloud``: the part suction prefers (``mask``), None without the mask

    @cached_property
    def part(self) -> np.ndarray:
        """The part's region in the current cloud."""
        return self.cloud[self.diff.moving_current]

    @cached_property
    def goal_part(self) -> np.ndarray:
        """The part's region in the goal cloud."""
        return self.goal[self.diff.moving_goal]

    @cached_property
    def difference_shift(self) -> np.ndarray:
        """From the centroid of the current cloud's differing points to the goal's (``orient``)."""
        return self.goal[self.diff.goal].mean(axis=0) - self.cloud[self.diff.current].mean(axis=0)


class KeypointPlusPolicy:
    """``keypoint+`` over any ``policies.base.KeypointDetector``."""

    def __init__(
        self,
        detector: KeypointDetector,
        options: Options = Options(),
        gain: float = DEFAULT_GAIN,
        theta_threshold: float = ROTATION_THRESHOLD,
        max_displacement: float = MAX_DISPLACEMENT,
        seed: int = 0,
    ):
        self.detector = detector
        self.options = options
        self.gain = gain
        self.theta_threshold = theta_threshold
        self.max_displacement = max_displacement
        self.rng = np.random.default_rng(seed)
        self.episode = EpisodeState()
        self.decision: Decision | None = None

    def seed(self, seed: int) -> None:
        """Seed the retries' random suction points and a stochastic detector's draws."""
        self.rng = np.random.default_rng(seed)
        self.detector.seed(seed)

    def reset(self, obs: dict, info: dict) -> None:
        """Start an episode: no step taken, nothing learnt of the part."""
        self.episode = EpisodeState()
        self.decision = None
        kd_tree(obs["goal_pointcloud"])  # the goal side, once per episode: every step's masks query its tree

    def act(self, obs: dict) -> np.ndarray:
        """One step: look, then the first of a faint part's drag, an undo, a settling step or a keypoint step that
        applies."""
        look = self._look(obs)
        episode, last = self.episode, self.episode.last_step
        if episode.floor == "faint" and look.diff.reliable:
            return self._faint(look)
        episode.reliable = look.diff.reliable
        if last is None:  # the first look: nothing to undo or settle
            return self._keypoint_step(look, None)
        if self.options.overshoot and look.moved and look.gap > last.gap * (1 + GAP_RISE):
            return self._undo(look, last)
        # at a fine distance the search goes on after a step that moved the part less than ``changed`` sees
        searching = look.moved or (look.diff.fine and last.settle)
        if self.options.settle and not look.diff.reliable and searching and np.any(last.displacement):
            return self._settle(look, last)
        return self._keypoint_step(look, last)

    def _look(self, obs: dict) -> Look:
        """The observation's clouds, their differences, gap to the goal, and whether the last step moved the scene
        (counting the steps in a row that did not)."""
        cloud = np.asarray(obs["pointcloud"], dtype=np.float64)
        goal = np.asarray(obs["goal_pointcloud"], dtype=np.float64)
        gap = goal_gap(cloud, goal) if self.options.overshoot or self.options.settle else 0.0
        diff = self._differences(cloud, goal)
        episode, last, moved = self.episode, self.episode.last_step, False
        if last is not None:
            # A part that moves less than ``changed`` sees has moved when what differed reliably no longer does.
            moved = changed(last.cloud, cloud, last.point) or (diff.fine and episode.reliable and not diff.reliable)
            episode.failures = 0 if moved else episode.failures + 1
        return Look(cloud, goal, diff, gap, moved, diff.moving_current if self.options.mask else None)

    def _differences(self, cloud: np.ndarray, goal: np.ndarray) -> Differences:
        """The clouds' differences at the distance the part's remaining motion needs (``scale``); at the first look,
        when they show no part, its floor: a small part's, else a faint part's, if either finds it."""
        episode = self.episode
        levels = DISTANCES if self.options.scale else (MASK_DISTANCE,)
        diff = at_scale(cloud, goal, episode.distance, levels, episode.floor)
        if episode.last_step is None and not diff.reliable and self.options.scale:  # the first look finds no part
            floors: tuple[tuple[Floor, tuple[float, ...]], ...] = (("small", levels), ("faint", FINE_DISTANCES))
            for floor, floor_levels in floors:
                found = at_scale(cloud, goal, episode.distance, floor_levels, floor)
                if found.reliable:
                    episode.floor, diff = floor, found
                    break
        episode.distance = diff.distance
        return diff

    def _keypoint_step(self, look: Look, last: LastStep | None) -> np.ndarray:
        """The paper's step, refined: detect, hold near the keypoint of the largest flow (the next one after each
        step that changed nothing), drag it the way and as far as the keypoints and the part's regions allow."""
        kp_cur, kp_goal = self._detect(look)
        m = len(kp_cur)
        if m == 0 or (self.episode.failures >= m and not self.options.retry):
            self.episode.last_step = LastStep(look.cloud, look.cloud[0], np.zeros(3), look.gap)
            self.decision = Decision(keypoints=kp_cur, goal_keypoints=kp_goal, gave_up=m > 0)
            return NO_OP_ACTION.copy()
        flow = kp_goal - kp_cur
        if (
            self.options.overshoot and look.moved and last is not None and self._flow_turned_around(flow, last)
        ):  # passed the goal
            self.episode.scale = max(MIN_SCALE, self.episode.scale * OVERSHOOT_SCALE)
        order = np.argsort(-np.linalg.norm(flow, axis=1), kind="stable")
        rank, retry_round = self.episode.failures % m, self.episode.failures // m
        s = int(order[rank])
        direction = self._keypoint_direction(look, kp_cur, kp_goal, s)
        length = self._keypoint_length(look, kp_cur, kp_goal, flow[s], retry_round)
        point = suction_point(look.cloud, kp_cur[s], look.moving, self.rng if retry_round else None)
        if look.diff.reliable:
            direction, length = self._along_regions(look, point, direction, length)
        displacement = direction * length
        goal_region = look.goal_part if self.options.settle and look.diff.moving_goal.any() else None
        if goal_region is not None and look.diff.moving_current.any():
            self.episode.window = PartWindow.around(look.part, goal_region)
        self.episode.last_step = LastStep(
            look.cloud, point, displacement, look.gap, s, flow[s], goal_region=goal_region
        )
        self.decision = Decision(
            point, displacement, kp_cur, kp_goal, s, retry_round=retry_round, scale=self.episode.scale
        )
        return np.concatenate([point, displacement]).astype(np.float32)

    def _detect(self, look: Look) -> tuple[np.ndarray, np.ndarray]:
        """The detector's keypoints on both clouds, on their differing points alone while those are reliable
        (``mask_detect``)."""
        diff = look.diff
        on_masks = diff.reliable and self.options.mask_detect
        kp_cur, kp_goal = self.detector.detect(
            *((look.cloud[diff.current], look.goal[diff.goal]) if on_masks else (look.cloud, look.goal))
        )
        return np.asarray(kp_cur, np.float64), np.asarray(kp_goal, np.float64)

    @staticmethod
    def _flow_turned_around(flow: np.ndarray, last: LastStep) -> bool:
        """Whether the last keypoint step's suction keypoint now flows against its flow then (``overshoot``)."""
        return (
            last.keypoint is not None
            and last.flow is not None
            and last.keypoint < len(flow)
            and flow[last.keypoint] @ last.flow < 0
        )

    def _keypoint_direction(self, look: Look, kp_cur: np.ndarray, kp_goal: np.ndarray, s: int) -> np.ndarray:
        """The paper's unit drag direction for keypoint ``s``, turned around where it opposes the shift of the
        reliable differing points (``orient``)."""
        direction = drag_direction(kp_cur, kp_goal, s, self.theta_threshold)
        if self.options.orient and look.diff.reliable and direction @ look.difference_shift < 0:
            direction = -direction
        return direction

    def _keypoint_length(
        self, look: Look, kp_cur: np.ndarray, kp_goal: np.ndarray, flow: np.ndarray, retry_round: int
    ) -> float:
        """λ·‖F‖ times the overshoot scale and the retry round's factor (at least ``RETRY_MIN_LENGTH`` on a
        retry), at most the largest displacement and, for keypoints that fit no rotation, the regions' shift
        (``shift_bound``)."""
        factor = RETRY_LENGTH_FACTORS[(retry_round - 1) % len(RETRY_LENGTH_FACTORS)] if retry_round else 1.0
        length = self.gain * self.episode.scale * factor * float(np.linalg.norm(flow))
        length = min(max(length, RETRY_MIN_LENGTH) if retry_round else length, self.max_displacement)
        if self.options.shift_bound and not rotating(kp_cur, kp_goal, self.theta_threshold):
            shift = region_shift(look.part, look.goal_part)
            if shift is not None:
                length = min(length, float(np.linalg.norm(shift)))
        return length

    def _along_regions(
        self, look: Look, point: np.ndarray, direction: np.ndarray, length: float
    ) -> tuple[np.ndarray, float]:
        """The keypoints' drag of ``point`` (unit ``direction``, ``length``) where the part's reliable regions say
        it goes (``region_drag``: no farther than the keypoints' step) and no farther than the slide that lands
        the part on its goal pose (``land_bound``, off at a fine distance: its tolerance is the size of the task)."""
        if self.options.region_drag:
            way = self._other_way_round(point, look.part.mean(axis=0), look.goal_part.mean(axis=0), look.moved)
            if way is None:
                R, t = region_motion(look.part, look.goal_part)
                way = R @ point + t - point
            reach = float(np.linalg.norm(way))
            if reach > 1e-6:
                direction, length = way / reach, min(length, self.episode.scale * reach)
        if self.options.land_bound and not look.diff.fine:
            bound = landing(look.part, look.goal_part, look.cloud, look.goal, direction, self.max_displacement)
            if bound is not None:
                length = min(length, bound)
        return direction, length

    def _other_way_round(self, point: np.ndarray, now: np.ndarray, goal: np.ndarray, moved: bool) -> np.ndarray | None:
        """The held point's way the long way round (:class:`OtherWayRound`), once a drag of a part that had turned
        moved nothing while its regions still differ, until the short way agrees or that way is blocked too."""
        episode, last = self.episode, self.episode.last_step
        if episode.first_region is None:
            episode.first_region = now
            return None
        if (
            episode.turn is not None
            and episode.turn_from is not None
            and not episode.turn.turned(episode.turn_from, now)
        ):  # blocked the long way too
            episode.turn = None
        elif episode.turn is None and not episode.turned and last is not None and not moved and not last.settle:
            episode.turn = OtherWayRound.of(episode.first_region, now, goal)
            episode.turned = episode.turn is not None
        way = episode.turn.drag(point, now, goal) if episode.turn is not None else None
        if way is None:
            episode.turn = None
        episode.turn_from = now
        return way

    def _faint(self, look: Look) -> np.ndarray:
        """A part of a few points (``faint``): too few for the detector or ICP, so the region's point nearest its
        centroid is held (a random one of its points after a step that changed nothing) and dragged by the shift
        from the region's centroid to the goal region's."""
        part, goal_part = look.part, look.goal_part
        centre = part.mean(axis=0)
        point = (
            part[int(self.rng.integers(len(part)))]
            if self.episode.failures
            else part[int(np.argmin(np.linalg.norm(part - centre, axis=1)))]
        )
        displacement = clip_displacement(goal_part.mean(axis=0) - centre, self.max_displacement)
        self.episode.window = PartWindow.around(part, goal_part)
        self.episode.last_step = LastStep(look.cloud, point, displacement, look.gap)
        self.decision = Decision(point, displacement, faint=True, scale=self.episode.scale)
        return np.concatenate([point, displacement]).astype(np.float32)

    def _undo(self, look: Look, last: LastStep) -> np.ndarray:
        """The last drag moved the scene away from the goal: drag back, shorter, from where the held point went."""
        self.episode.scale = max(MIN_SCALE, self.episode.scale * OVERSHOOT_SCALE)
        point = suction_point(look.cloud, last.point + last.displacement, look.moving, anywhere=False)
        displacement = -OVERSHOOT_SCALE * last.displacement
        self.episode.last_step = LastStep(look.cloud, point, displacement, look.gap)
        self.decision = Decision(point, displacement, undo=True, scale=self.episode.scale)
        return np.concatenate([point, displacement]).astype(np.float32)

    def _settle(self, look: Look, last: LastStep) -> np.ndarray:
        """Nothing differs enough to point at the part any more, but the last drag moved the scene: a line search
        along that drag. The part now lies near its goal pose, so it is held where the previous goal region (the
        goal's points that differed) comes nearest the drag's end; the first step reverses the drag if a limit cut
        it short (the held point got less than ``CUT_SHORT`` of the way), else continues it, by ``SETTLE_FRACTION``
        of the way it got; later steps hold where the last one ended and keep their way and length until the gap
        near the part (:class:`PartWindow`) rises ``GAP_RISE`` above the least it had since the way was set, then
        reverse at half the length. Every step drags at least ``SETTLE_MIN``, less in proportion at a fine distance
        (``scale``)."""
        length = float(np.linalg.norm(last.displacement))
        way = last.displacement / length
        end = last.point + last.displacement
        gap = self._part_gap(look)
        if last.settle:
            target = end
            if gap > self.episode.search_best * (1 + GAP_RISE):
                way, length = -way, length * OVERSHOOT_SCALE
                self.episode.search_best = gap
            else:
                self.episode.search_best = min(self.episode.search_best, gap)
        else:
            self.episode.search_best = gap
            region = last.goal_region
            target = region[np.argmin(np.linalg.norm(region - end, axis=1))] if region is not None else end
            travel = float(np.linalg.norm(target - last.point))
            way = -way if travel < CUT_SHORT * length else way
            length = SETTLE_FRACTION * travel
        displacement = way * max(length, SETTLE_MIN * self.episode.distance / MASK_DISTANCE)
        point = suction_point(look.cloud, target, look.moving, anywhere=False)
        self.episode.last_step = LastStep(look.cloud, point, displacement, look.gap, settle=True)
        self.decision = Decision(point, displacement, settle=True, scale=self.episode.scale)
        return np.concatenate([point, displacement]).astype(np.float32)

    def _part_gap(self, look: Look) -> float:
        """The gap to the goal where the part is (:class:`PartWindow`) once its regions were found, else
        :func:`goal_gap`'s."""
        window = self.episode.window
        return look.gap if window is None else window.gap(look.cloud, look.goal)


def transporter_keypoint_plus(options: Options, env, checkpoint: str | None, seed: int) -> KeypointPlusPolicy:
    """``keypoint+`` on the Transporter of ``checkpoint`` with its elements ``options`` (the ablation's rows switch
    one off)."""
    return KeypointPlusPolicy(load_transporter(checkpoint), options, seed=seed)


def _entry(options: Options, description: str) -> PolicyEntry:
    return PolicyEntry(partial(transporter_keypoint_plus, options), {}, description, load_transporter)


POLICY_ENTRIES = {
    "keypoint+": _entry(Options(), "the keypoint policy that does not give up, on the same detector"),
    "keypoint-orient": _entry(
        Options.only("orient"),
        "the paper's policy with keypoint+'s orient alone: a drag that "
        "opposes the goal-difference shift is turned around",
    ),
    **{
        f"keypoint+-no-{name}": _entry(Options.without(name), f"keypoint+ without its {name} element")
        for name in Options.default_on()
    },
    **{
        f"keypoint+-with-{name}": _entry(Options.with_(name), f"keypoint+ with its {name} element (off by default)")
        for name in Options.names()
        if name not in Options.default_on()
    },
}
