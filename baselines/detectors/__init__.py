"""Keypoint detectors by name, each a ``policies.base.KeypointDetector`` (docs/design.md §3.5): the ones the modules
of the suite declare in ``DETECTOR_ENTRIES`` (``policies.registration``), each module of this package its own."""

from __future__ import annotations

from collections.abc import Iterable
from functools import partial

from articulated_goal.baselines.detectors.base import DEFAULT_NUM_KEYPOINTS
from articulated_goal.policies.base import KeypointDetector
from articulated_goal.policies.keypoint import KeypointPolicy
from articulated_goal.policies.registration import (
    SUITE_PACKAGES,
    DetectorEntry,
    DetectorFactory,
    PolicyEntry,
    declared_detectors,
)


def detector_names(packages: Iterable[str] = SUITE_PACKAGES) -> list[str]:
    """The names of the detectors the modules of ``packages`` declare, in the order of the modules' names."""
    return list(declared_detectors(packages))


def make_detector(
    name: str,
    num_keypoints: int | None = None,
    seed: int = 0,
    checkpoint: str | None = None,
    yaw_views: tuple[float, ...] | None = None,
) -> KeypointDetector:
    """A detector by name. ``num_keypoints`` defaults to the checkpoint's for a learned detector (the Transporter; a
    count that contradicts it is a ``ValueError`` naming ``--num-keypoints``), to ``DEFAULT_NUM_KEYPOINTS`` for the
    others. ``seed`` seeds the random and oracle draws and the Transporter's input resampling (ISS is
    deterministic); ``checkpoint`` is the learned detector's (default: the shipped ``transporter_cpu.pt``,
    ``common.resources``), ``yaw_views`` its test-time views (default: ``transporter.views.DEFAULT_YAW_VIEWS``)."""
    detectors = declared_detectors()
    if name not in detectors:
        raise ValueError(f"unknown detector {name!r}; valid detectors: {', '.join(detectors)}")
    entry = detectors[name]
    if entry.learned:
        return entry.factory(num_keypoints, seed, checkpoint, yaw_views)
    if yaw_views is not None:
        learned = [n for n, e in detectors.items() if e.learned]
        raise ValueError(
            f"yaw views are the test-time views of a learned detector ({', '.join(learned)}); detector "
            f"{name!r} takes none"
        )
    return entry.factory(DEFAULT_NUM_KEYPOINTS if num_keypoints is None else num_keypoints, seed)


def keypoint_on(make: DetectorFactory, env, checkpoint: str | None, seed: int) -> KeypointPolicy:
    """The paper's keypoint policy on the detector ``make(DEFAULT_NUM_KEYPOINTS, seed)`` (a "NAME-kp" policy)."""
    return KeypointPolicy(make(DEFAULT_NUM_KEYPOINTS, seed))


def keypoint_policies(detectors: dict[str, DetectorEntry]) -> dict[str, PolicyEntry]:
    """Policy "NAME-kp" of every detector of ``detectors`` that describes one (``DetectorEntry.keypoint_policy``)."""
    return {
        f"{name}-kp": PolicyEntry(partial(keypoint_on, entry.factory), {}, entry.keypoint_policy)
        for name, entry in detectors.items()
        if entry.keypoint_policy
    }


__all__ = ["DEFAULT_NUM_KEYPOINTS", "detector_names", "keypoint_on", "keypoint_policies", "make_detector"]
