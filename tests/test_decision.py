"""What a policy decided (``policies.base.Decision``): set by each deciding policy's ``act`` to the action it
returned, None after ``reset``; a Decision that contradicts itself is refused."""

from dataclasses import asdict

import numpy as np
import pytest
from articulated_goal.baselines.inverse import model as inverse
from articulated_goal.baselines.inverse.policy import InversePolicy
from articulated_goal.baselines.umpnet import model as umpnet
from articulated_goal.baselines.umpnet.policy import UMPNetPolicy
from articulated_goal.baselines.where2act import model as where2act
from articulated_goal.baselines.where2act.policy import Where2ActPolicy
from articulated_goal.common.checkpoint import save_model_checkpoint
from articulated_goal.policies.base import DecidingPolicy, Decision
from articulated_goal.policies.keypoint import NO_OP_ACTION, KeypointPolicy
from articulated_goal.policies.keypoint_plus import KeypointPlusPolicy

from tests.test_keypoint_plus import CLOUD
from tests.test_keypoint_policy import DOOR, FixedDetector, _obs, _rotated

GOAL = _rotated(DOOR, -0.6)


def _acted(policy, obs: dict) -> tuple[np.ndarray, Decision]:
    policy.reset(obs, {})
    assert policy.decision is None
    action = policy.act(obs)
    decision = policy.decision
    assert isinstance(decision, Decision) and decision.acts
    np.testing.assert_array_equal(action, np.concatenate([decision.point, decision.displacement]).astype(np.float32))
    policy.reset(obs, {})
    assert policy.decision is None  # a new episode starts with no decision
    return action, decision


@pytest.mark.parametrize("cls", [KeypointPolicy, KeypointPlusPolicy])
def test_a_keypoint_policy_decides_on_the_keypoints_it_used(cls):
    policy = cls(FixedDetector(DOOR, GOAL))
    assert isinstance(policy, DecidingPolicy)
    _, decision = _acted(policy, _obs(CLOUD))
    np.testing.assert_array_equal(decision.keypoints, DOOR)
    np.testing.assert_array_equal(decision.goal_keypoints, GOAL)
    assert decision.suction_keypoint == int(np.argmax(np.linalg.norm(GOAL - DOOR, axis=1)))  # the largest flow
    assert not (decision.gave_up or decision.undo or decision.settle or decision.faint)
    assert decision.retry_round == 0 and decision.scale == 1.0


def test_a_keypoint_policy_that_found_no_keypoints_decides_to_act_on_nothing():
    policy = KeypointPolicy(FixedDetector(np.zeros((0, 3)), np.zeros((0, 3))))
    policy.reset(_obs(CLOUD), {})
    assert np.array_equal(policy.act(_obs(CLOUD)), NO_OP_ACTION)
    assert not policy.decision.acts and len(policy.decision.keypoints) == 0 and not policy.decision.gave_up


def test_a_keypoint_policy_that_gives_up_says_so():
    policy = KeypointPolicy(FixedDetector(DOOR, GOAL))
    policy.reset(_obs(CLOUD), {})
    for _ in range(len(DOOR) + 1):  # the same cloud every step: every keypoint fails, then the policy stops
        policy.act(_obs(CLOUD))
    assert policy.decision.gave_up and not policy.decision.acts


CHECKPOINTS = {
    "umpnet": (umpnet, umpnet.UMPNetModel, umpnet.UMPNetConfig(num_points=128), UMPNetPolicy),
    "inverse": (inverse, inverse.InverseModel, inverse.InverseConfig(num_points=128), InversePolicy),
    "where2act": (where2act, where2act.Where2ActModel, where2act.Where2ActConfig(num_points=128), Where2ActPolicy),
}


@pytest.mark.parametrize("name", sorted(CHECKPOINTS))
def test_a_learned_baseline_decides_on_a_point_of_its_cloud(name, tmp_path):
    module, model_class, cfg, policy_class = CHECKPOINTS[name]
    path = tmp_path / f"{name}.pt"
    save_model_checkpoint(path, module.FORMAT, model_class(cfg), asdict(cfg), {})
    rng = np.random.default_rng(0)
    goal = rng.uniform(-0.5, 0.5, (400, 3))
    obs = {"pointcloud": goal + [0.0, 0.0, 0.1], "goal_pointcloud": goal}
    policy = policy_class(path, seed=0)
    assert isinstance(policy, DecidingPolicy)
    _, decision = _acted(policy, obs)
    assert np.min(np.linalg.norm(obs["pointcloud"] - decision.point, axis=1)) == 0  # a point of the cloud
    assert decision.keypoints is None and decision.suction_keypoint is None
    assert (decision.predicted_score is None) == (name == "inverse")  # the drag searches score their drag
    assert decision.scale == 1.0  # umpnet's damping: no overshoot yet


@pytest.mark.parametrize(
    "fields, message",
    [
        ({"point": np.zeros(3)}, "both a point and a displacement"),
        ({"keypoints": np.zeros((2, 3))}, "both keypoints and goal_keypoints"),
        (
            {"keypoints": np.zeros((2, 3)), "goal_keypoints": np.zeros((2, 3)), "suction_keypoint": 0},
            "suction_keypoint needs",
        ),
    ],
)
def test_a_decision_that_contradicts_itself_is_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        Decision(**fields)
