"""The keypoint policy's geometry on hand-made keypoints (paper §3.2)."""

import numpy as np
import pytest
from articulated_goal.common.geometry import rotation_angle_axis, rotation_matrix
from articulated_goal.policies.keypoint import NO_OP_ACTION, ROTATION_THRESHOLD, KeypointPolicy, drag_direction

HINGE = np.array([0.3, -0.2, 0.0])
# keypoints on a door leaf at different distances from a vertical hinge through HINGE
DOOR = HINGE + np.array(
    [[-0.1, 0, 0.2], [-0.2, 0, 0.5], [-0.35, 0, 0.3], [-0.5, 0, 0.6], [-0.15, 0, 0.8], [-0.45, 0, 0.1]]
)


class FixedDetector:
    def __init__(self, kp_a, kp_b):
        self.kp_a, self.kp_b = np.asarray(kp_a), np.asarray(kp_b)

    def detect(self, pc_a, pc_b):
        return self.kp_a.copy(), self.kp_b.copy()


def _rotated(points, angle):
    return (points - HINGE) @ rotation_matrix([0, 0, 1], angle).T + HINGE


def test_revolute_motion_gives_the_tangent_of_the_rotation():
    goal = _rotated(DOOR, -0.6)
    for i in range(len(DOOR)):
        d = drag_direction(DOOR, goal, i)
        rel = DOOR[i] - DOOR.mean(axis=0)
        expected = rotation_matrix([0, 0, -1], ROTATION_THRESHOLD) @ rel - rel  # about the keypoint centroid
        expected *= np.sign(expected @ (goal[i] - DOOR[i]))  # oriented toward the keypoint's flow
        np.testing.assert_allclose(d, expected / np.linalg.norm(expected), atol=1e-6)
        assert d @ (goal[i] - DOOR[i]) > 0  # points toward the goal
        assert abs(d[2]) < 1e-6  # in the plane of rotation


def test_prismatic_motion_gives_the_flow():
    shift = np.array([0.0, -0.25, 0.0])
    d = drag_direction(DOOR, DOOR + shift, 2)
    np.testing.assert_allclose(d, shift / np.linalg.norm(shift), atol=1e-9)


def test_small_rotation_falls_back_to_the_flow():
    goal = _rotated(DOOR, 0.05)  # below θ_thr
    d = drag_direction(DOOR, goal, 3)
    flow = goal[3] - DOOR[3]
    np.testing.assert_allclose(d, flow / np.linalg.norm(flow), atol=1e-9)


def test_rotation_angle_axis():
    angle, axis = rotation_angle_axis(rotation_matrix([1, 2, 2], 0.7))
    assert angle == pytest.approx(0.7)
    np.testing.assert_allclose(axis, np.array([1, 2, 2]) / 3, atol=1e-9)
    assert rotation_angle_axis(np.eye(3))[0] == 0.0
    assert rotation_angle_axis(rotation_matrix([0, 1, 0], np.pi))[0] == pytest.approx(np.pi)


def _obs(cloud):
    return {"pointcloud": cloud.astype(np.float32), "goal_pointcloud": cloud.astype(np.float32)}


def test_suction_at_the_largest_flow_keypoint_with_gain_and_clip():
    goal = _rotated(DOOR, -0.6)
    rng = np.random.default_rng(0)
    cloud = np.concatenate([DOOR + rng.normal(0, 0.002, DOOR.shape), rng.uniform(-0.6, 0.6, (500, 3))])
    policy = KeypointPolicy(FixedDetector(DOOR, goal), gain=8.0)
    policy.reset(_obs(cloud), {})
    action = policy.act(_obs(cloud))
    s = int(np.argmax(np.linalg.norm(goal - DOOR, axis=1)))
    assert s == 3  # farthest from the hinge
    assert np.linalg.norm(action[:3] - DOOR[s]) < 0.01  # observed point nearest that keypoint
    assert np.linalg.norm(action[3:]) == pytest.approx(0.3, abs=1e-5)  # 8·‖F‖ > 0.3 m: clipped

    small = KeypointPolicy(FixedDetector(DOOR, DOOR + [0, -0.01, 0]), gain=8.0)
    small.reset(_obs(cloud), {})
    assert np.linalg.norm(small.act(_obs(cloud))[3:]) == pytest.approx(0.08, abs=1e-5)


def test_fallback_to_next_keypoints_then_give_up_when_nothing_changes():
    goal = _rotated(DOOR, -0.6)
    order = np.argsort(-np.linalg.norm(goal - DOOR, axis=1), kind="stable")
    rng = np.random.default_rng(1)
    cloud = np.concatenate([DOOR, rng.uniform(-0.6, 0.6, (500, 3))])
    policy = KeypointPolicy(FixedDetector(DOOR, goal))
    policy.reset(_obs(cloud), {})
    for rank in range(len(DOOR)):
        policy.act(_obs(cloud))  # the same cloud every step: nothing moved
        assert policy.decision.suction_keypoint == order[rank]
    assert np.array_equal(policy.act(_obs(cloud)), NO_OP_ACTION)
    assert policy.gave_up
    policy.reset(_obs(cloud), {})
    policy.act(_obs(cloud))
    moved = cloud.copy()
    moved[: len(DOOR)] = _rotated(DOOR, -0.3)
    moved[len(DOOR) :] += [0.0, -0.1, 0.0]  # the scene around the suction point changed
    policy.act(_obs(moved))
    assert policy.decision.suction_keypoint == order[0]  # back to the largest flow
