"""The privileged oracle solves a sample of episodes of both test splits (the tasks are solvable)."""

import gymnasium as gym
import numpy as np
import pytest
from articulated_goal.common.geometry import rotation_matrix
from articulated_goal.policies.oracle import OraclePolicy


@pytest.mark.parametrize(
    "split, category",
    [
        ("test_seen", "Laptop"),
        ("test_seen", "StorageFurniture"),
        ("test_unseen", "Dishwasher"),
        ("test_unseen", "KitchenPot"),
    ],
)
def test_oracle_solves_sample_episodes(split, category):
    env = gym.make(
        "ArticulatedGoal-v0",
        split=split,
        categories=[category],
        privileged=True,
        num_points=2048,
        camera_resolution=(320, 240),
    )
    policy = OraclePolicy(env)
    successes = []
    for spec in env.unwrapped.benchmark_episodes(category, 3):
        obs, info = env.reset(seed=0, options={"episode": spec})
        policy.reset(obs, info)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs))
            done = terminated or truncated
        successes.append(info["success"])
    env.close()
    assert all(successes), successes


def test_oracle_refuses_unprivileged_env():
    env = gym.make(
        "ArticulatedGoal-v0", split="test_unseen", categories=["Box"], num_points=256, camera_resolution=(64, 48)
    )
    with pytest.raises(ValueError, match="privileged"):
        OraclePolicy(env)
    env.close()


def test_rotation_matrix_is_rodrigues():
    r = rotation_matrix(np.array([0.0, 0.0, 2.0]), np.pi / 2)
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)
