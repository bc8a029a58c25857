"""In-episode keypoint diagnostics: the ground-truth correspondence on a hand-made articulation (a known rotation
about a known hinge and a known slide give the known displacement of each point), the per-step errors of a known
decision, and that the benchmark's diagnostics only observe (the episodes stay the same, the records repeat)."""

from __future__ import annotations

import json
from dataclasses import replace

import articulated_goal.envs  # noqa: F401  (registers ArticulatedGoal-v0)
import gymnasium as gym
import numpy as np
import pytest
from articulated_goal.common.geometry import rotation_matrix, to_matrix
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec
from articulated_goal.envs.episodes import EpisodeSpec
from articulated_goal.eval.benchmark import run_benchmark
from articulated_goal.eval.metrics.keypoint_diagnostics import GroundTruth, episode_diagnostics, step_diagnostics
from articulated_goal.eval.metrics.summary import read_episodes
from articulated_goal.policies.base import Decision
from scipy.spatial import cKDTree

HINGE = (-0.22, -0.2, 0.32)  # the door's hinge, object frame: a vertical axis at the body's front left edge
DOOR_LIMITS, DRAWER_LIMITS = (0.0, 1.5), (0.0, 0.25)


def _cabinet(root) -> None:
    """A cabinet with a door on a vertical hinge (upper half) and a drawer sliding out of the front (lower half),
    both opening towards -y, the cameras' side."""
    spec = ArticulationSpec("Door")
    spec.add_box("base", (0.5, 0.4, 0.6), (0.0, 0.0, 0.3))
    spec.add_link("door", "base", "revolute", HINGE, axis=(0, 0, -1), limits=DOOR_LIMITS, semantic="door")
    spec.add_box("door", (0.44, 0.02, 0.26), (0.0, -0.21, 0.45))
    spec.add_link(
        "drawer", "base", "prismatic", (0.0, -0.2, 0.15), axis=(0, -1, 0), limits=DRAWER_LIMITS, semantic="drawer"
    )
    spec.add_box("drawer", (0.44, 0.3, 0.2), (0.0, -0.06, 0.15))
    spec.write(root / "Door" / "0", {})


@pytest.fixture(scope="module")
def cabinet_env(tmp_path_factory):
    root = tmp_path_factory.mktemp("assets")
    _cabinet(root)
    env = gym.make(
        "ArticulatedGoal-v0",
        asset_root=str(root),
        split="test_unseen",
        categories=["Door"],
        privileged=True,
        camera_resolution=(320, 240),
        num_points=3000,
    )
    yield env
    env.close()


@pytest.mark.parametrize("joint, start, goal", [(0, 0.2, 1.3), (1, 0.03, 0.22)])
def test_true_goal_positions_follow_the_known_rotation_and_slide(cabinet_env, joint, start, goal):
    qpos_start, qpos_goal = [0.0, 0.0], [0.0, 0.0]
    qpos_start[joint], qpos_goal[joint] = start, goal
    spec = EpisodeSpec(
        "Door", "0", yaw=0.3, target_joint=joint, qpos_start=tuple(qpos_start), qpos_goal=tuple(qpos_goal)
    )
    obs, _ = cabinet_env.reset(seed=0, options={"episode": spec})
    env = cabinet_env.unwrapped
    truth = GroundTruth.of(cabinet_env)
    cloud = obs["pointcloud"].astype(np.float64)
    on = truth.on_part(cloud)
    assert on.sum() > 100 and (~on).sum() > 100
    np.testing.assert_array_equal(on, obs["segmentation"] == env.target_link)
    # the joint's world axis and the object's yaw: a hinge about -z (it opens outwards) at the yawed HINGE, a
    # slide along the yawed -y
    axis, origin = env.joint_axis_world()
    yaw = rotation_matrix(np.array([0.0, 0.0, 1.0]), 0.3)
    if joint == 0:
        np.testing.assert_allclose(axis, [0.0, 0.0, -1.0], atol=1e-6)
        np.testing.assert_allclose(
            np.cross(origin - env.object.links[0].entity_pose.p, axis), np.cross(yaw @ np.array(HINGE), axis), atol=1e-5
        )  # the same vertical line
        expected = (cloud[on] - origin) @ rotation_matrix(axis, goal - start).T + origin
    else:
        np.testing.assert_allclose(axis, yaw @ np.array([0.0, -1.0, 0.0]), atol=1e-6)
        expected = cloud[on] + (goal - start) * axis
    moved = truth.goal_positions(cloud)
    np.testing.assert_allclose(moved[on], expected, atol=1e-5)
    np.testing.assert_array_equal(moved[~on], cloud[~on])  # the base and the other part stay
    np.testing.assert_allclose(truth.displacements(cloud[on][:5]), expected[:5] - cloud[on][:5], atol=1e-5)
    # independently of the joint's description: the moved part lies on the goal cloud's part (within the clouds'
    # sampling, ~1 cm at this resolution), where the opposite motion takes it away
    goal_part = cKDTree(obs["goal_pointcloud"][obs["goal_segmentation"] == env.target_link])
    opposite = 2 * cloud[on] - moved[on]
    assert np.median(goal_part.query(moved[on])[0]) < min(0.02, 0.3 * np.median(goal_part.query(opposite)[0]))


def _truth(on_part=lambda p: p[:, 0] > 0):
    """A hand-made ground truth: points with x > 0 turn by 0.5 rad about the z axis through (0, 0, 0)."""
    return GroundTruth(to_matrix(rotation_matrix(np.array([0.0, 0.0, 1.0]), 0.5), np.zeros(3)), on_part)


def test_step_errors_of_a_known_decision():
    truth = _truth()
    rng = np.random.default_rng(0)
    cloud = rng.uniform(-1, 1, (500, 3))
    kp_cur = cloud[cloud[:, 0] > 0][:6]
    kp_goal = truth.goal_positions(kp_cur)
    exact = Decision(kp_cur[2], kp_goal[2] - kp_cur[2], kp_cur, kp_goal, suction_keypoint=2)
    step = step_diagnostics(truth, exact, cloud)
    assert step["ackd"] == pytest.approx(0, abs=1e-12) and step["add"] == pytest.approx(0, abs=1e-9)
    assert step["chosen"] == 2 and step["chosen_error"] == pytest.approx(0, abs=1e-12)
    assert step["chosen_on_part"] and step["suction_on_part"]
    moved = np.linalg.norm(kp_goal - kp_cur, axis=1) >= 0.03  # exact keypoints follow the part where it moves them
    assert moved.any() and step["following"] == pytest.approx(moved.mean())
    assert step["flow_direction_error_deg"] == pytest.approx(0, abs=1e-5) and step["flow_away"] is False
    assert step["flow_length_ratio"] == pytest.approx(1) and step["drag_length_ratio"] == pytest.approx(1)
    # the chosen keypoint's goal 5 cm off along z, the drag turned 90° about z and twice as long
    wrong_goal = kp_goal.copy()
    wrong_goal[2, 2] += 0.05
    true = kp_goal[2] - kp_cur[2]
    turned = 2 * rotation_matrix(np.array([0.0, 0.0, 1.0]), np.pi / 2) @ true
    step = step_diagnostics(truth, replace(exact, goal_keypoints=wrong_goal, displacement=turned), cloud)
    assert step["chosen_error"] == pytest.approx(0.05) and step["ackd"] == pytest.approx(0.05 / 6)
    assert step["following"] == pytest.approx((moved.sum() - moved[2]) / 6)  # 5 cm off: the chosen one no longer
    assert step["flow_direction_error_deg"] == pytest.approx(np.degrees(np.arctan2(0.05, np.linalg.norm(true))))
    assert step["drag_direction_error_deg"] == pytest.approx(90) and step["drag_length_ratio"] == pytest.approx(2)
    # suction on a point off the part: its true displacement is zero, no direction to compare with
    off = replace(exact, point=cloud[cloud[:, 0] < 0][0])
    step = step_diagnostics(truth, off, cloud)
    assert not step["suction_on_part"] and step["true_displacement"] == [0.0, 0.0, 0.0]
    assert step["flow_direction_error_deg"] is None and step["drag_length_ratio"] is None
    assert step["flow_away"] is None
    reversed_goal = kp_goal.copy()
    reversed_goal[2] = 2 * kp_cur[2] - kp_goal[2]  # the chosen keypoint's flow turned around
    assert step_diagnostics(truth, replace(exact, goal_keypoints=reversed_goal), cloud)["flow_away"] is True
    # a decision without keypoints (keypoint+'s undo step): the drag only; no decision at all: None
    undo = step_diagnostics(truth, Decision(kp_cur[2], -true, undo=True), cloud)
    assert "ackd" not in undo and undo["drag_direction_error_deg"] == pytest.approx(180)
    assert step_diagnostics(truth, Decision(keypoints=kp_cur, goal_keypoints=kp_goal, gave_up=True), cloud) is None
    assert step_diagnostics(truth, None, cloud) is None


def test_episode_summary_means_errors_and_takes_the_median_ratio():
    steps = [
        {"ackd": 0.1, "chosen": 0, "flow_length_ratio": 1.0, "drag_length_ratio": None},
        {"ackd": 0.3, "chosen": 1, "flow_length_ratio": 50.0},  # a ratio to a tiny true displacement
        {"drag_length_ratio": 2.0},
        None,
    ]
    summary = episode_diagnostics(steps)
    assert summary["steps"] == 3 and summary["keypoint_steps"] == 2
    assert summary["ackd"] == pytest.approx(0.2) and summary["add"] is None
    assert summary["flow_length_ratio"] == pytest.approx(25.5) and summary["drag_length_ratio"] == 2.0
    assert episode_diagnostics([None])["ackd"] is None


ARGS = [
    "--split",
    "test_unseen",
    "--categories",
    "Box,Door",
    "--episodes-per-category",
    "1",
    "--camera-resolution",
    "160x120",
]


def _records(out, policy, *extra):
    run_benchmark.main(["--policy", policy, *ARGS, "--out", str(out), *extra])
    return {r["key"]: r for r in read_episodes(out)}


def _episode(r):
    return {k: r[k] for k in ("success", "success_paper", "trajectory", "steps", "spec")}


def test_benchmark_diagnostics_observe_only_and_repeat(tmp_path):
    policy = "oracle-kp@sigma=0.03,swap=0.2"
    plain = _records(tmp_path / "plain", policy)
    measured = _records(tmp_path / "measured", policy, "--keypoint-diagnostics")
    again = _records(tmp_path / "again", policy, "--keypoint-diagnostics")
    assert {k: _episode(r) for k, r in measured.items()} == {k: _episode(r) for k, r in plain.items()}
    assert all("keypoint_diagnostics" not in r for r in plain.values())
    assert json.loads((tmp_path / "measured" / "config.json").read_text())["keypoint_diagnostics"] is True
    for key, r in measured.items():
        steps = [s["keypoint_diagnostics"] for s in r["per_step"]]
        assert len(steps) == r["steps"] and all(s is not None and "ackd" in s for s in steps)
        assert r["keypoint_diagnostics"]["keypoint_steps"] == r["steps"]
        assert r["keypoint_diagnostics"]["ackd"] == pytest.approx(np.mean([s["ackd"] for s in steps]))
        assert r["keypoint_diagnostics"]["ackd"] > 0.02  # noise of σ = 3 cm on every keypoint
        assert [s["keypoint_diagnostics"] for s in again[key]["per_step"]] == [
            s["keypoint_diagnostics"] for s in r["per_step"]
        ]


def test_oracle_keypoints_measure_exact(tmp_path):
    for r in _records(tmp_path / "oracle", "oracle-kp", "--keypoint-diagnostics").values():
        summary = r["keypoint_diagnostics"]
        assert summary["ackd"] == pytest.approx(0, abs=1e-6) and summary["chosen_error"] == pytest.approx(0, abs=1e-6)
        assert summary["flow_direction_error_deg"] == pytest.approx(0, abs=0.01)
        assert summary["flow_length_ratio"] == pytest.approx(1, abs=1e-4) and summary["suction_on_part"] == 1.0


def test_diagnostics_refuse_a_policy_without_a_decision(tmp_path):
    with pytest.raises(ValueError, match="exposes no decision"):
        run_benchmark.run_benchmark(
            "random-action",
            split="test_unseen",
            categories=["Box"],
            episodes_per_category=1,
            camera_resolution=(160, 120),
            out=tmp_path / "r",
            keypoint_diagnostics=True,
        )
