"""Policies by name, for ``eval/run_benchmark.py``: each entry says how to build it and what env it needs.

It sits in ``eval``, the top of the import stack, because it names the policies of every package below.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym

from policies.base import Policy
from policies.keypoint import DEFAULT_GAIN, PAPER_GAIN
from policies.keypoint_plus import Options


@dataclass(frozen=True)
class PolicyEntry:
    factory: Callable[[gym.Env, str | None, int], Policy]  # (env, checkpoint, seed) -> policy
    env_kwargs: dict = field(default_factory=dict)
    description: str = ""
    # Loads the checkpoint the factory would use (None: the default one), so a bad file fails before any env is
    # built; None for a policy that takes no checkpoint.
    load_checkpoint: Callable[[str | None], Any] | None = None

    def check_checkpoint(self, name: str, checkpoint: str | None) -> None:
        """Refuse (``ValueError``, one line) a checkpoint this policy cannot use, or any for one that takes none."""
        if self.load_checkpoint is None:
            if checkpoint is not None:
                takers = [n for n, e in POLICIES.items() if e.load_checkpoint is not None]
                raise ValueError(f"policy {name!r} takes no checkpoint (--checkpoint {checkpoint}); policies that "
                                 f"do: {', '.join(takers)}")
            return
        try:
            self.load_checkpoint(checkpoint)
        except (OSError, RuntimeError, ValueError) as exc:  # CheckpointError is a RuntimeError
            lines = str(exc).strip().splitlines() or [type(exc).__name__]
            raise ValueError(f"policy {name!r}: unusable checkpoint: {lines[0]}") from exc


def _oracle(env, checkpoint, seed):
    from policies.oracle import OraclePolicy
    return OraclePolicy(env)


def _random_action(env, checkpoint, seed):
    from policies.random_action import RandomActionPolicy
    return RandomActionPolicy(seed)


def _keypoint_with(detector_name: str):
    def factory(env, checkpoint, seed):
        from baselines.detectors import make_detector
        from policies.keypoint import KeypointPolicy
        return KeypointPolicy(make_detector(detector_name, seed=seed))
    return factory


def _oracle_keypoints(env, checkpoint, seed):
    from baselines.detectors.oracle import GroundTruthKeypoints
    from policies.keypoint import KeypointPolicy
    return KeypointPolicy(GroundTruthKeypoints(env, seed=seed))


def _load_transporter(checkpoint):
    from transporter.detector import TransporterDetector
    return TransporterDetector.from_checkpoint(checkpoint)


def _transporter_keypoints(gain: float):
    def factory(env, checkpoint, seed):
        from policies.keypoint import KeypointPolicy
        return KeypointPolicy(_load_transporter(checkpoint), gain=gain)
    return factory


def _keypoint_plus(without: str | None = None):
    """``keypoint+`` on the Transporter; ``without`` names the element switched off (ablation)."""
    def factory(env, checkpoint, seed):
        from policies.keypoint_plus import KeypointPlusPolicy
        options = Options.without(without) if without else Options()
        return KeypointPlusPolicy(_load_transporter(checkpoint), options, seed=seed)
    return factory


CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"


def _learned(kind: str, default: str, goal_mask: bool = True):
    """A factory for a learned baseline whose shipped checkpoint is ``checkpoints/<default>``."""
    def factory(env, checkpoint, seed):
        path = Path(checkpoint) if checkpoint else CHECKPOINTS / default
        if kind == "inverse":
            from baselines.inverse.policy import InversePolicy
            return InversePolicy(path, seed, goal_mask)
        if kind == "where2act":
            from baselines.where2act.policy import Where2ActPolicy
            return Where2ActPolicy(path, seed, goal_mask)
        from baselines.sb3_agent.policy import SB3Policy
        return SB3Policy(env, path, seed=seed)
    return factory


def _learned_checkpoint(kind: str, default: str):
    """Loads the checkpoint of a learned baseline (what its factory's policy class loads)."""
    def load(checkpoint):
        path = Path(checkpoint) if checkpoint else CHECKPOINTS / default
        if kind == "inverse":
            from baselines.inverse.policy import load_inverse
            return load_inverse(path)
        if kind == "where2act":
            from baselines.where2act.policy import load_where2act
            return load_where2act(path)
        from baselines.sb3_agent.agent import load_agent
        return load_agent(path)
    return load


def _sb3_env_kwargs(obs_mode: str) -> dict:
    from baselines.sb3_agent.agent import env_kwargs
    return env_kwargs(obs_mode)


POLICIES: dict[str, PolicyEntry] = {
    "keypoint": PolicyEntry(_transporter_keypoints(DEFAULT_GAIN), {},
                            "the paper's policy on 3D Implicit Transporter keypoints", _load_transporter),
    "keypoint-paper-gain": PolicyEntry(_transporter_keypoints(PAPER_GAIN), {},
                                       "the same with the paper's gain λ = 8", _load_transporter),
    "keypoint+": PolicyEntry(_keypoint_plus(), {}, "the keypoint policy that does not give up, on the same detector",
                             _load_transporter),
    **{f"keypoint+-no-{name}": PolicyEntry(_keypoint_plus(name), {}, f"keypoint+ without its {name} element",
                                           _load_transporter)
       for name in Options.names()},
    "oracle": PolicyEntry(_oracle, {"privileged": True}, "ground-truth articulation (upper bound)"),
    "oracle-kp": PolicyEntry(_oracle_keypoints, {}, "the keypoint policy on ground-truth keypoints"),
    "random-kp": PolicyEntry(_keypoint_with("random"), {}, "the keypoint policy on random keypoints"),
    "iss-kp": PolicyEntry(_keypoint_with("iss"), {}, "the keypoint policy on ISS+FPFH keypoints"),
    "inverse": PolicyEntry(_learned("inverse", "inverse.pt"), {},
                           "Agrawal et al.'s inverse model on (current, goal) clouds",
                           _learned_checkpoint("inverse", "inverse.pt")),
    "inverse-nomask": PolicyEntry(_learned("inverse", "inverse.pt", goal_mask=False), {},
                                  "the inverse model without UMPNet's goal-difference mask (ablation)",
                                  _learned_checkpoint("inverse", "inverse.pt")),
    "where2act": PolicyEntry(_learned("where2act", "where2act.pt"), {},
                             "Where2Act-style actionability + goal-conditioned critic with CEM",
                             _learned_checkpoint("where2act", "where2act.pt")),
    "sb3": PolicyEntry(_learned("sb3", "sb3_ppo.zip"), _sb3_env_kwargs("pointcloud"),
                       "stable-baselines3 PPO on point clouds (PointNet extractor)",
                       _learned_checkpoint("sb3", "sb3_ppo.zip")),
    "sb3-state": PolicyEntry(_learned("sb3", "sb3_ppo_state.zip"), _sb3_env_kwargs("state"),
                             "stable-baselines3 PPO on the privileged state vector (RL upper bound)",
                             _learned_checkpoint("sb3", "sb3_ppo_state.zip")),
    "random-action": PolicyEntry(_random_action, {}, "random point, random direction (floor)"),
}


def make_policy(name: str, env: gym.Env, checkpoint: str | None = None, seed: int = 0) -> Policy:
    return policy_entry(name).factory(env, checkpoint, seed)


def policy_entry(name: str) -> PolicyEntry:
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; valid policies: {', '.join(POLICIES)}")
    return POLICIES[name]
