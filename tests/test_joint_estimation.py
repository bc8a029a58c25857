"""Joint estimation from keypoints (baselines.joint_estimation), its no-keypoint baseline and its scores."""

import numpy as np
import pytest
from articulated_goal.baselines.joint_estimation import (
    JointEstimate,
    consensus,
    estimate_joint,
    estimate_joint_ransac,
    joint_from_motion,
    rotation_about,
    upright_axis,
)
from articulated_goal.baselines.joint_from_points import (
    SEEN_SLIDE_LANDED,
    SLIDE_LANDED,
    TURN_LANDED,
    differing_points,
    estimate_joint_from_difference,
    estimate_joint_with_difference,
    level_slide,
    slide_share,
    slide_type,
)
from articulated_goal.common.geometry import hidden_from, icp, rotation_matrix, slide_landing
from articulated_goal.eval.benchmark.run_articulation import (
    ESTIMATORS,
    noise_rows,
    source_rows,
    summary_markdown,
    summary_rows,
)
from articulated_goal.eval.metrics.articulation import (
    axis_error_deg,
    axis_position_error,
    joint_errors,
    keypoint_sources,
)

AXIS = np.array([0.0, 0.6, 0.8])
PIVOT = np.array([0.3, -0.2, 0.5])


def _door_keypoints(angle: float, n: int = 10, seed: int = 0, axis: np.ndarray = AXIS) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints on a plate beside the hinge (``axis`` through PIVOT), before and after turning it by ``angle``."""
    rng = np.random.default_rng(seed)
    side = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    kp = PIVOT + np.outer(rng.uniform(0.1, 0.5, n), side) + np.outer(rng.uniform(-0.3, 0.3, n), axis)
    R = rotation_matrix(axis, angle)
    return kp, (kp - PIVOT) @ R.T + PIVOT


def _on_line(point: np.ndarray, axis: np.ndarray, through: np.ndarray) -> float:
    rel = point - through
    return float(np.linalg.norm(rel - (rel @ axis) * axis))


def test_a_known_rotation_gives_its_axis_point_and_angle():
    kp_a, kp_b = _door_keypoints(0.7)
    est = estimate_joint(kp_a, kp_b)
    assert est.joint_type == "revolute"
    assert est.amount == pytest.approx(0.7, abs=1e-9)
    assert abs(est.axis @ AXIS) == pytest.approx(1.0, abs=1e-12)
    rel = est.origin - PIVOT  # on the true hinge line
    assert np.linalg.norm(rel - (rel @ AXIS) * AXIS) < 1e-9
    centre = kp_a.mean(axis=0)  # and the point of it nearest the keypoints
    assert abs((centre - est.origin) @ AXIS) < 1e-9
    assert est.confidence == pytest.approx(1.0)


def test_a_known_slide_gives_its_direction_and_length():
    kp_a, _ = _door_keypoints(0.0)
    slide = np.array([0.12, -0.05, 0.0])
    est = estimate_joint(kp_a, kp_a + slide)
    assert est.joint_type == "prismatic" and est.origin is None
    assert est.amount == pytest.approx(np.linalg.norm(slide), abs=1e-12)
    assert np.allclose(est.axis, slide / np.linalg.norm(slide), atol=1e-12)


def test_type_follows_the_rotation_threshold_and_bad_input_is_refused():
    kp_a, kp_b = _door_keypoints(0.05)  # below the paper's 0.1 rad: the policy would drag straight
    assert estimate_joint(kp_a, kp_b).joint_type == "prismatic"
    assert estimate_joint(kp_a, kp_b, theta_threshold=0.01).joint_type == "revolute"
    with pytest.raises(ValueError, match="at least 3"):
        estimate_joint(kp_a[:2], kp_b[:2])
    with pytest.raises(ValueError, match="NaN"):
        estimate_joint(np.full((4, 3), np.nan), kp_b[:4])
    with pytest.raises(ValueError, match="joint_type"):
        joint_from_motion(np.eye(3), np.zeros(3), np.zeros(3), joint_type="screw")


def test_noisy_or_wrong_keypoints_lower_the_confidence():
    kp_a, kp_b = _door_keypoints(0.7, n=12)
    noisy = kp_b + np.random.default_rng(1).normal(0, 0.02, kp_b.shape)
    swapped = kp_b[np.roll(np.arange(len(kp_b)), 3)]
    c_exact, c_noisy, c_swapped = (estimate_joint(kp_a, b).confidence for b in (kp_b, noisy, swapped))
    assert c_exact > c_noisy > c_swapped


def test_scores_of_an_estimate():
    truth = joint_from_motion(
        rotation_matrix(AXIS, 0.5), PIVOT - rotation_matrix(AXIS, 0.5) @ PIVOT, PIVOT, joint_type="revolute"
    )
    tilted = rotation_matrix([1.0, 0.0, 0.0], np.radians(10)) @ AXIS
    shifted = JointEstimate(
        "revolute", -tilted, PIVOT + 0.03 * np.cross(AXIS, tilted) / np.linalg.norm(np.cross(AXIS, tilted)), 0.45, 0.9
    )
    assert axis_error_deg(shifted, truth) == pytest.approx(10.0, abs=1e-6)  # the sign of an axis does not count
    assert axis_position_error(shifted, truth) == pytest.approx(0.03, abs=1e-3)
    scores = joint_errors(shifted, truth)
    assert scores["type_correct"] and scores["amount_error"] == pytest.approx(0.05)
    slide = JointEstimate("prismatic", AXIS, None, 0.1, 1.0)
    assert joint_errors(slide, truth)["axis_position_error_m"] is None
    assert joint_errors(slide, truth)["amount_error"] is None and not joint_errors(slide, truth)["type_correct"]


def test_the_goal_difference_baseline_recovers_a_slid_part():
    rng = np.random.default_rng(0)
    base = rng.uniform([-0.5, -0.5, 0.0], [0.5, 0.5, 0.02], (3000, 3))  # a static slab
    drawer = rng.uniform([-0.2, -0.1, 0.3], [0.2, 0.1, 0.5], (600, 3))
    slide = np.array([0.0, 0.25, 0.0])
    est = estimate_joint_from_difference(np.vstack([base, drawer]), np.vstack([base, drawer + slide]))
    assert est.joint_type == "prismatic"
    assert np.degrees(np.arccos(abs(est.axis @ [0.0, 1.0, 0.0]))) < 5.0
    assert est.amount == pytest.approx(0.25, abs=0.03)
    nothing = estimate_joint_from_difference(base, base)
    assert nothing.amount == 0.0 and nothing.confidence == 0.0


def _slab_and_door(angle: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A static slab and a door plate on a vertical hinge at x = 0.3, y = 0.2, closed and turned by ``angle``."""
    rng = np.random.default_rng(1)
    base = rng.uniform([-0.5, -0.5, 0.0], [0.5, 0.5, 0.02], (3000, 3))
    door = np.column_stack(
        [rng.uniform(0.3, 0.7, 800), np.full(800, 0.2) + rng.normal(0, 0.002, 800), rng.uniform(0.1, 0.6, 800)]
    )
    hinge = np.array([0.3, 0.2, 0.0])
    turned = (door - hinge) @ rotation_matrix(np.array([0.0, 0.0, 1.0]), angle).T + hinge
    return base, door, turned


def test_the_goal_difference_fit_of_a_given_type_and_its_upright_prior():
    base, door, turned = _slab_and_door(0.6)
    pc_a, pc_b = np.vstack([base, door]), np.vstack([base, turned])
    est = estimate_joint_from_difference(pc_a, pc_b, upright=True)
    assert est.joint_type == "revolute" and abs(est.axis @ [0.0, 0.0, 1.0]) == pytest.approx(1.0)
    assert est.amount == pytest.approx(0.6, abs=0.05)
    assert _on_line(np.array([0.3, 0.2, 0.3]), est.axis, est.origin) < 0.03
    forced = estimate_joint_from_difference(pc_a, pc_b, joint_type="prismatic")
    assert forced.joint_type == "prismatic" and forced.origin is None
    with pytest.raises(ValueError, match="joint_type"):
        estimate_joint_from_difference(pc_a, pc_b, joint_type="screw")


def test_keypoint_type_with_the_motion_of_the_differing_points():
    base, door, turned = _slab_and_door(0.6)
    pc_a, pc_b = np.vstack([base, door]), np.vstack([base, turned])
    picks = np.random.default_rng(2).choice(len(door), 6, replace=False)
    kp_a, kp_b = door[picks], turned[picks]
    noisy_b = kp_b + np.random.default_rng(3).normal(0.0, 0.04, kp_b.shape)  # a detector's error, 4 cm
    est = estimate_joint_with_difference(kp_a, noisy_b, pc_a, pc_b)
    truth = joint_from_motion(
        rotation_matrix(np.array([0.0, 0.0, 1.0]), 0.6),
        np.array([0.3, 0.2, 0.0]) - rotation_matrix(np.array([0.0, 0.0, 1.0]), 0.6) @ np.array([0.3, 0.2, 0.0]),
        door.mean(axis=0),
        joint_type="revolute",
    )
    assert est.joint_type == "revolute" and axis_error_deg(est, truth) < 1.0
    assert axis_error_deg(estimate_joint(kp_a, noisy_b), truth) > 2.0  # the keypoints alone are further off
    # the keypoints say "slide" when they move in parallel: the clouds then give the slide of that type
    slide = np.array([0.0, 0.25, 0.0])
    drawer = np.vstack([base, door + slide])
    est = estimate_joint_with_difference(kp_a, kp_a + slide, pc_a, drawer)
    assert est.joint_type == "prismatic" and abs(est.axis @ [0.0, 1.0, 0.0]) == pytest.approx(1.0)
    assert est.amount == pytest.approx(0.25, abs=0.03)


def test_a_slide_that_lands_the_part_decides_the_type_before_the_keypoints():
    base, door, turned = _slab_and_door(0.6)
    lid = np.random.default_rng(4).uniform([-0.15, -0.15, 0.1], [0.15, 0.15, 0.1], (800, 3))
    lifted = lid + [0.0, 0.0, 0.07]  # a pot lid lifted straight up (KitchenPot: 7 cm)
    pc_a, pc_b = np.vstack([base, lid]), np.vstack([base, lifted])
    share = slide_share(pc_a, pc_b, *differing_points(pc_a, pc_b))
    assert share >= SLIDE_LANDED
    kp_a = lid[:6]
    turning = (kp_a - kp_a.mean(axis=0)) @ rotation_matrix(np.array([0.0, 0.0, 1.0]), 0.8).T + kp_a.mean(axis=0)
    est = estimate_joint_with_difference(kp_a, turning + [0.0, 0.0, 0.07], pc_a, pc_b)  # keypoints spun with it
    assert est.joint_type == "prismatic" and abs(est.axis @ [0.0, 0.0, 1.0]) == pytest.approx(1.0)
    assert est.amount == pytest.approx(0.07, abs=0.01)
    assert estimate_joint_from_difference(pc_a, pc_b, upright=True, landing=True).joint_type == "prismatic"
    door_a, door_b = np.vstack([base, door]), np.vstack([base, turned])
    assert slide_share(door_a, door_b, *differing_points(door_a, door_b)) < TURN_LANDED  # no slide lands a turn
    picks = np.random.default_rng(2).choice(len(door), 6, replace=False)
    parallel = estimate_joint_with_difference(door[picks], door[picks] + [0.0, 0.2, 0.0], door_a, door_b)
    assert parallel.joint_type == "revolute"  # the keypoints say "slide", the clouds say no slide carries it


def test_summary_pools_the_split_and_counts_missing_keypoints_as_wrong():
    good = {
        "type": "revolute",
        "type_correct": True,
        "axis_error_deg": 4.0,
        "axis_position_error_m": 0.02,
        "amount_error": 0.01,
        "confidence": 1.0,
    }
    keypoints = [e for e in ESTIMATORS if e != "goal_difference"]
    records = [
        {"category": "Door", **dict.fromkeys(ESTIMATORS, good)},
        {"category": "Door", **dict.fromkeys(keypoints), "goal_difference": good},
        {"category": "Safe", **dict.fromkeys(ESTIMATORS, good)},
    ]
    rows = summary_rows(records, ["Door", "Safe", "Oven"])
    assert [r["category"] for r in rows] == ["Door", "Safe", "All pairs"]
    assert rows[0]["keypoints_type_acc"] == 0.5 and rows[0]["keypoints_axis_deg"] == 47.0
    assert rows[2]["pairs"] == 3 and rows[2]["goal_difference_type_acc"] == 1.0
    assert rows[2]["keypoints_position_cm"] == pytest.approx(2.0)


VERTICAL = np.array([0.0, 0.0, 1.0])
LEVEL = np.array([np.cos(0.4), np.sin(0.4), 0.0])  # a horizontal hinge of a yawed object


@pytest.mark.parametrize("axis", [VERTICAL, LEVEL])
def test_the_upright_prior_is_exact_on_an_upright_hinge_and_slide(axis):
    kp_a, kp_b = _door_keypoints(0.6, axis=axis)
    for est in (estimate_joint(kp_a, kp_b, upright=True), estimate_joint_ransac(kp_a, kp_b, upright=True)):
        assert est.joint_type == "revolute" and est.amount == pytest.approx(0.6, abs=1e-9)
        assert abs(est.axis @ axis) == pytest.approx(1.0, abs=1e-12)
        assert _on_line(est.origin, axis, PIVOT) < 1e-9
    slide = 0.2 * np.cross(axis, [0.0, 0.0, 1.0] if axis[2] < 0.5 else [1.0, 0.0, 0.0])
    est = estimate_joint(kp_a, kp_a + slide, upright=True)
    assert est.joint_type == "prismatic" and est.origin is None
    assert est.amount == pytest.approx(0.2, abs=1e-12)
    assert np.allclose(est.axis, slide / 0.2, atol=1e-12)


def test_the_upright_prior_snaps_a_noisy_axis():
    assert np.allclose(upright_axis(rotation_matrix([1.0, 0.0, 0.0], np.radians(30)) @ -VERTICAL), -VERTICAL)
    tilted = rotation_matrix(np.cross(LEVEL, VERTICAL), np.radians(30)) @ LEVEL  # 30° above the horizontal
    assert np.allclose(upright_axis(tilted), LEVEL)
    kp_a, kp_b = _door_keypoints(0.8, n=12, axis=VERTICAL)
    noisy = kp_b + np.random.default_rng(2).normal(0, 0.01, kp_b.shape)
    plain, snapped = estimate_joint(kp_a, noisy), estimate_joint(kp_a, noisy, upright=True)
    assert np.degrees(np.arccos(abs(plain.axis @ VERTICAL))) > 0.1
    assert abs(snapped.axis @ VERTICAL) == 1.0
    assert _on_line(snapped.origin, VERTICAL, PIVOT) < _on_line(plain.origin, VERTICAL, PIVOT) + 0.01


def test_rotation_about_a_given_axis_is_signed_and_exact():
    kp_a, kp_b = _door_keypoints(-0.5, axis=LEVEL)
    angle, origin = rotation_about(kp_a, kp_b, LEVEL)
    assert angle == pytest.approx(-0.5, abs=1e-12) and _on_line(origin, LEVEL, PIVOT) < 1e-9
    assert rotation_about(kp_a, kp_a, LEVEL) == (0.0, pytest.approx(kp_a.mean(axis=0)))


def test_the_consensus_leaves_out_base_keypoints_and_wrong_correspondences():
    kp_a, kp_b = _door_keypoints(0.7, n=8)
    base = np.array([[1.0, 1.0, 0.0], [1.2, 0.8, 0.1]])  # on the static base: they do not move
    kp_a, kp_b = np.vstack([kp_a, base]), np.vstack([kp_b, base])
    kp_b[[0, 1]] = kp_b[[1, 0]]  # one swapped pair of correspondences
    keep = consensus(kp_a, kp_b)
    assert keep.tolist() == [False, False] + [True] * 6 + [False, False]
    plain, robust = estimate_joint(kp_a, kp_b), estimate_joint_ransac(kp_a, kp_b)
    assert np.degrees(np.arccos(abs(plain.axis @ AXIS))) > 5.0
    assert robust.joint_type == "revolute" and robust.amount == pytest.approx(0.7, abs=1e-9)
    assert abs(robust.axis @ AXIS) == pytest.approx(1.0, abs=1e-12) and _on_line(robust.origin, AXIS, PIVOT) < 1e-9
    assert robust.confidence == pytest.approx(0.6)  # an exact fit of 6 of the 10 keypoints
    many_a, many_b = _door_keypoints(0.3, n=20)  # C(20, 3) subsets: a seeded sample of them
    assert consensus(many_a, many_b, max_subsets=30, seed=1).all()


def test_keypoint_sources_count_following_still_and_wrong_keypoints():
    kp_a, kp_b = _door_keypoints(0.7, n=6)
    R = rotation_matrix(AXIS, 0.7)
    pose = np.eye(4)
    moved = np.eye(4)
    moved[:3, :3], moved[:3, 3] = R, PIVOT - R @ PIVOT
    base = np.array([[1.0, 1.0, 0.0]])
    seq = {
        "moving_link_pose": np.stack([pose, moved]),
        "points": [np.vstack([kp_a, base])],
        "link_index": [np.array([3] * 6 + [0])],
        "moving_link": 3,
    }
    wrong_b = kp_b.copy()
    wrong_b[0] += 0.2
    src = keypoint_sources(seq, 0, 1, np.vstack([kp_a, base]), np.vstack([wrong_b, base]))
    assert (src["on_part"], src["following"], src["still"], src["wrong"]) == (6, 5, 1, 1)
    assert src["correspondence_error_m"] == pytest.approx(0.0)


def test_summary_tables_of_the_estimators_and_error_sources():
    good = {
        "type": "revolute",
        "type_correct": True,
        "axis_error_deg": 4.0,
        "axis_position_error_m": 0.02,
        "amount_error": 0.01,
        "confidence": 1.0,
    }
    sources = {
        "on_part": 5,
        "following": 3,
        "still": 1,
        "wrong": 2,
        "correspondence_error_m": 0.05,
        "true_displacement_m": 0.2,
    }
    noisy = dict(sources, correspondence_error_m=0.3)
    records = [
        {"category": "Door", "true_amount": 0.5, "sources": sources, **dict.fromkeys(ESTIMATORS, good)},
        {
            "category": "Door",
            "true_amount": 0.7,
            "sources": noisy,
            **{e: dict(good, axis_error_deg=40.0, type_correct=False) for e in ESTIMATORS},
        },
    ]
    rows, src, noise = summary_rows(records, ["Door"]), source_rows(records, ["Door"]), noise_rows(records)
    assert src[-1]["following"] == 3.0 and src[-1]["correspondence_error_m"] == pytest.approx(17.5)
    assert [r["pairs"] for r in noise] == [1, 0, 1]
    assert noise[0]["keypoints_upright_axis_deg"] == 4.0 and noise[2]["keypoints_type_acc"] == 0.0
    text = summary_markdown(rows, "t", src, noise)
    assert "upright prior" in text and "| ≥ 1 | 1 |" in text


def test_a_cloud_hides_what_lies_behind_it_from_every_eye():
    rng = np.random.default_rng(5)
    wall = np.column_stack([rng.uniform(-0.3, 0.3, 3000), np.zeros(3000), rng.uniform(0.2, 0.8, 3000)])
    eye = np.array([[0.0, -2.0, 0.5]])
    behind, before, aside = [0.0, 0.3, 0.5], [0.0, -0.3, 0.5], [1.5, 0.3, 0.5]
    assert hidden_from(np.array([behind, before, aside]), wall, eye).tolist() == [True, False, False]
    # a second eye that sees past the wall: hidden from one eye is not hidden
    assert not hidden_from(np.array([behind]), wall, np.vstack([eye, [[3.0, 2.0, 0.5]]]))[0]


def test_trimmed_icp_is_not_pulled_by_points_without_a_counterpart():
    rng = np.random.default_rng(6)
    part = rng.uniform([-0.2, -0.02, 0.0], [0.2, 0.02, 0.3], (600, 3))
    stray = rng.uniform([-0.2, 0.3, 0.0], [0.2, 0.5, 0.3], (400, 3))  # seen in one cloud only
    slide = np.array([0.0, -0.12, 0.0])
    src, dst = np.vstack([part, stray]), part + slide
    start = (np.eye(3), slide + [0.0, 0.01, 0.0])
    t_trimmed = icp(src, dst, rigid=False, start=start, trim=0.03)[1]
    t_plain = icp(src, dst, rigid=False, start=start)[1]
    assert np.linalg.norm(t_trimmed - slide) < 0.005 < np.linalg.norm(t_plain - slide)


def test_a_hidden_point_counts_in_a_landing_only_where_it_lands():
    rng = np.random.default_rng(7)
    front = rng.uniform([-0.2, 0.0, 0.3], [0.2, 0.005, 0.5], (400, 3))
    sides = rng.uniform([-0.2, 0.03, 0.3], [0.2, 0.3, 0.31], (400, 3))  # seen when out, inside the body when in
    out = np.array([0.0, -0.2, 0.0])
    current, goal = front, np.vstack([front + out, sides + out])
    direction = out / np.linalg.norm(out)
    share = slide_landing(current, goal, current, goal, direction, 0.3)[1].max()
    seen = slide_landing(
        current, goal, current, goal, direction, 0.3, (np.zeros(len(current), bool), np.arange(len(goal)) >= len(front))
    )[1].max()
    assert share == pytest.approx(0.5, abs=0.02) and seen == pytest.approx(1.0)


def _rendered_pair(instance: str, k: int, a: int, b: int) -> tuple[str, np.ndarray, np.ndarray]:
    """Frames ``a`` and ``b`` of sequence ``k`` of a bundled StorageFurniture train instance, rendered as
    ``articulated-goal-make-dataset --split train`` renders it: (joint type, cloud a, cloud b)."""
    from articulated_goal.transporter import make_dataset

    task = next(
        t
        for t in make_dataset.make_tasks("train", ["StorageFurniture"], k + 1)
        if t.instance.instance == instance and t.k == k
    )
    worker = make_dataset.SequenceWorker(
        "train", 0, make_dataset.DEFAULT_FRAMES, make_dataset.DEFAULT_POINTS, make_dataset.DEFAULT_CAMERA_RESOLUTION
    )
    worker.setup()
    seq = worker(task)[1]
    return seq["joint_type"], seq["points"][a], seq["points"][b]


def test_a_rendered_drawer_slides_level_where_what_its_cameras_saw_lands():
    kind, pc_a, pc_b = _rendered_pair("5", 3, 10, 7)  # a drawer pushed back in by a quarter of its range
    src, dst = differing_points(pc_a, pc_b)
    assert kind == "prismatic"
    assert slide_share(pc_a, pc_b, src, dst) < TURN_LANDED  # counted whole, it lands on no slide along the shift
    share, shift = level_slide(pc_a, pc_b, src, dst)
    assert share >= SEEN_SLIDE_LANDED and shift[2] == 0.0
    assert slide_type(pc_a, pc_b, src, dst) == "prismatic"
    assert estimate_joint_from_difference(pc_a, pc_b, upright=True, landing=True).joint_type == "prismatic"
    kind, door_a, door_b = _rendered_pair("10", 0, 10, 1)  # a door swung most of the way shut
    assert kind == "revolute" and slide_type(door_a, door_b, *differing_points(door_a, door_b)) == "revolute"
