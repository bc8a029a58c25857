"""Registry entries declared where they are defined: a module names its policies and detectors next to their classes.

A module of the suite (or of any package scanned) assigns a module-level dict ``POLICY_ENTRIES`` of
:class:`PolicyEntry` or ``DETECTOR_ENTRIES`` of :class:`DetectorEntry`, by name, at the start of a line;
:func:`declared_policies` and :func:`declared_detectors` import the modules of the packages they are given that do
and collect their entries, so adding a policy or a detector is one new file (docs/design.md §3.5).
``eval.benchmark.registry`` builds its table from them and ``baselines.detectors.make_detector`` its detectors.
Factories are module-level functions or ``functools.partial`` of them, so an entry can be sent to the worker processes
of ``--workers N``.
"""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
from articulated_goal.policies.base import KeypointDetector, Policy

PolicyFactory = Callable[[gym.Env, "str | None", int], Policy]  # (env, checkpoint or None, seed) -> policy
# (num_keypoints, seed) -> detector; a learned detector's (num_keypoints or None, seed, checkpoint, yaw_views)
DetectorFactory = Callable[..., KeypointDetector]
# The packages whose modules declare the suite's own entries (the registry's and make_detector's default).
SUITE_PACKAGES = ("articulated_goal.policies", "articulated_goal.baselines")


@dataclass(frozen=True)
class PolicyEntry:
    """How to build a benchmark policy and what env it needs."""

    factory: PolicyFactory
    env_kwargs: dict = field(default_factory=dict)  # gym.make arguments the policy needs, e.g. {"obs_mode": "state"}
    description: str = ""
    # Loads the checkpoint the factory would use (None: the default one), so a bad file fails before any env is
    # built; None for a policy that takes no checkpoint.
    load_checkpoint: Callable[[str | None], Any] | None = None
    # Whether factory and load_checkpoint take ``trust=True``: its checkpoints hold pickled objects, which are read
    # only then (``--trust-checkpoint``); without it they load as data alone or are refused.
    pickled_checkpoint: bool = False
    # The entry of "NAME@CORRUPTION" from the text after the "@" (``baselines.detectors.corrupted.Corruption.parse``
    # reads it): a policy on ground-truth keypoints, corrupted; None for a policy without that form.
    corrupted: Callable[[str], PolicyEntry] | None = None
    baseline: bool = False  # a row of the baselines' table (docs/results.md) that `make benchmark-baselines` runs


@dataclass(frozen=True)
class DetectorEntry:
    """How to build a keypoint detector (``baselines.detectors.make_detector``)."""

    factory: DetectorFactory
    # A learned detector: its factory takes the checkpoint and the test-time yaw views too, and num_keypoints None
    # (its checkpoint's count); any other gets the paper's count by default and takes no views.
    learned: bool = False
    # The description of policy "NAME-kp", the paper's keypoint policy on this detector; "" for no such policy.
    keypoint_policy: str = ""


def declared_policies(packages: Iterable[str] = SUITE_PACKAGES) -> dict[str, PolicyEntry]:
    """The policies the modules of ``packages`` declare in ``POLICY_ENTRIES``, in the order of the modules' names."""
    return _declared("POLICY_ENTRIES", PolicyEntry, packages)


def declared_detectors(packages: Iterable[str] = SUITE_PACKAGES) -> dict[str, DetectorEntry]:
    """The detectors the modules of ``packages`` declare in ``DETECTOR_ENTRIES``, in the order of the modules'
    names."""
    return _declared("DETECTOR_ENTRIES", DetectorEntry, packages)


def _declared(attribute: str, kind: type, packages: Iterable[str]) -> dict[str, Any]:
    """The entries of dict ``attribute`` of every module of ``packages`` (dotted names) that assigns it at the start
    of a line. Naming the modules: ``TypeError`` for an entry that is not a ``kind``, ``ValueError`` for a name
    declared twice."""
    found: dict[str, Any] = {}
    where: dict[str, str] = {}
    for module in _declaring(packages, attribute):
        for name, entry in getattr(module, attribute, {}).items():
            if not isinstance(entry, kind):
                raise TypeError(
                    f"{module.__name__}.{attribute}[{name!r}] is a {type(entry).__name__}, not a {kind.__name__}"
                )
            if name in where:
                raise ValueError(f"{attribute}: {name!r} is declared by both {where[name]} and {module.__name__}")
            found[name], where[name] = entry, module.__name__
    return found


def _declaring(packages: Iterable[str], attribute: str):
    """The modules of ``packages`` (the packages too, each before its modules, by name) whose source assigns
    ``attribute`` at the start of a line, imported once each. The source is read first so that scanning imports no
    module that declares nothing (the trainers and their dependencies); a module without a source file is imported."""
    assignment = re.compile(rf"^{attribute}\b[^=\n]*=", re.MULTILINE)
    seen: set[str] = set()
    for name in packages:
        package = importlib.import_module(name)
        names = [name, *(info.name for info in pkgutil.walk_packages(getattr(package, "__path__", []), f"{name}."))]
        for module in names:
            if module in seen:
                continue
            seen.add(module)
            spec = importlib.util.find_spec(module)
            origin = spec.origin if spec is not None else None
            if origin and origin.endswith(".py") and not assignment.search(Path(origin).read_text(encoding="utf-8")):
                continue
            yield importlib.import_module(module)
