"""Shared fixtures: environments are expensive to build (SAPIEN compiles shaders once per process)."""
import gymnasium as gym
import pytest

import envs  # noqa: F401  (registers ArticulatedGoal-v0)


@pytest.fixture(scope="session")
def door_env():
    env = gym.make("ArticulatedGoal-v0", split="test_unseen", categories=["Door"], privileged=True,
                   camera_resolution=(320, 240))
    yield env
    env.close()


@pytest.fixture(scope="session")
def fridge_env():
    env = gym.make("ArticulatedGoal-v0", split="test_seen", categories=["Refrigerator"], privileged=True,
                   render_mode="rgb_array")
    yield env
    env.close()
