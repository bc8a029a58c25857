"""Policies by name, for ``eval/run_benchmark.py``: each entry says how to build it and what env it needs.

It sits in ``eval``, the top of the import stack, because it names the policies of every package below. A user adds
a policy with :func:`register_policy` (no edit of this module): it is then a ``run_benchmark`` policy like the
built-in ones. Factories are module-level functions or ``functools.partial`` of them, so an entry can be sent to
the worker processes of ``--workers N`` (docs/design.md §3.5).
"""
from __future__ import annotations

import inspect
import pickle
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym

from articulated_goal.baselines.detectors.corrupted import Corruption
from articulated_goal.common.resources import shipped_checkpoint
from articulated_goal.policies.base import Policy
from articulated_goal.policies.keypoint import DEFAULT_GAIN, PAPER_GAIN
from articulated_goal.policies.keypoint_plus import Options

PolicyFactory = Callable[[gym.Env, "str | None", int], Policy]  # (env, checkpoint or None, seed) -> policy

@dataclass(frozen=True)
class PolicyEntry:
    factory: PolicyFactory
    env_kwargs: dict = field(default_factory=dict)  # gym.make arguments the policy needs, e.g. {"obs_mode": "state"}
    description: str = ""
    # Loads the checkpoint the factory would use (None: the default one), so a bad file fails before any env is
    # built; None for a policy that takes no checkpoint.
    load_checkpoint: Callable[[str | None], Any] | None = None
    # Whether factory and load_checkpoint take ``trust=True``: its checkpoints hold pickled objects, which are read
    # only then (``--trust-checkpoint``); without it they load as data alone or are refused.
    pickled_checkpoint: bool = False

    def trusting(self, name: str) -> "PolicyEntry":
        """This entry with its checkpoint loaded by the unpickling loader; ``ValueError`` for a policy without one."""
        if not self.pickled_checkpoint:
            takers = [n for n, e in POLICIES.items() if e.pickled_checkpoint]
            raise ValueError(f"--trust-checkpoint: policy {name!r} reads no pickled checkpoint; policies that do: "
                             f"{', '.join(takers)}")
        return replace(self, factory=partial(self.factory, trust=True),
                       load_checkpoint=partial(self.load_checkpoint, trust=True))

    def check_checkpoint(self, name: str, checkpoint: str | None) -> Any:
        """The checkpoint the policy would use, loaded (None for a policy without one); ``ValueError`` (one line)
        for a checkpoint this policy cannot use, or any for one that takes none."""
        if self.load_checkpoint is None:
            if checkpoint is not None:
                takers = [n for n, e in POLICIES.items() if e.load_checkpoint is not None]
                raise ValueError(f"policy {name!r} takes no checkpoint (--checkpoint {checkpoint}); policies that "
                                 f"do: {', '.join(takers)}")
            return None
        try:
            return self.load_checkpoint(checkpoint)
        except (OSError, RuntimeError, ValueError) as exc:  # CheckpointError is a RuntimeError
            lines = str(exc).strip().splitlines() or [type(exc).__name__]
            raise ValueError(f"policy {name!r}: unusable checkpoint: {lines[0]}") from exc


def _oracle(env, checkpoint, seed):
    from articulated_goal.policies.oracle import OraclePolicy
    return OraclePolicy(env)


def _random_action(env, checkpoint, seed):
    from articulated_goal.policies.random_action import RandomActionPolicy
    return RandomActionPolicy(seed)


def _keypoint_with(detector_name: str, env, checkpoint, seed):
    from articulated_goal.baselines.detectors import make_detector
    from articulated_goal.policies.keypoint import KeypointPolicy
    return KeypointPolicy(make_detector(detector_name, seed=seed))


def _oracle_keypoints(plus: bool, corruption: Corruption | None, env, checkpoint, seed):
    """The keypoint policy (``plus``: ``keypoint+``) on ground-truth keypoints, corrupted by ``corruption``."""
    from articulated_goal.baselines.detectors.oracle import GroundTruthKeypoints
    detector = GroundTruthKeypoints(env, seed=seed)
    if corruption is not None:
        from articulated_goal.baselines.detectors.corrupted import CorruptedDetector
        detector = CorruptedDetector(detector, corruption, seed)
    if plus:
        from articulated_goal.policies.keypoint_plus import KeypointPlusPolicy
        return KeypointPlusPolicy(detector, seed=seed)
    from articulated_goal.policies.keypoint import KeypointPolicy
    return KeypointPolicy(detector)


def _load_transporter(checkpoint):
    from articulated_goal.transporter.detector import TransporterDetector
    return TransporterDetector.from_checkpoint(checkpoint)


def _transporter_keypoints(gain: float, env, checkpoint, seed):
    from articulated_goal.policies.keypoint import KeypointPolicy
    return KeypointPolicy(_load_transporter(checkpoint), gain=gain)


def _keypoint_plus(options: Options, env, checkpoint, seed):
    """``keypoint+`` on the Transporter with its elements ``options`` (the ablation's rows switch one off)."""
    from articulated_goal.policies.keypoint_plus import KeypointPlusPolicy
    return KeypointPlusPolicy(_load_transporter(checkpoint), options, seed=seed)


def _learned(kind: str, default: str, env, checkpoint, seed, goal_mask: bool = True, trust: bool = False,
             damping: bool = True):
    """A learned baseline, on ``checkpoint`` or its shipped checkpoint ``default`` (``common.resources``)."""
    path = Path(checkpoint) if checkpoint else shipped_checkpoint(default)
    if kind == "inverse":
        from articulated_goal.baselines.inverse.policy import InversePolicy
        return InversePolicy(path, seed, goal_mask)
    if kind == "where2act":
        from articulated_goal.baselines.where2act.policy import Where2ActPolicy
        return Where2ActPolicy(path, seed, goal_mask)
    if kind == "umpnet":
        from articulated_goal.baselines.umpnet.policy import UMPNetPolicy
        return UMPNetPolicy(path, seed, goal_mask, damping)
    from articulated_goal.baselines.sb3_agent.policy import SB3Policy
    return SB3Policy(env, path, seed=seed, trust=trust)


def _learned_checkpoint(kind: str, default: str, checkpoint, trust: bool = False):
    """Loads the checkpoint of a learned baseline (what its factory's policy class loads; an SB3 one must be of the
    observations its ``kind``, ``sb3`` or ``sb3-state``, sees)."""
    path = Path(checkpoint) if checkpoint else shipped_checkpoint(default)
    if kind == "inverse":
        from articulated_goal.baselines.inverse.model import InverseModel
        return InverseModel.load(path)
    if kind == "where2act":
        from articulated_goal.baselines.where2act.model import Where2ActModel
        return Where2ActModel.load(path)
    if kind == "umpnet":
        from articulated_goal.baselines.umpnet.model import UMPNetModel
        return UMPNetModel.load(path)
    from articulated_goal.baselines.sb3_agent.agent import load_agent
    from articulated_goal.envs.articulated_goal_env import observation_space
    return load_agent(path, observation_space(**_sb3_env_kwargs(SB3_OBS_MODES[kind])), trust)


SB3_OBS_MODES = {"sb3": "pointcloud", "sb3-state": "state"}


def _sb3_env_kwargs(obs_mode: str) -> dict:
    from articulated_goal.baselines.sb3_agent.agent import env_kwargs
    return env_kwargs(obs_mode)


POLICIES: dict[str, PolicyEntry] = {
    "keypoint": PolicyEntry(partial(_transporter_keypoints, DEFAULT_GAIN), {},
                            "the paper's policy on 3D Implicit Transporter keypoints", _load_transporter),
    "keypoint-paper-gain": PolicyEntry(partial(_transporter_keypoints, PAPER_GAIN), {},
                                       "the same with the paper's gain λ = 8", _load_transporter),
    "keypoint+": PolicyEntry(partial(_keypoint_plus, Options()), {},
                             "the keypoint policy that does not give up, on the same detector", _load_transporter),
    "keypoint-orient": PolicyEntry(partial(_keypoint_plus, Options.only("orient")), {},
                                   "the paper's policy with keypoint+'s orient alone: a drag that opposes the "
                                   "goal-difference shift is turned around", _load_transporter),
    **{f"keypoint+-no-{name}": PolicyEntry(partial(_keypoint_plus, Options.without(name)), {},
                                           f"keypoint+ without its {name} element", _load_transporter)
       for name in Options.default_on()},
    **{f"keypoint+-with-{name}": PolicyEntry(partial(_keypoint_plus, Options.with_(name)), {},
                                             f"keypoint+ with its {name} element (off by default)", _load_transporter)
       for name in Options.names() if name not in Options.default_on()},
    "oracle": PolicyEntry(_oracle, {"privileged": True}, "ground-truth articulation (upper bound)"),
    "oracle-kp": PolicyEntry(partial(_oracle_keypoints, False, None), {},
                             "the keypoint policy on ground-truth keypoints"),
    "oracle-kp+": PolicyEntry(partial(_oracle_keypoints, True, None), {}, "keypoint+ on ground-truth keypoints"),
    "random-kp": PolicyEntry(partial(_keypoint_with, "random"), {}, "the keypoint policy on random keypoints"),
    "iss-kp": PolicyEntry(partial(_keypoint_with, "iss"), {}, "the keypoint policy on ISS+FPFH keypoints"),
    "inverse": PolicyEntry(partial(_learned, "inverse", "inverse.pt"), {},
                           "Agrawal et al.'s inverse model on (current, goal) clouds",
                           partial(_learned_checkpoint, "inverse", "inverse.pt")),
    "inverse-nomask": PolicyEntry(partial(_learned, "inverse", "inverse.pt", goal_mask=False), {},
                                  "the inverse model without UMPNet's goal-difference mask (ablation)",
                                  partial(_learned_checkpoint, "inverse", "inverse.pt")),
    "where2act": PolicyEntry(partial(_learned, "where2act", "where2act.pt"), {},
                             "Where2Act-style actionability + goal-conditioned critic with CEM",
                             partial(_learned_checkpoint, "where2act", "where2act.pt")),
    "umpnet": PolicyEntry(partial(_learned, "umpnet", "umpnet.pt"), {},
                          "UMPNet-style position affordance + arrow-of-time direction scores with CEM",
                          partial(_learned_checkpoint, "umpnet", "umpnet.pt")),
    "umpnet-undamped": PolicyEntry(partial(_learned, "umpnet", "umpnet.pt", damping=False), {},
                                   "umpnet without its damping of reversed drags (ablation)",
                                   partial(_learned_checkpoint, "umpnet", "umpnet.pt")),
    "sb3": PolicyEntry(partial(_learned, "sb3", "sb3_ppo.zip"), _sb3_env_kwargs("pointcloud"),
                       "stable-baselines3 PPO on point clouds (PointNet extractor)",
                       partial(_learned_checkpoint, "sb3", "sb3_ppo.zip"), pickled_checkpoint=True),
    "sb3-state": PolicyEntry(partial(_learned, "sb3-state", "sb3_ppo_state.zip"), _sb3_env_kwargs("state"),
                             "stable-baselines3 PPO on the privileged state vector (RL upper bound)",
                             partial(_learned_checkpoint, "sb3-state", "sb3_ppo_state.zip"), pickled_checkpoint=True),
    "random-action": PolicyEntry(_random_action, {}, "random point, random direction (floor)"),
}


def register_policy(name: str, factory: PolicyFactory, env_kwargs: dict | None = None, description: str = "",
                    load_checkpoint: Callable[[str | None], Any] | None = None, replace: bool = False) -> PolicyEntry:
    """Add a policy to the benchmark under ``name``: ``factory(env, checkpoint, seed)`` builds a ``Policy``
    (``policies.base``: ``seed``, ``reset``, ``act``) for an env made with ``env_kwargs``. ``checkpoint`` is
    ``run_benchmark``'s (None by default); a policy that takes one gives ``load_checkpoint``, which the benchmark
    calls first so a bad file fails before any env is built. A name already taken is refused unless ``replace``."""
    if not isinstance(name, str) or not name or name != name.strip():
        raise ValueError(f"policy name must be a non-empty string without surrounding spaces, got {name!r}")
    if not callable(factory):
        raise TypeError(f"factory must be callable (env, checkpoint, seed) -> Policy, got {type(factory).__name__}")
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise TypeError(f"env_kwargs must be a dict of gym.make arguments, got {type(env_kwargs).__name__}")
    if name in POLICIES and not replace:
        raise ValueError(f"policy {name!r} is already registered; pass replace=True to redefine it")
    POLICIES[name] = entry = PolicyEntry(factory, dict(env_kwargs or {}), description, load_checkpoint)
    return entry


# Ground-truth keypoint policies that take a corruption suffix: "oracle-kp@sigma=0.02", "oracle-kp+@swap=0.33".
CORRUPTIBLE = ("oracle-kp", "oracle-kp+")
CORRUPTED_NAMES = "oracle-kp@CORRUPTION, oracle-kp+@CORRUPTION (CORRUPTION: sigma=M,swap=F,drop=F)"


# Plugins: a policy of another package, named on the command line as MODULE:FACTORY or installed under this
# entry-point group (``[project.entry-points."articulated_goal.policies"] my-policy = "pkg.mod:factory"``).
PLUGIN_GROUP = "articulated_goal.policies"
PLUGIN_NAMES = f"MODULE:FACTORY, the entry points of group {PLUGIN_GROUP!r}"


def _plugin_entry(name: str, target: object) -> PolicyEntry:
    """A plugin's entry: ``target`` is a ``PolicyEntry`` or a factory ``(env, checkpoint, seed) -> Policy``; a
    factory that cannot be called so is refused here, before any env is built (``ValueError``, one line)."""
    if isinstance(target, PolicyEntry):
        return target
    if not callable(target):
        raise ValueError(f"policy {name!r}: {type(target).__name__} is neither a PolicyEntry nor a factory "
                         f"(env, checkpoint, seed) -> Policy")
    try:
        inspect.signature(target).bind(None, None, 0)
    except TypeError as exc:
        raise ValueError(f"policy {name!r}: the factory {_factory_name(target)}{inspect.signature(target)} cannot "
                         f"be called as factory(env, checkpoint, seed) ({exc})") from None
    except ValueError:  # a builtin without a signature: its first call tells
        pass
    return PolicyEntry(target, {}, f"plugin {name}")


def _factory_name(factory: Callable) -> str:
    """``module.name`` of a factory, for messages (a partial: its function's)."""
    function = getattr(factory, "func", factory)
    return f"{getattr(function, '__module__', '?')}.{getattr(function, '__qualname__', type(function).__name__)}"


def _load_plugin(name: str) -> PolicyEntry | None:
    """``MODULE:FACTORY`` imported, or the installed entry point called ``name``; None if neither applies. Whatever
    goes wrong in the plugin's import (a relative module name, an error its code raises) is a ``ValueError`` naming
    the plugin and the problem, in one line."""
    from importlib import import_module
    from importlib.metadata import entry_points
    module, colon, attribute = name.partition(":")
    if colon:
        if not module or not attribute:
            raise ValueError(f"--policy {name!r}: a plugin is named MODULE:FACTORY, e.g. my_package.policies:make")
        if module.startswith("."):
            raise ValueError(f"--policy {name!r}: {module!r} is a relative module name; name the module from its "
                             f"top-level package (my_package.policies:make)")
        try:
            target = import_module(module)
        except ImportError as exc:
            raise ValueError(f"--policy {name!r}: cannot import {module!r}: {exc}") from exc
        except Exception as exc:  # the plugin's own code failed: one line saying where, not its traceback
            raise ValueError(f"--policy {name!r}: importing {module!r} raised {type(exc).__name__}: "
                             f"{_first_line(exc)}") from exc
        for part in attribute.split("."):
            if not hasattr(target, part):
                raise ValueError(f"--policy {name!r}: module {module!r} has no {attribute!r}")
            target = getattr(target, part)
        return _plugin_entry(name, target)
    found = entry_points(group=PLUGIN_GROUP).select(name=name)
    for point in found:
        try:
            target = point.load()
        except Exception as exc:
            raise ValueError(f"--policy {name!r}: loading entry point {point.value!r} raised "
                             f"{type(exc).__name__}: {_first_line(exc)}") from exc
        return _plugin_entry(name, target)
    return None


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [""])[0]


def policy_entry(name: str) -> PolicyEntry:
    """The entry of ``name``: a registered policy; a ground-truth keypoint policy of ``CORRUPTIBLE`` with a
    corruption suffix ``@sigma=0.02,swap=0.2,drop=0.1`` (``baselines.detectors.corrupted.Corruption.parse``); or a
    plugin, ``MODULE:FACTORY`` or an entry point of ``PLUGIN_GROUP``."""
    if name in POLICIES:
        return POLICIES[name]
    base, at, suffix = name.partition("@")
    if at and base in CORRUPTIBLE:
        corruption = Corruption.parse(suffix)  # ValueError naming the bad item
        return PolicyEntry(partial(_oracle_keypoints, base == "oracle-kp+", corruption), {},
                           f"{POLICIES[base].description}, corrupted ({corruption.label()})")
    plugin = _load_plugin(name)
    if plugin is not None:
        return plugin
    raise ValueError(f"unknown policy {name!r}; valid policies: {', '.join(POLICIES)}, {CORRUPTED_NAMES}, "
                     f"{PLUGIN_NAMES}")


def build_policy(entry: PolicyEntry, env: gym.Env, checkpoint: str | None = None, seed: int = 0) -> Policy:
    """The entry's policy for ``env``; ``ValueError`` (one line, naming the factory) if the factory returns
    something that is not a ``Policy``."""
    policy = entry.factory(env, checkpoint, seed)
    if not isinstance(policy, Policy):
        raise ValueError(f"the policy factory {_factory_name(entry.factory)} ({entry.description or 'no description'}"
                         f") returned a {type(policy).__name__}, which lacks the Policy methods seed(seed), "
                         f"reset(obs, info) and act(obs) (policies/base.py)")
    return policy


def check_picklable(name: str) -> None:
    """Worker processes receive the entry pickled: a lambda or a function defined inside another one cannot be."""
    try:
        pickle.dumps(policy_entry(name))
    except (pickle.PicklingError, AttributeError, TypeError) as exc:
        raise ValueError(f"policy {name!r} cannot be sent to worker processes ({exc}); register a module-level "
                         f"function as its factory, or run with workers=1") from exc
