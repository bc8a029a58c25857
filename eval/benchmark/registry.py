"""Policies by name, for ``eval/run_benchmark.py``: each entry says how to build it and what env it needs.

The table is built from what the suite's modules declare next to their classes (``POLICY_ENTRIES``, and the
keypoint policy ``NAME-kp`` on each detector of ``DETECTOR_ENTRIES`` that describes one; ``policies.registration``),
so adding a policy or a detector is one new module and no edit here. It sits in ``eval``, the top of the import
stack, because it gathers the policies of every package below. A user adds a policy with :func:`register_policy`
(no edit of this module): it is then a ``run_benchmark`` policy like the built-in ones. Factories are module-level
functions or ``functools.partial`` of them, so an entry can be sent to the worker processes of ``--workers N``
(docs/design.md §3.5).
"""

from __future__ import annotations

import inspect
import pickle
from collections.abc import Callable, Iterable
from dataclasses import replace
from functools import partial
from typing import Any, cast

import gymnasium as gym
from articulated_goal.baselines.detectors import keypoint_policies
from articulated_goal.policies.base import Policy
from articulated_goal.policies.registration import (
    SUITE_PACKAGES,
    PolicyEntry,
    PolicyFactory,
    declared_detectors,
    declared_policies,
)

# The policies of the README's results table, in its order: what the studies and the speed tools compare by default
RESULTS_TABLE_POLICIES = (
    "oracle",
    "oracle-kp",
    "keypoint+",
    "umpnet",
    "inverse",
    "where2act",
    "keypoint-orient",
    "keypoint",
    "sb3",
    "sb3-state",
    "random-kp",
    "random-action",
)


def discover(packages: Iterable[str] = SUITE_PACKAGES) -> dict[str, PolicyEntry]:
    """The policies the modules of ``packages`` declare, then the keypoint policy on each detector they declare that
    describes one; ``ValueError`` for a name declared twice."""
    packages = tuple(packages)
    policies = declared_policies(packages)
    derived = keypoint_policies(declared_detectors(packages))
    taken = sorted(set(policies) & set(derived))
    if taken:
        raise ValueError(f"policies {taken} are declared in POLICY_ENTRIES and as a detector's keypoint policy")
    return {**policies, **derived}


POLICIES: dict[str, PolicyEntry] = discover()


def baselines() -> list[str]:
    """The policies of the baselines' table (``PolicyEntry.baseline``), which ``make benchmark-baselines`` runs."""
    return [name for name, entry in POLICIES.items() if entry.baseline]


def trusting(entry: PolicyEntry, name: str) -> PolicyEntry:
    """``entry`` (of policy ``name``) with its checkpoint loaded by the unpickling loader; ``ValueError`` for a
    policy without one."""
    load = entry.load_checkpoint
    if not entry.pickled_checkpoint or load is None:
        takers = [n for n, e in POLICIES.items() if e.pickled_checkpoint]
        raise ValueError(
            f"--trust-checkpoint: policy {name!r} reads no pickled checkpoint; policies that do: {', '.join(takers)}"
        )
    factory = cast(Callable[..., Policy], entry.factory)  # pickled_checkpoint: it takes trust=True too
    loader = cast(Callable[..., Any], load)
    return replace(entry, factory=partial(factory, trust=True), load_checkpoint=partial(loader, trust=True))


def check_checkpoint(entry: PolicyEntry, name: str, checkpoint: str | None) -> Any:
    """The checkpoint policy ``name`` (of ``entry``) would use, loaded (None for a policy without one);
    ``ValueError`` (one line) for a checkpoint this policy cannot use, or any for one that takes none."""
    if entry.load_checkpoint is None:
        if checkpoint is not None:
            takers = [n for n, e in POLICIES.items() if e.load_checkpoint is not None]
            raise ValueError(
                f"policy {name!r} takes no checkpoint (--checkpoint {checkpoint}); policies that "
                f"do: {', '.join(takers)}"
            )
        return None
    try:
        return entry.load_checkpoint(checkpoint)
    except (OSError, RuntimeError, ValueError) as exc:  # CheckpointError is a RuntimeError
        raise ValueError(f"policy {name!r}: unusable checkpoint: {_first_line(exc) or type(exc).__name__}") from exc


def register_policy(
    name: str,
    factory: PolicyFactory,
    env_kwargs: dict | None = None,
    description: str = "",
    load_checkpoint: Callable[[str | None], Any] | None = None,
    replace: bool = False,
) -> PolicyEntry:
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
CORRUPTIBLE = tuple(name for name, entry in POLICIES.items() if entry.corrupted is not None)
CORRUPTED_NAMES = f"{', '.join(f'{name}@CORRUPTION' for name in CORRUPTIBLE)} (CORRUPTION: sigma=M,swap=F,drop=F)"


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
        raise ValueError(
            f"policy {name!r}: {type(target).__name__} is neither a PolicyEntry nor a factory "
            f"(env, checkpoint, seed) -> Policy"
        )
    try:
        inspect.signature(target).bind(None, None, 0)
    except TypeError as exc:
        raise ValueError(
            f"policy {name!r}: the factory {_factory_name(target)}{inspect.signature(target)} cannot "
            f"be called as factory(env, checkpoint, seed) ({exc})"
        ) from None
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
            raise ValueError(
                f"--policy {name!r}: {module!r} is a relative module name; name the module from its "
                f"top-level package (my_package.policies:make)"
            )
        try:
            target = import_module(module)
        except ImportError as exc:
            raise ValueError(f"--policy {name!r}: cannot import {module!r}: {exc}") from exc
        except Exception as exc:  # the plugin's own code failed: one line saying where, not its traceback
            raise ValueError(
                f"--policy {name!r}: importing {module!r} raised {type(exc).__name__}: {_first_line(exc)}"
            ) from exc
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
            raise ValueError(
                f"--policy {name!r}: loading entry point {point.value!r} raised "
                f"{type(exc).__name__}: {_first_line(exc)}"
            ) from exc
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
    corrupted = POLICIES[base].corrupted if at and base in POLICIES else None
    if corrupted is not None:
        return corrupted(suffix)  # ValueError naming the bad item
    plugin = _load_plugin(name)
    if plugin is not None:
        return plugin
    raise ValueError(
        f"unknown policy {name!r}; valid policies: {', '.join(POLICIES)}, {CORRUPTED_NAMES}, {PLUGIN_NAMES}"
    )


def build_policy(entry: PolicyEntry, env: gym.Env, checkpoint: str | None = None, seed: int = 0) -> Policy:
    """The entry's policy for ``env``; ``ValueError`` (one line, naming the factory) if the factory returns
    something that is not a ``Policy``."""
    policy = entry.factory(env, checkpoint, seed)
    if not isinstance(policy, Policy):
        raise ValueError(
            f"the policy factory {_factory_name(entry.factory)} ({entry.description or 'no description'}"
            f") returned a {type(policy).__name__}, which lacks the Policy methods seed(seed), "
            f"reset(obs, info) and act(obs) (policies/base.py)"
        )
    return policy


def check_picklable(name: str) -> None:
    """Worker processes receive the entry pickled: a lambda or a function defined inside another one cannot be."""
    try:
        pickle.dumps(policy_entry(name))
    except (pickle.PicklingError, AttributeError, TypeError) as exc:
        raise ValueError(
            f"policy {name!r} cannot be sent to worker processes ({exc}); register a module-level "
            f"function as its factory, or run with workers=1"
        ) from exc
