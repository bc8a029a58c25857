"""keypoint+ on hand-made keypoints: retries instead of giving up, overshoot correction, mask-based suction."""

import numpy as np
import pytest
from articulated_goal.common.geometry import LANDING_NEAR
from articulated_goal.eval.benchmark.registry import POLICIES
from articulated_goal.policies.keypoint import NO_OP_ACTION, KeypointPolicy
from articulated_goal.policies.keypoint_plus import (
    OVERSHOOT_SCALE,
    RETRY_LENGTH_FACTORS,
    RETRY_MIN_LENGTH,
    SETTLE_FRACTION,
    SUCTION_RADIUS,
    KeypointPlusPolicy,
    Options,
    goal_gap,
    landing,
    moving_points,
    region_shift,
    suction_point,
)

from tests.test_keypoint_policy import DOOR, HINGE, FixedDetector, _obs, _rotated

RNG = np.random.default_rng(3)
REGIONS_OFF = {"region_drag": False, "land_bound": False}  # the elements that read the regions' motion
# the keypoints, points around each (candidates for a perturbed suction point), and clutter
CLOUD = np.concatenate(
    [DOOR, (DOOR[:, None] + RNG.normal(0, 0.02, (len(DOOR), 10, 3))).reshape(-1, 3), RNG.uniform(-0.6, 0.6, (500, 3))]
)


class ScriptedDetector:
    """Returns the given (kp_cur, kp_goal) pairs in turn."""

    def __init__(self, pairs):
        self.pairs = list(pairs)

    def detect(self, pc_a, pc_b):
        return self.pairs.pop(0)


def test_give_up_is_replaced_by_retries_with_other_points_and_lengths():
    goal = _rotated(DOOR, -0.6)
    paper = KeypointPolicy(FixedDetector(DOOR, goal))
    plus = KeypointPlusPolicy(FixedDetector(DOOR, goal), seed=0)
    for p in (paper, plus):
        p.reset(_obs(CLOUD), {})
    m = len(DOOR)
    first = [plus.act(_obs(CLOUD)) for _ in range(m)]  # nothing ever changes: the paper's walk down the keypoints
    for _ in range(m):
        paper.act(_obs(CLOUD))
    assert np.array_equal(paper.act(_obs(CLOUD)), NO_OP_ACTION)
    retries = [plus.act(_obs(CLOUD)) for _ in range(2 * m)]
    assert not any(np.array_equal(a, NO_OP_ACTION) for a in retries)
    assert [plus.decision.retry_round] == [2]
    for k, factor in enumerate(RETRY_LENGTH_FACTORS):
        for rank in range(m):
            base, retry = first[rank], retries[k * m + rank]
            expected = min(max(factor * np.linalg.norm(base[3:]), RETRY_MIN_LENGTH), 0.3)
            assert np.linalg.norm(retry[3:]) == pytest.approx(expected, rel=1e-5)
            assert np.linalg.norm(retry[:3] - base[:3]) < SUCTION_RADIUS  # a point near the same keypoint
    points = np.array([a[:3] for a in retries])
    assert len(np.unique(points.round(6), axis=0)) > m  # perturbed: not always the nearest point again
    no_retry = KeypointPlusPolicy(FixedDetector(DOOR, goal), Options.without("retry"))
    no_retry.reset(_obs(CLOUD), {})
    assert np.array_equal([no_retry.act(_obs(CLOUD)) for _ in range(m + 1)][-1], NO_OP_ACTION)


def _moved(cloud, shift):
    out = cloud.copy()
    out[len(DOOR) :] += shift  # everything but the keypoints moved: the scene around the suction point changed
    return out


def test_flow_that_turned_around_shrinks_the_step_and_reverses_it():
    shift = np.array([0.2, 0.0, 0.0])
    past = np.array([-0.05, 0.0, 0.0])  # after the first step the goal lies behind the keypoints
    # (the clouds below show no difference, where ``settle`` would take over: test_settle_... has that case)
    policy = KeypointPlusPolicy(
        ScriptedDetector([(DOOR, DOOR + shift), (DOOR, DOOR + past)]), Options(overshoot=True, settle=False)
    )
    policy.reset(_obs(CLOUD), {})
    first = policy.act(_obs(CLOUD))
    np.testing.assert_allclose(first[3:], shift, atol=1e-6)
    cloud = _moved(CLOUD, [0.0, 0.0, 0.05])
    second = policy.act({"pointcloud": cloud, "goal_pointcloud": cloud})  # the gap did not grow: no undo
    assert policy.episode.scale == OVERSHOOT_SCALE
    np.testing.assert_allclose(second[3:], OVERSHOOT_SCALE * past, atol=1e-6)  # the other way, half as far


def test_a_step_that_moved_away_from_the_goal_is_undone_shorter():
    goal = CLOUD.copy()
    # (scale off: to it the clutter 1 cm from its goal is a faint part, which the detector is not asked about)
    policy = KeypointPlusPolicy(
        ScriptedDetector([(DOOR, DOOR + [0.1, 0.0, 0.0])]), Options(overshoot=True, scale=False)
    )
    near = _moved(CLOUD, [0.01, 0.0, 0.0])
    policy.reset({"pointcloud": near, "goal_pointcloud": goal}, {})
    first = policy.act({"pointcloud": near, "goal_pointcloud": goal})
    away = _moved(CLOUD, [0.05, 0.0, 0.0])
    assert goal_gap(away, goal) > goal_gap(near, goal)
    undo = policy.act({"pointcloud": away, "goal_pointcloud": goal})
    assert policy.decision.undo
    np.testing.assert_allclose(undo[3:], -OVERSHOOT_SCALE * first[3:], atol=1e-6)
    assert np.linalg.norm(undo[:3] - (first[:3] + first[3:])) < SUCTION_RADIUS  # where the held point went


def test_suction_prefers_points_where_current_and_goal_differ():
    keypoint = np.zeros(3)
    static = np.array([[0.01, 0.0, 0.0], [0.0, 0.5, 0.0]])  # in both clouds
    moving = np.array([[0.07, 0.0, 0.0]])  # absent from the goal: on the part that must move
    cloud = np.concatenate([static, moving])
    goal = np.concatenate([static, moving + [0.0, 0.0, 0.3]])
    np.testing.assert_allclose(suction_point(cloud, keypoint, moving_points(cloud, goal)), moving[0])
    np.testing.assert_allclose(suction_point(cloud, keypoint), static[0])
    far = np.concatenate([static, moving + [0.3, 0.0, 0.0]])  # out of reach: still the part that must move
    np.testing.assert_allclose(suction_point(far, keypoint, moving_points(far, goal)), far[2])
    np.testing.assert_allclose(
        suction_point(cloud, keypoint, moving_points(cloud, cloud)), static[0]
    )  # nothing differs


def _plate(n, size, z):
    """n points on a horizontal square of side ``size`` at height ``z``."""
    xy = RNG.uniform(-size / 2, size / 2, (n, 2))
    return np.column_stack([xy, np.full(n, z)])


def test_the_part_that_must_move_is_the_largest_differing_region_not_what_it_uncovers():
    pot_bottom = _plate(400, 0.3, 0.0)  # hidden under the lowered lid in the goal, seen below the raised lid now
    rim = _plate(600, 0.5, 0.1)
    rim = rim[np.abs(rim[:, :2]).max(axis=1) > 0.2]
    lid_up, lid_down = _plate(1500, 0.4, 0.3), _plate(1500, 0.4, 0.1)
    cloud = np.concatenate([rim, pot_bottom[:60], lid_up])  # a little of the bottom shows under the raised lid
    goal = np.concatenate([rim, lid_down])
    moving = moving_points(cloud, goal)
    assert moving[len(rim) + 60 :].all() and not moving[: len(rim) + 60].any()
    keypoint = pot_bottom[0]  # the detector's keypoint on the uncovered bottom
    held = suction_point(cloud, keypoint, moving)
    assert held[2] == pytest.approx(0.3)  # on the lid, not on the bottom next to the keypoint
    assert suction_point(cloud, keypoint)[2] == pytest.approx(0.0)
    np.testing.assert_allclose(
        region_shift(cloud[moving], goal[moving_points(goal, cloud)]), [0.0, 0.0, -0.2], atol=0.02
    )


def test_a_translating_drag_is_bounded_by_the_moving_region_shift():
    lid_up, lid_down = _plate(1500, 0.4, 0.3), _plate(1500, 0.4, 0.1)
    cloud, goal = lid_up, lid_down
    keypoints = lid_up[:6]
    too_far = (keypoints, keypoints + [0.0, 0.0, -0.29])  # the detector overestimates the remaining drop
    obs = {"pointcloud": cloud, "goal_pointcloud": goal}
    alone = Options(**REGIONS_OFF)
    policy = KeypointPlusPolicy(ScriptedDetector([too_far]), alone)
    policy.reset(obs, {})
    drag = policy.act(obs)[3:]
    shift = region_shift(cloud[moving_points(cloud, goal)], goal[moving_points(goal, cloud)])
    assert np.linalg.norm(drag) == pytest.approx(np.linalg.norm(shift))
    assert np.linalg.norm(drag) == pytest.approx(0.2, abs=0.02)
    free = KeypointPlusPolicy(ScriptedDetector([too_far]), Options(shift_bound=False, **REGIONS_OFF))
    free.reset(obs, {})
    np.testing.assert_allclose(free.act(obs)[3:], [0.0, 0.0, -0.29], atol=1e-6)
    turning = KeypointPlusPolicy(ScriptedDetector([(DOOR, _rotated(DOOR, -0.6))]), alone)  # a turn: not bounded
    door_obs = {"pointcloud": cloud + [0.0, 0.0, 0.3], "goal_pointcloud": goal}
    turning.reset(door_obs, {})
    unbounded = KeypointPlusPolicy(
        ScriptedDetector([(DOOR, _rotated(DOOR, -0.6))]), Options(shift_bound=False, **REGIONS_OFF)
    )
    unbounded.reset(door_obs, {})
    np.testing.assert_allclose(turning.act(door_obs)[3:], unbounded.act(door_obs)[3:])


def test_ablation_entries_switch_one_element_off():
    assert {f"keypoint+-no-{name}" for name in Options.default_on()} <= set(POLICIES)
    assert {f"keypoint+-with-{name}" for name in set(Options.names()) - set(Options.default_on())} <= set(POLICIES)
    assert "overshoot" not in Options.default_on() and "keypoint+-no-overshoot" not in POLICIES
    assert Options.without("mask") == Options(mask=False)
    assert Options.with_("overshoot") == Options(overshoot=True)
    with pytest.raises(ValueError, match="valid"):
        Options.without("wings")
    only = Options.only("orient")  # the paper's policy with one element: keypoint-orient
    assert only.orient and not any(getattr(only, n) for n in Options.names() if n != "orient")
    assert "keypoint-orient" in POLICIES
    with pytest.raises(ValueError, match="valid"):
        Options.only("wings")


def test_difference_regions_orient_the_drag():
    part = RNG.uniform(-0.05, 0.05, (300, 3))
    background = RNG.uniform(-0.6, 0.6, (500, 3)) + [0.0, 0.0, 1.0]
    move = np.array([0.0, 0.12, 0.0])
    cloud, goal = np.concatenate([part, background]), np.concatenate([part + move, background])
    keypoints = part[:6]
    wrong = (keypoints, keypoints - [0.0, 0.12, 0.0])  # the detector's flow: the wrong way
    obs = {"pointcloud": cloud, "goal_pointcloud": goal}
    policy = KeypointPlusPolicy(ScriptedDetector([wrong]), Options(**REGIONS_OFF))  # (they would orient, bound it)
    policy.reset(obs, {})
    np.testing.assert_allclose(policy.act(obs)[3:], move, atol=1e-6)
    raw = KeypointPlusPolicy(ScriptedDetector([wrong]), Options(orient=False, **REGIONS_OFF))
    raw.reset(obs, {})
    np.testing.assert_allclose(raw.act(obs)[3:], -move, atol=1e-6)
    alone = KeypointPlusPolicy(ScriptedDetector([wrong]), Options.only("orient"))  # keypoint-orient turns it too
    alone.reset(obs, {})
    np.testing.assert_allclose(alone.act(obs)[3:], move, atol=1e-6)


def _front(x):
    """A drawer front (a vertical square in the y-z plane at ``x``) and a static background."""
    yz = np.random.default_rng(5).uniform(-0.15, 0.15, (600, 2))
    background = np.random.default_rng(6).uniform(-0.6, 0.6, (600, 3)) + [0.0, 0.0, 1.5]
    return np.concatenate([np.column_stack([np.full(len(yz), x), yz]), background])


def test_settle_pulls_back_from_a_limit_the_differences_no_longer_show():
    goal, start = _front(0.0), _front(0.2)
    keypoints = start[:6]
    detector = ScriptedDetector([(keypoints, keypoints - [0.3, 0.0, 0.0])])  # overestimates the drag: 0.3 m
    # (each region element bounds the drag at 0.2; at a finer distance, scale's, the 3 cm below would still show)
    policy = KeypointPlusPolicy(detector, Options(shift_bound=False, scale=False, **REGIONS_OFF))
    policy.reset({"pointcloud": start, "goal_pointcloud": goal}, {})
    first = policy.act({"pointcloud": start, "goal_pointcloud": goal})
    np.testing.assert_allclose(first[3:], [-0.3, 0.0, 0.0], atol=1e-6)
    pressed = _front(-0.03)  # a limit stopped the front 3 cm past the goal: closer than the 4 cm masks can tell
    back = policy.act({"pointcloud": pressed, "goal_pointcloud": goal})
    assert policy.decision.settle and not detector.pairs  # no detection: the line search along the last drag
    assert back[0] == pytest.approx(-0.03) and abs(back[1] - first[1]) < 0.03  # holds the front where it went
    travel = 0.2  # from the held point to the goal's front, where the drag got (0.23 of 0.3: cut short)
    np.testing.assert_allclose(back[3:], [SETTLE_FRACTION * travel, 0.0, 0.0], atol=0.01)  # back, a fraction
    beyond = _front(0.005)  # the gap shrank: the same way and length
    again = policy.act({"pointcloud": beyond, "goal_pointcloud": goal})
    np.testing.assert_allclose(again[3:], back[3:], atol=1e-6)
    worse = _front(0.039)  # past the goal, the gap grew: reverse at half the length
    reverse = policy.act({"pointcloud": worse, "goal_pointcloud": goal})
    np.testing.assert_allclose(reverse[3:], -OVERSHOOT_SCALE * back[3:], atol=1e-6)
    plain = KeypointPlusPolicy(
        ScriptedDetector([(keypoints, keypoints - [0.3, 0.0, 0.0]), (pressed[:6], pressed[:6] + [0.3, 0.0, 0.0])]),
        Options(shift_bound=False, settle=False, scale=False, **REGIONS_OFF),
    )
    plain.reset({"pointcloud": start, "goal_pointcloud": goal}, {})
    plain.act({"pointcloud": start, "goal_pointcloud": goal})
    plain.act({"pointcloud": pressed, "goal_pointcloud": goal})
    assert not plain.decision.settle  # without it the detector decides, whatever it says


def _angle_deg(a, b):
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))


def test_the_drag_goes_where_the_regions_motion_takes_the_held_point():
    uz = np.random.default_rng(7).uniform([0.0, 0.0], [0.5, 0.9], (2000, 2))
    door = HINGE + np.column_stack([-uz[:, 0], np.zeros(len(uz)), uz[:, 1]])  # a door on the keypoints' hinge
    floor = np.random.default_rng(8).uniform(-0.6, 0.6, (800, 3)) * [1.0, 1.0, 0.0] + [0.0, 1.5, 0.0]
    cloud, goal = np.concatenate([door, floor]), np.concatenate([_rotated(door, -0.3), floor])
    wrong = (DOOR, DOOR + [0.2, 0.0, 0.1])  # the detector's correspondences: a slide, the wrong way and too far
    obs = {"pointcloud": cloud, "goal_pointcloud": goal}
    policy, flow_only = (
        KeypointPlusPolicy(ScriptedDetector([wrong]), Options(shift_bound=False, land_bound=False, region_drag=r))
        for r in (True, False)
    )  # (shift_bound off: the keypoints' step is their flow's length)
    for p in (policy, flow_only):
        p.reset(obs, {})
    drag, off = policy.act(obs), flow_only.act(obs)
    point = drag[:3].astype(float)
    np.testing.assert_allclose(point, off[:3])  # the keypoints still choose where to hold
    truth = _rotated(point[None], -0.3)[0] - point  # where the held point must go
    assert _angle_deg(drag[3:], truth) < 3.0
    assert _angle_deg(off[3:], truth) > 10.0
    assert np.linalg.norm(drag[3:]) == pytest.approx(np.linalg.norm(truth), rel=0.05)  # the keypoints' is longer
    assert np.linalg.norm(off[3:]) > 1.2 * np.linalg.norm(truth)


def _sash(x0, n=1500):
    """A window sash (a vertical 0.5 × 0.6 m plate in the x-z plane from ``x0``) before a static frame."""
    xz = np.random.default_rng(int(x0 * 1000) + 9).uniform([0.0, 0.0], [0.5, 0.6], (n, 2))
    frame = np.random.default_rng(10).uniform([-0.3, 0.2, -0.3], [1.2, 0.25, 0.9], (1500, 3))
    return np.concatenate([np.column_stack([x0 + xz[:, 0], np.zeros(n), xz[:, 1]]), frame])


def test_a_slide_is_bounded_where_the_part_lands_on_its_goal_pose():
    cloud, goal = _sash(0.0), _sash(0.15)  # slid 15 cm in its own plane: it differs in two strips 0.5 m apart
    keypoints = cloud[:6]
    too_far = (keypoints, keypoints + [0.3, 0.0, 0.0])  # the detector's flow: twice the slide
    obs = {"pointcloud": cloud, "goal_pointcloud": goal}
    bounded, free = (KeypointPlusPolicy(ScriptedDetector([too_far]), Options(land_bound=b)) for b in (True, False))
    for p in (bounded, free):
        p.reset(obs, {})
    drag, unbounded = bounded.act(obs)[3:], free.act(obs)[3:]
    assert 0.15 - LANDING_NEAR <= np.linalg.norm(drag) <= 0.15  # stops where the trailing strip lands
    assert _angle_deg(drag, [1.0, 0.0, 0.0]) < 3.0
    assert np.linalg.norm(unbounded) == pytest.approx(0.3, abs=1e-6)  # the strips' shift, 0.5 m, bounds nothing


def test_landing_counts_both_ways_not_a_part_shifted_onto_a_surface_below_it():
    rng = np.random.default_rng(11)
    seat = np.column_stack([rng.uniform(-0.2, 0.2, (800, 2)), np.zeros(800)])  # static, in both clouds
    lid = np.column_stack([rng.uniform(-0.2, 0.2, (800, 2)), np.full(800, 0.1)])  # lying 10 cm above the seat
    raised = np.column_stack([rng.uniform(-0.2, 0.2, 800), np.full(800, 0.2), rng.uniform(0.1, 0.5, 800)])
    cloud, goal = np.concatenate([seat, lid]), np.concatenate([seat, raised])  # the goal: the lid turned up
    down = np.array([0.0, 0.0, -1.0])
    assert landing(lid, raised, cloud, goal, down, 0.3) is None  # it lands on the seat, the raised lid on nothing
    lowered = np.concatenate([seat, lid - [0.0, 0.0, 0.06]])  # a real slide down by 6 cm
    assert 0.06 - LANDING_NEAR <= landing(lid, lid - [0.0, 0.0, 0.06], cloud, lowered, down, 0.3) <= 0.06


# ------------------------------------------------------------------------------------ small parts (scale)
def _button_plate(z_button: float, seed: int, button: float = 0.05, n: int = 4000):
    """A 0.5 m square plate at z = 0 sampled with ``n`` points and a square button of side ``button`` on it, its top
    at ``z_button`` and its four sides down to the plate, sampled at the plate's density; (points, on-button)."""
    rng = np.random.default_rng(seed)
    plate = np.column_stack([rng.uniform(-0.25, 0.25, (n, 2)), np.zeros(n)])
    plate = plate[np.abs(plate[:, :2]).max(axis=1) > button / 2]
    k = int(n * button**2 / 0.25)
    top = np.column_stack([rng.uniform(-button / 2, button / 2, (k, 2)), np.full(k, z_button)])
    along, height = rng.uniform(-button / 2, button / 2, 4 * k), rng.uniform(0, z_button, 4 * k)
    edge = np.repeat(np.arange(4), k)  # the sides at x = -b/2, x = +b/2, y = -b/2, y = +b/2
    offset = np.where(edge % 2, button / 2, -button / 2)
    side = np.column_stack([np.where(edge < 2, offset, along), np.where(edge < 2, along, offset), height])
    side = side[rng.random(len(side)) < z_button / button]  # as dense as the top
    points = np.concatenate([plate, top, side])
    return points, np.arange(len(points)) >= len(plate)


def test_surface_distance_sees_a_small_press_that_point_distances_do_not():
    from articulated_goal.common.geometry import surface_distance

    a, on = _button_plate(0.03, 0)
    b, _ = _button_plate(0.03, 1)  # the same state, sampled again
    to_plane, to_point = surface_distance(a, b)
    assert np.median(to_point) > 0.003  # the samples lie apart...
    assert np.percentile(to_plane, 95) < 0.004  # ...but on one surface
    pressed, _ = _button_plate(0.015, 2)
    to_plane, to_point = surface_distance(a, pressed)
    top = on & (a[:, 2] > 0.029)
    assert np.median(to_plane[top]) == pytest.approx(0.015, abs=0.003)  # the raised top, 1.5 cm above the pressed
    assert to_point[top].max() < 0.04  # point to point, no 4 cm mask sees it


def test_the_settling_search_measures_the_gap_where_the_part_is():
    from articulated_goal.policies.keypoint_plus import GAP_RISE, PartWindow

    goal, on_goal = _button_plate(0.02, 0)
    near, on_near = _button_plate(0.024, 1)  # a button 4 mm from its goal's height
    window = PartWindow.around(goal[on_goal], near[on_near])
    resampled, _ = _button_plate(0.024, 2)  # the same state, sampled again
    farther, _ = _button_plate(0.03, 3)  # pushed 6 mm farther from its goal
    assert window.gap(resampled, goal) < (1 + GAP_RISE) * window.gap(near, goal)
    assert window.gap(farther, goal) > 1.5 * window.gap(near, goal)  # the part's motion shows in its window...
    assert goal_gap(farther, goal) < (1 + GAP_RISE) * goal_gap(near, goal)  # ...and is lost in the whole plate's
    assert PartWindow(np.array([5.0, 5.0, 5.0]), 0.01).gap(farther, goal) == goal_gap(farther, goal)  # nothing inside


def test_scale_finds_a_pressed_button_and_only_the_button():
    from articulated_goal.policies.keypoint_plus import DISTANCES, Differences, at_scale

    raised, on = _button_plate(0.04, 3)
    pressed, on_goal = _button_plate(0.02, 4)  # pressed 2 cm: nothing differs by the 4 cm of the large parts
    assert not Differences.of(raised, pressed).reliable
    diff = at_scale(raised, pressed, DISTANCES[0])
    assert diff.reliable and diff.distance < DISTANCES[0]
    assert diff.current[~on].sum() == 0 and diff.current[on].sum() > 0  # the raised button's top and no more
    assert diff.goal[~on_goal].sum() <= 0.2 * diff.goal.sum()  # its counterpart in the pressed state
    same, _ = _button_plate(0.04, 5)
    assert not at_scale(raised, same, DISTANCES[0]).reliable  # a second sample of one state: nothing differs
    assert not at_scale(raised, same, DISTANCES[0], floor="small").reliable


def test_an_unknown_floor_is_named():
    from articulated_goal.policies.keypoint_plus import min_region_points

    assert min_region_points(0.01, "small") == 15 and min_region_points(0.01, "faint") == 3
    with pytest.raises(ValueError, match="unknown floor 'tiny'"):
        min_region_points(0.01, "tiny")


def test_the_drag_presses_a_small_button_by_its_travel():
    raised, _ = _button_plate(0.04, 3)
    pressed, _ = _button_plate(0.02, 4)
    detector = ScriptedDetector([(raised[:6], raised[:6] + [0.2, 0.0, 0.0])])  # keypoints off the button
    policy = KeypointPlusPolicy(detector, seed=0)
    obs = {"pointcloud": raised, "goal_pointcloud": pressed}
    policy.reset(obs, {})
    action = policy.act(obs)
    assert np.abs(action[:2]).max() < 0.03  # holds the button (a 5 cm square at the centre)...
    assert action[5] == pytest.approx(-0.02, abs=0.008) and np.linalg.norm(action[3:5]) < 0.01  # ...presses 2 cm
    off = KeypointPlusPolicy(ScriptedDetector([(raised[:6], raised[:6] + [0.2, 0.0, 0.0])]), Options.without("scale"))
    off.reset(obs, {})
    assert np.abs(off.act(obs)[:2]).max() > 0.03  # at 4 cm alone nothing differs: the keypoints decide


def test_at_a_fine_distance_the_settling_search_goes_on_after_a_step_too_small_to_see():
    goal = _front(0.0)
    start = _front(0.025)  # 2.5 cm from its goal along its normal: the 2 cm masks see it, the 4 cm ones do not
    keypoints = start[:6]
    pairs = [(keypoints, keypoints - [0.025, 0.0, 0.0]), (goal[:6], goal[:6] + [0.1, 0.0, 0.0])]
    detector = ScriptedDetector(pairs)
    policy = KeypointPlusPolicy(detector, Options(shift_bound=False, **REGIONS_OFF))
    policy.reset({"pointcloud": start, "goal_pointcloud": goal}, {})
    policy.act({"pointcloud": start, "goal_pointcloud": goal})
    assert policy.episode.distance < 0.04 and len(detector.pairs) == 1  # the fine masks found the front; one detection
    policy.act({"pointcloud": _front(0.006), "goal_pointcloud": goal})  # within a centimetre: nothing differs
    assert policy.decision.settle
    policy.act({"pointcloud": _front(0.004), "goal_pointcloud": goal})  # 2 mm: nothing ``changed`` can see
    assert policy.decision.settle and len(detector.pairs) == 1  # the search goes on; the detector is not asked


def test_a_faint_part_is_held_where_its_region_is_and_dragged_by_the_regions_shift():
    wall = np.random.default_rng(12).uniform([-0.3, 0.0, 0.0], [0.3, 0.0, 0.4], (1500, 3))  # a front face, y = 0
    key = np.random.default_rng(13).uniform([-0.015, 0.0, 0.2], [0.015, 0.0, 0.22], (6, 3))  # 6 points of a key
    raised, pressed = key + [0.0, -0.025, 0.0], key + [0.0, -0.003, 0.0]  # pressed 2.2 cm into the face
    cloud, goal = np.concatenate([wall, raised]), np.concatenate([wall, pressed])
    policy = KeypointPlusPolicy(ScriptedDetector([]))  # a detector asked anything fails the test
    policy.reset({"pointcloud": cloud, "goal_pointcloud": goal}, {})
    action = policy.act({"pointcloud": cloud, "goal_pointcloud": goal})
    assert policy.decision.faint and policy.episode.floor == "faint"
    assert np.min(np.linalg.norm(raised - action[:3], axis=1)) < 1e-6  # a point of the key
    # into the face, about the key's travel (the pressed key lies on the face: its counterpart takes wall points too)
    assert _angle_deg(action[3:], np.array([0.0, 1.0, 0.0])) < 12.0
    assert np.linalg.norm(action[3:]) == pytest.approx(0.022, rel=0.2)
    same = KeypointPlusPolicy(ScriptedDetector([]))  # two samples of one state: no faint part, the detector is asked
    same.reset({"pointcloud": cloud, "goal_pointcloud": cloud}, {})
    with pytest.raises(IndexError):
        same.act({"pointcloud": cloud, "goal_pointcloud": cloud})


def test_a_part_blocked_the_short_way_round_is_turned_the_long_way():
    from articulated_goal.policies.keypoint_plus import OtherWayRound

    centre = np.array([0.1, -0.2, 0.6])

    def at(angle, radius=0.04):  # a point of a cap turning about +z through ``centre``
        return centre + radius * np.array([np.cos(angle), np.sin(angle), 0.0])

    first, now, goal = at(1.66), at(0.0), at(5.19)  # turned to its lower limit, 0; the goal lies at 5.19 rad
    turn = OtherWayRound.of(first, now, goal)
    np.testing.assert_allclose(turn.centre, centre, atol=1e-9)
    held = at(0.0, 0.05)
    end = held + turn.drag(held, now, goal)
    np.testing.assert_allclose(end, at(np.pi / 2, 0.05), atol=1e-9)  # a quarter turn up, away from the limit
    assert turn.turned(now, at(0.5)) and not turn.turned(now, at(0.1))
    assert turn.drag(held, at(2.5), goal) is None  # past the half turn: the short way is the way now
    hinge = np.array([0.5, 0.0, 0.0])  # a door: its region's centroid circles a hinge 0.4 m away
    door = [hinge + 0.4 * np.array([np.cos(a), np.sin(a), 0.0]) for a in (1.0, 0.3, 2.0)]
    assert OtherWayRound.of(*door) is None
    assert OtherWayRound.of(at(0.05), now, goal) is None  # it had not turned before the blocked drag
