"""Policies by name, for ``eval/run_benchmark.py``: each entry says how to build it and what env it needs."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import gymnasium as gym

from policies.base import Policy


@dataclass(frozen=True)
class PolicyEntry:
    factory: Callable[[gym.Env, str | None, int], Policy]  # (env, checkpoint, seed) -> policy
    env_kwargs: dict = field(default_factory=dict)
    description: str = ""


def _oracle(env, checkpoint, seed):
    from policies.oracle import OraclePolicy
    return OraclePolicy(env)


def _random_action(env, checkpoint, seed):
    from policies.random_action import RandomActionPolicy
    return RandomActionPolicy(seed)


POLICIES: dict[str, PolicyEntry] = {
    "oracle": PolicyEntry(_oracle, {"privileged": True}, "ground-truth articulation (upper bound)"),
    "random-action": PolicyEntry(_random_action, {}, "random point, random direction (floor)"),
}


def make_policy(name: str, env: gym.Env, checkpoint: str | None = None, seed: int = 0) -> Policy:
    return policy_entry(name).factory(env, checkpoint, seed)


def policy_entry(name: str) -> PolicyEntry:
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; valid policies: {', '.join(POLICIES)}")
    return POLICIES[name]
