"""``keypoint+``: the paper's keypoint policy (``policies/keypoint.py``) made to use every step it has.

The same detector and the same step (largest-flow keypoint, rotation tangent or flow, length λ·‖F‖), with what the
failure table of ``eval/metrics/failures.py`` pointed at, each switchable for the ablation (``Options``):

- ``retry`` — never give up while steps remain: the paper's loop walks down its m keypoints after steps that changed
  nothing and then stops; here, after the m keypoints failed, each further round re-detects (every observation is a
  fresh sample of the scene, so the keypoints differ), holds a random point near the keypoint instead of the
  nearest, and drags ``RETRY_LENGTH_FACTORS`` times as far (longer, then shorter, in turn).
- ``overshoot`` — notice a step that passed the goal or moved away from it, and correct with smaller steps in the
  other direction. Two signals, both from observations: the suction keypoint's flow to the goal turned around
  (its dot product with the previous flow is negative), or the clouds' gap to the goal (:func:`goal_gap`) grew.
  On a grown gap the last drag is undone at ``OVERSHOOT_SCALE`` of its length from where the held point went; either
  signal makes every later step ``OVERSHOOT_SCALE`` times shorter (down to ``MIN_SCALE``). (Undoing the drag on a
  turned-around flow too measured no better: 44 against 46 of the 57 development episodes. Nor did following
  through — after a drag that shrank the gap, the same drag again from where the held point went, a secant step on
  the gap: 24 against 27 of 32 development episodes; nor capping drags at the remaining gap over its decrease per
  metre of the last drag: 25 of 32; docs/results.md "keypoint+".) Off by default since ``region_drag``: its undo
  turned back drags that were right (development sets +2 / −0 and +1 / −0 episodes without it; docs/results.md,
  "Where the regions say the part goes"); ``keypoint+-with-overshoot`` keeps it.
- ``mask`` — suction on the part that must move: among the observed points within ``SUCTION_RADIUS`` of the
  keypoint, the nearest of the part's region (:func:`moving_points`: the largest connected region of the points
  where the current and goal clouds differ, UMPNet's goal-difference mask, ``common/goal_mask.py``, without the
  surfaces the part uncovers), else the region's point nearest the keypoint, else the nearest point. (Holding
  the nearest differing point within reach instead, the KitchenPot lid was never held in 8 of its 9 closing
  episodes of the benchmark: the keypoints lay on the pot's uncovered inside.)
- ``mask_detect`` — the detector sees only the points where the clouds differ (each cloud's points with no point
  of the other within ``MASK_DISTANCE``), so that its keypoints lie on the part that must move: the paper's "w/ mask"
  setting, with the goal-difference mask in place of ground truth. Full clouds when a mask has fewer than
  ``MIN_MASK_POINTS`` points.
- ``orient`` — a drag that opposes the shift from the current cloud's differing points to the goal's (their
  centroids) is turned around: the detector's correspondences on a sliding or turning part can flip sign from one
  observation to the next (a Table drawer of test_unseen was pushed out and pulled in by turns), while the differing
  regions say which way the part must go.
- ``shift_bound`` — a drag whose keypoints fit no rotation is no longer than the shift between the part's regions
  in the two clouds (:func:`region_shift`): for a part that translates out of its own footprint (a lid lifted
  straight up), its remaining displacement, where the detector's flow overshoots into the joint limit.
- ``region_drag`` — the held point goes where the rigid motion that carries the part's region in the current cloud
  onto its region in the goal cloud takes it (:func:`region_motion`), no farther than the keypoints' step: the
  keypoints choose where to hold and bound how far, the regions say where to. On the development episodes the
  drags along the keypoints were 30–43° off the held point's true displacement, those along the regions' motion 1–20°
  on hinges (docs/results.md, "Where the regions say the part goes"). A part that turns about an axis through
  itself and whose short way round is blocked by its joint limit (a cap 3-3.5 rad from its goal) goes the long way,
  a quarter turn at a time (:class:`OtherWayRound`): after a drag that moved nothing, the region's centroids at the
  first look, now and in the goal fix the circle it turns on, and the drags follow it the other way until the
  short way agrees.
- ``land_bound`` — a drag is no longer than the slide along it that lands the part on its goal pose
  (:func:`landing`): a sash or drawer dragged the detector's length passed a goal near its limit and pressed into it.
- ``settle`` — goals 10% of the range from a joint limit (UMPNet's protocol) are passed and the part is pressed
  against the limit, within ``MASK_DISTANCE`` of its goal pose, so nothing differs enough for the masks or the
  detector to point at it again; then, after a drag that moved the scene, the policy searches along that drag
  (:meth:`KeypointPlusPolicy._settle`) instead of detecting. At a fine distance (``scale``) the search goes on
  after a step whose motion ``changed`` (3 cm) cannot see: detecting on the full clouds there held other parts
  (a printer's flap and a suitcase's handle left 1-2 settling steps from their goals, docs/results.md "Small parts
  in ``keypoint+``").

- ``scale`` — the masks' distance follows how far the part still has to move (:func:`at_scale`): 4 cm while the
  clouds differ reliably there, else the coarsest of 3, 2, 1.5 and 1 cm at which they do, measured to the other
  cloud's local surface (``common.geometry.surface_distance``: two samples of one surface lie a centimetre apart
  point to point but on one plane), keeping only the largest connected regions; a part that moved along its own
  surface's normal (a pressed button) differs in one cloud only, and the other cloud's points nearest to that
  region stand for it there. At a distance below 4 cm the landing bound is off (its 2 cm tolerance is the size of
  the task), the settling steps shrink with the distance, and a difference that vanished after a drag counts as a
  move. A part too small for 25 points at any distance in the first look is held to the noise floor of each
  distance (:func:`min_region_points`); one too small for that floor too is faint, held by its largest region of
  a few points and dragged by that region's shift (:meth:`KeypointPlusPolicy._faint`): there the detector on the
  full clouds held other parts. On the novel categories' ``val_novel`` (docs/results.md, "Novel categories") the
  4 cm masks found nothing on buttons pressed 1-3 cm and caps pulled 2-5 cm.

Both masks use ``MASK_DISTANCE`` = 4 cm, not the baselines' 2 cm: two independent 5000-point samples of one surface
are often 2 cm apart, and at 2 cm 30–70% of the differing points lay off the target part in 5 of 8 test_seen
episodes looked at (Refrigerator, Toilet, Microwave, StorageFurniture), at 4–5 cm under 30% in 7 of 8.

(Dragging along the joint read off the keypoints instead — ``baselines.joint_estimation`` with its upright prior:
the tangent at the held point of the circle about the estimated hinge line, or the estimated slide — measured
worse on the same 20 episodes per category: 0.86 / 0.90 strict success on test_seen / test_unseen against 0.90 /
0.92; docs/results.md, "Joint estimation from keypoints".)

It sees what the non-privileged policies see: the two clouds, the detector's keypoints, its own actions and how the
observation changed after them.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from functools import partial

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from articulated_goal.common.geometry import (
    circle_through, icp, kd_tree, rotation_matrix, signed_angle, slide_landing, surface_distance)
from articulated_goal.envs.suction import MAX_DISPLACEMENT, clip_displacement
from articulated_goal.policies.base import KeypointDetector
from articulated_goal.common.goal_mask import differs
from articulated_goal.policies.keypoint import (
    DEFAULT_GAIN, NO_OP_ACTION, ROTATION_THRESHOLD, changed, drag_direction, rotating)
from articulated_goal.policies.keypoint import load_transporter
from articulated_goal.policies.registration import PolicyEntry

MASK_DISTANCE = 0.04  # m (module docstring)
MIN_MASK_POINTS = 50  # fewer differing points than this: nothing reliable differs, detect on the full clouds
# Finer distances for a task whose part moves less than MASK_DISTANCE (``scale``), coarsest first, measured to the
# other cloud's local surface (``common.geometry.surface_distance``), and the region each cloud's differing points
# must form there: two samples of one state differ by more than 1 cm from each other's surface in up to 87-784
# points, in connected regions of at most 12-22 (docs/results.md, "Small parts").
FINE_DISTANCES = (0.03, 0.02, 0.015, 0.01)  # m
DISTANCES = (MASK_DISTANCE, *FINE_DISTANCES)
MIN_REGION_POINTS = 25
# A part so small that no distance finds MIN_REGION_POINTS of it in the first observation (a printer's key: 15-30
# points in all) is held to the noise floor instead: regions of sampling noise shrink with the square of the distance
# (at most 12-22 points at 1 cm, 6-8 at 1.5 cm), so MIN_REGION_POINTS at the finest distance, falling as that
# square to no fewer than SMALL_PART_POINTS.
SMALL_PART_POINTS = 12
SMALL_FINEST_POINTS = 15  # a small part's floor at the finest distance, within its noise regions' 12-22
# A part that no distance finds SMALL_PART_POINTS of in the first look (a knob's pointer fin, a key on a front face:
# 1-7 points at 1-1.5 cm) is faint: the largest region of FAINT_POINTS at a fine distance is the best guess there is.
FAINT_POINTS = 3
COUNTERPART_NEIGHBOURS = 2  # points of a cloud that stand for each point of the other cloud's region (_counterpart)
SUCTION_RADIUS = 0.08  # m around the keypoint in which a point on the differing part is preferred to the nearest
COMPONENT_RADIUS = 0.03  # m: differing points this close belong to one region (moving_points)
RETRY_LENGTH_FACTORS = (2.0, 0.5)  # drag length factors of successive retry rounds (longer, then shorter)
OVERSHOOT_SCALE = 0.5  # step length factor after each detected overshoot
MIN_SCALE = 0.25  # the step length factor shrinks no further: steps this short still move a part off its limit
RETRY_MIN_LENGTH = 0.05  # m: a retry drags at least this far (a near-zero flow gives a drag that moves nothing)
GAP_CAP = 0.1  # m: a point's distance to the other cloud counts at most this much in the gap
GAP_RISE = 0.1  # the gap grew: more than 10% above the previous step's (resampling noise stays below; measured)
CUT_SHORT = 0.8  # the held point travelled less than this fraction of its drag: a joint limit stopped it
SETTLE_FRACTION = 0.2  # first settling step: this fraction of the last drag's travel
SETTLE_MIN = 0.01  # m: settling steps drag at least this far
LAND_SHARE = 0.9  # the search stops at the first shift that lands this fraction of the best shift's share
LAND_MIN = 0.5  # no shift lands this share of the points: the drag is no slide of the part, nothing bounds it
MIN_TURN = np.radians(20.0)  # the part's region turned at least this much before a drag that moved nothing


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
    def without(cls, name: str) -> "Options":
        """The defaults with ``name`` off (the ablation's rows)."""
        return cls(**{cls._known(name): False})

    @classmethod
    def with_(cls, name: str) -> "Options":
        """The defaults with ``name`` on (the ablation's row of an element that is off by default)."""
        return cls(**{cls._known(name): True})

    @classmethod
    def only(cls, name: str) -> "Options":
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
    to_goal = np.minimum(kd_tree(goal).query(cloud)[0], GAP_CAP)
    to_cloud = np.minimum(kd_tree(cloud).query(goal)[0], GAP_CAP)
    return float((to_goal.mean() + to_cloud.mean()) / 2)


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


def suction_point(cloud: np.ndarray, target: np.ndarray, moving: np.ndarray | None = None,
                  rng: np.random.Generator | None = None, anywhere: bool = True) -> np.ndarray:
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


def landing(current: np.ndarray, goal: np.ndarray, cloud: np.ndarray, goal_cloud: np.ndarray,
            direction: np.ndarray, longest: float) -> float | None:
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
    def of(cls, first: np.ndarray, now: np.ndarray, goal: np.ndarray) -> "OtherWayRound | None":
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
    def of(cls, cloud: np.ndarray, goal: np.ndarray, distance: float = MASK_DISTANCE,
           small: bool = False, faint: bool = False) -> "Differences":
        """At ``MASK_DISTANCE`` the points with no point of the other cloud that near; at a finer distance
        (``scale``) those or the points that far from its surface, and of them only the largest regions, since
        sampling alone makes scattered points differ there."""
        if distance >= MASK_DISTANCE:
            current, in_goal = differs(cloud, goal, distance), differs(goal, cloud, distance)
        else:
            current, in_goal = _off_surface(cloud, goal, distance), _off_surface(goal, cloud, distance)
        moving_current, moving_goal = largest_region(cloud, current), largest_region(goal, in_goal)
        if distance >= MASK_DISTANCE:
            return cls(current, in_goal, moving_current, moving_goal, distance, MIN_MASK_POINTS)
        least = FAINT_POINTS if faint else min_region_points(distance, small)
        moving_current = _counterpart(cloud, moving_current, goal[moving_goal], least)
        moving_goal = _counterpart(goal, moving_goal, cloud[moving_current], least)
        return cls(moving_current, moving_goal, moving_current, moving_goal, distance, least)

    @property
    def reliable(self) -> bool:
        """Enough differs to detect on and orient by: ``MIN_MASK_POINTS`` differing points in both clouds at
        ``MASK_DISTANCE``, regions of :func:`min_region_points` at a finer distance."""
        return min(self.current.sum(), self.goal.sum()) >= self.least


def min_region_points(distance: float, small: bool) -> int:
    """The points a differing region needs at a fine ``distance``, for a ``small`` part or not."""
    if not small:
        return MIN_REGION_POINTS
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


def at_scale(cloud: np.ndarray, goal: np.ndarray, coarsest: float, levels: tuple[float, ...] = DISTANCES,
             small: bool = False, faint: bool = False) -> Differences:
    """The clouds' :class:`Differences` at the coarsest of ``levels`` not above ``coarsest`` at which they are
    reliable, else at ``coarsest``: the distance follows how far the part still has to move (a button pressed
    2.5 cm differs at 2 cm, a flap near its goal at 1.5 cm), not a fixed size."""
    tried = []
    for distance in (d for d in levels if d <= coarsest):
        tried.append(Differences.of(cloud, goal, distance, small, faint))
        if tried[-1].reliable:
            return tried[-1]
    return tried[0] if tried else Differences.of(cloud, goal, coarsest, small, faint)


class KeypointPlusPolicy:
    """``keypoint+`` over any ``policies.base.KeypointDetector``."""

    def __init__(self, detector: KeypointDetector, options: Options = Options(), gain: float = DEFAULT_GAIN,
                 theta_threshold: float = ROTATION_THRESHOLD, max_displacement: float = MAX_DISPLACEMENT,
                 seed: int = 0):
        self.detector = detector
        self.options = options
        self.gain = gain
        self.theta_threshold = theta_threshold
        self.max_displacement = max_displacement
        self.rng = np.random.default_rng(seed)
        self.last: dict | None = None

    def seed(self, seed: int) -> None:
        """Seed the retries' random suction points and a stochastic detector's draws."""
        self.rng = np.random.default_rng(seed)
        self.detector.seed(seed)

    def reset(self, obs: dict, info: dict) -> None:
        self.failures = 0  # consecutive steps that changed nothing
        self.scale = 1.0  # step length factor, shrunk by each overshoot
        self._prev: dict | None = None  # cloud, point, displacement, gap, suction keypoint and its flow
        self.distance = MASK_DISTANCE  # the difference distance (:func:`at_scale`), finer as the part nears its goal
        self.reliable = False  # whether the last act's differences were reliable
        self.small = False  # a part too small for MIN_REGION_POINTS in the first observation (min_region_points)
        self.faint = False  # nor for SMALL_PART_POINTS (FAINT_POINTS): held by its region alone (_faint)
        self.first_region: np.ndarray | None = None  # the part's region's centroid when first found
        self.turn: OtherWayRound | None = None  # the long way round, while it lasts
        self.turned = False  # the long way was tried (once per episode)
        self.turn_from: np.ndarray | None = None  # the region's centroid at the last region drag
        self.last = None
        kd_tree(obs["goal_pointcloud"])  # the goal side, once per episode: every step's masks query its tree

    def act(self, obs: dict) -> np.ndarray:
        cloud = np.asarray(obs["pointcloud"], dtype=np.float64)
        goal = np.asarray(obs["goal_pointcloud"], dtype=np.float64)
        gap = goal_gap(cloud, goal) if self.options.overshoot or self.options.settle else 0.0
        levels = DISTANCES if self.options.scale else (MASK_DISTANCE,)
        diff = at_scale(cloud, goal, self.distance, levels, self.small, self.faint)
        if self._prev is None and not diff.reliable and self.options.scale:  # the first look finds no part
            small = at_scale(cloud, goal, self.distance, levels, small=True)
            self.small = small.reliable
            diff = small if self.small else diff
            if not self.small:  # nor for a small part's floor: the best guess
                faint = at_scale(cloud, goal, self.distance, FINE_DISTANCES, faint=True)
                self.faint = faint.reliable
                diff = faint if self.faint else diff
        self.distance = diff.distance
        fine = self.distance < MASK_DISTANCE
        prev, moved = self._prev, False
        if prev is not None:
            # A part that moves less than ``changed`` sees has moved when what differed reliably no longer does.
            moved = changed(prev["cloud"], cloud, prev["point"]) or (fine and self.reliable and not diff.reliable)
            self.failures = 0 if moved else self.failures + 1
        if self.faint and diff.reliable:
            return self._faint(cloud, goal, diff, gap)
        self.reliable = diff.reliable
        moving = diff.moving_current if self.options.mask else None
        if self.options.overshoot and moved and gap > prev["gap"] * (1 + GAP_RISE):
            return self._undo(cloud, moving, gap)
        searching = moved or (fine and prev is not None and prev["settle"])
        if self.options.settle and not diff.reliable and searching and np.any(prev["displacement"]):
            return self._settle(cloud, moving, gap)
        detect_on_masks = diff.reliable and self.options.mask_detect
        kp_cur, kp_goal = self.detector.detect(*((cloud[diff.current], goal[diff.goal]) if detect_on_masks
                                                 else (cloud, goal)))
        kp_cur, kp_goal = np.asarray(kp_cur, np.float64), np.asarray(kp_goal, np.float64)
        m = len(kp_cur)
        if m == 0 or (self.failures >= m and not self.options.retry):
            self._remember(cloud, cloud[0], np.zeros(3), gap)
            self.last = {"keypoints": kp_cur, "goal_keypoints": kp_goal, "gave_up": m > 0}
            return NO_OP_ACTION.copy()
        flow = kp_goal - kp_cur
        if (self.options.overshoot and moved and prev.get("keypoint") is not None and prev["keypoint"] < m
                and flow[prev["keypoint"]] @ prev["flow"] < 0):
            self.scale = max(MIN_SCALE, self.scale * OVERSHOOT_SCALE)  # the flow turned around: passed the goal
        order = np.argsort(-np.linalg.norm(flow, axis=1), kind="stable")
        rank, retry_round = self.failures % m, self.failures // m
        s = int(order[rank])
        direction = drag_direction(kp_cur, kp_goal, s, self.theta_threshold)
        if self.options.orient and diff.reliable:
            if direction @ (goal[diff.goal].mean(axis=0) - cloud[diff.current].mean(axis=0)) < 0:
                direction = -direction
        factor = RETRY_LENGTH_FACTORS[(retry_round - 1) % len(RETRY_LENGTH_FACTORS)] if retry_round else 1.0
        length = self.gain * self.scale * factor * float(np.linalg.norm(flow[s]))
        length = min(max(length, RETRY_MIN_LENGTH) if retry_round else length, self.max_displacement)
        part, goal_part = cloud[diff.moving_current], goal[diff.moving_goal]  # the part's regions in both clouds
        if self.options.shift_bound and not rotating(kp_cur, kp_goal, self.theta_threshold):
            shift = region_shift(part, goal_part)
            if shift is not None:
                length = min(length, float(np.linalg.norm(shift)))
        point = suction_point(cloud, kp_cur[s], moving, self.rng if retry_round else None)
        if self.options.region_drag and diff.reliable:
            way = self._other_way_round(point, part.mean(axis=0), goal_part.mean(axis=0), prev, moved)
            if way is None:
                R, t = region_motion(part, goal_part)
                way = R @ point + t - point
            reach = float(np.linalg.norm(way))
            if reach > 1e-6:
                direction, length = way / reach, min(length, self.scale * reach)
        if self.options.land_bound and diff.reliable and not fine:  # landing's tolerance is the size of a fine task
            bound = landing(part, goal_part, cloud, goal, direction, self.max_displacement)
            if bound is not None:
                length = min(length, bound)
        goal_region = goal_part if self.options.settle and diff.moving_goal.any() else None
        self._remember(cloud, point, direction * length, gap, s, flow[s], goal_region=goal_region)
        self.last = {"keypoints": kp_cur, "goal_keypoints": kp_goal, "suction_keypoint": s, "point": point,
                     "displacement": direction * length, "retry_round": retry_round, "scale": self.scale}
        return np.concatenate([point, direction * length]).astype(np.float32)

    def _other_way_round(self, point: np.ndarray, now: np.ndarray, goal: np.ndarray, prev: dict | None,
                         moved: bool) -> np.ndarray | None:
        """The held point's way the long way round (:class:`OtherWayRound`), once a drag of a part that had turned
        moved nothing while its regions still differ, until the short way agrees or that way is blocked too."""
        if self.first_region is None:
            self.first_region = now
            return None
        if self.turn is not None and not self.turn.turned(self.turn_from, now):  # blocked the long way too
            self.turn = None
        elif self.turn is None and not self.turned and prev is not None and not moved and not prev["settle"]:
            self.turn = OtherWayRound.of(self.first_region, now, goal)
            self.turned = self.turn is not None
        way = self.turn.drag(point, now, goal) if self.turn is not None else None
        if way is None:
            self.turn = None
        self.turn_from = now
        return way

    def _faint(self, cloud: np.ndarray, goal: np.ndarray, diff: Differences, gap: float) -> np.ndarray:
        """A part of a few points (``faint``): too few for the detector or ICP, so the region's point nearest its
        centroid is held (a random one of its points after a step that changed nothing) and dragged by the shift
        from the region's centroid to the goal region's."""
        part, goal_part = cloud[diff.moving_current], goal[diff.moving_goal]
        centre = part.mean(axis=0)
        point = part[int(self.rng.integers(len(part)))] if self.failures else \
            part[int(np.argmin(np.linalg.norm(part - centre, axis=1)))]
        displacement = clip_displacement(goal_part.mean(axis=0) - centre, self.max_displacement)
        self._remember(cloud, point, displacement, gap)
        self.last = {"point": point, "displacement": displacement, "faint": True, "scale": self.scale}
        return np.concatenate([point, displacement]).astype(np.float32)

    def _undo(self, cloud: np.ndarray, moving: np.ndarray | None, gap: float) -> np.ndarray:
        """The last drag moved the scene away from the goal: drag back, shorter, from where the held point went."""
        prev = self._prev
        self.scale = max(MIN_SCALE, self.scale * OVERSHOOT_SCALE)
        point = suction_point(cloud, prev["point"] + prev["displacement"], moving, anywhere=False)
        displacement = -OVERSHOOT_SCALE * prev["displacement"]
        self._remember(cloud, point, displacement, gap)
        self.last = {"point": point, "displacement": displacement, "undo": True, "scale": self.scale}
        return np.concatenate([point, displacement]).astype(np.float32)

    def _settle(self, cloud: np.ndarray, moving: np.ndarray | None, gap: float) -> np.ndarray:
        """Nothing differs enough to point at the part any more, but the last drag moved the scene: a line search
        along that drag. The part now lies near its goal pose, so it is held where the previous goal region (the
        goal's points that differed) comes nearest the drag's end; the first step reverses the drag if a limit cut
        it short (the held point got less than ``CUT_SHORT`` of the way), else continues it, by ``SETTLE_FRACTION``
        of the way it got; later steps hold where the last one ended and keep their way and length until the gap
        grows, then reverse at half the length."""
        prev = self._prev
        length = float(np.linalg.norm(prev["displacement"]))
        way = prev["displacement"] / length
        end = prev["point"] + prev["displacement"]
        if prev["settle"]:
            target = end
            if gap > prev["gap"] * (1 + GAP_RISE):
                way, length = -way, length * OVERSHOOT_SCALE
        else:
            region = prev["goal_region"]
            target = region[np.argmin(np.linalg.norm(region - end, axis=1))] if region is not None else end
            travel = float(np.linalg.norm(target - prev["point"]))
            way = -way if travel < CUT_SHORT * length else way
            length = SETTLE_FRACTION * travel
        displacement = way * max(length, SETTLE_MIN * self.distance / MASK_DISTANCE)
        point = suction_point(cloud, target, moving, anywhere=False)
        self._remember(cloud, point, displacement, gap, settle=True)
        self.last = {"point": point, "displacement": displacement, "settle": True, "scale": self.scale}
        return np.concatenate([point, displacement]).astype(np.float32)

    def _remember(self, cloud: np.ndarray, point: np.ndarray, displacement: np.ndarray, gap: float,
                  keypoint: int | None = None, flow: np.ndarray | None = None, settle: bool = False,
                  goal_region: np.ndarray | None = None) -> None:
        self._prev = {"cloud": cloud, "point": point, "displacement": displacement, "gap": gap,
                      "keypoint": keypoint, "flow": flow, "settle": settle, "goal_region": goal_region}


def transporter_keypoint_plus(options: Options, env, checkpoint: str | None, seed: int) -> KeypointPlusPolicy:
    """``keypoint+`` on the Transporter of ``checkpoint`` with its elements ``options`` (the ablation's rows switch
    one off)."""
    return KeypointPlusPolicy(load_transporter(checkpoint), options, seed=seed)


def _entry(options: Options, description: str) -> PolicyEntry:
    return PolicyEntry(partial(transporter_keypoint_plus, options), {}, description, load_transporter)


POLICY_ENTRIES = {
    "keypoint+": _entry(Options(), "the keypoint policy that does not give up, on the same detector"),
    "keypoint-orient": _entry(Options.only("orient"), "the paper's policy with keypoint+'s orient alone: a drag that "
                                                      "opposes the goal-difference shift is turned around"),
    **{f"keypoint+-no-{name}": _entry(Options.without(name), f"keypoint+ without its {name} element")
       for name in Options.default_on()},
    **{f"keypoint+-with-{name}": _entry(Options.with_(name), f"keypoint+ with its {name} element (off by default)")
       for name in Options.names() if name not in Options.default_on()},
}
