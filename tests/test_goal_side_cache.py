"""The goal side once per episode: the k-d trees of clouds a policy queries again (the goal cloud at every step,
each step's cloud at every mask distance) are kept by content, and the decisions are those of trees built anew."""

from __future__ import annotations

import articulated_goal.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from articulated_goal.common.geometry import TreeCache, kd_tree
from articulated_goal.eval.benchmark.registry import build_policy, policy_entry


def _actions(env, policy, seeds) -> list[np.ndarray]:
    actions = []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        policy.seed(seed)
        policy.reset(obs, info)
        done = False
        while not done:
            actions.append(policy.act(obs))
            obs, _, terminated, truncated, _ = env.step(actions[-1])
            done = terminated or truncated
    return actions


@pytest.mark.parametrize("name", ["keypoint+", "keypoint"])
def test_cached_goal_side_gives_the_same_actions(name, monkeypatch):
    env = gym.make(
        "ArticulatedGoal-v0",
        split="test_unseen",
        categories=["Door", "Box"],
        camera_resolution=(160, 120),
        point_source="mesh",
    )
    policy = build_policy(policy_entry(name), env, None, 0)
    try:
        cached = _actions(env, policy, range(3))
        monkeypatch.setattr(kd_tree, "size", 0)  # every tree built anew, as before the cache
        fresh = _actions(env, policy, range(3))
    finally:
        env.close()
    assert len(cached) == len(fresh) > 3
    assert all(np.array_equal(a, b) for a, b in zip(cached, fresh))


def test_tree_cache_keeps_trees_by_content():
    cache = TreeCache(size=2)
    rng = np.random.default_rng(0)
    a, b, c = (rng.random((100, 3)) for _ in range(3))
    tree = cache(a)
    assert cache(a.copy()) is tree and cache(a.astype(np.float32)) is not tree  # same points, or not
    assert cache(b) is not tree
    cache(c)  # a third cloud pushes out the least recently used, a
    assert cache(a) is not tree
    assert TreeCache(size=0)(a) is not TreeCache(size=0)(a)
