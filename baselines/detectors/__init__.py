"""Keypoint detectors by name, each a ``policies.base.KeypointDetector`` (docs/design.md §3.5)."""
from __future__ import annotations

from articulated_goal.baselines.detectors.base import DEFAULT_NUM_KEYPOINTS
from articulated_goal.policies.base import KeypointDetector

DETECTORS = ("random", "iss", "oracle", "transporter")


def make_detector(name: str, num_keypoints: int | None = None, seed: int = 0,
                  checkpoint: str | None = None, yaw_views: tuple[float, ...] | None = None) -> KeypointDetector:
    """A detector by name. ``num_keypoints`` defaults to the checkpoint's for the Transporter (a count that
    contradicts it is a ``ValueError`` naming ``--num-keypoints``), to ``DEFAULT_NUM_KEYPOINTS`` for the others.
    ``seed`` seeds the random and oracle draws and the Transporter's input resampling (ISS is deterministic);
    ``checkpoint`` is the learned Transporter's (default: the shipped ``transporter_cpu.pt``,
    ``common.resources``), ``yaw_views`` its test-time views (default: ``transporter.views.DEFAULT_YAW_VIEWS``)."""
    if yaw_views is not None and name != "transporter":
        raise ValueError(f"yaw views are the transporter detector's test-time views; detector {name!r} takes none")
    if name != "transporter" and num_keypoints is None:
        num_keypoints = DEFAULT_NUM_KEYPOINTS
    if name == "random":
        from articulated_goal.baselines.detectors.random_points import RandomDetector
        return RandomDetector(num_keypoints, seed)
    if name == "iss":
        from articulated_goal.baselines.detectors.iss import ISSDetector
        return ISSDetector(num_keypoints)
    if name == "oracle":
        from articulated_goal.baselines.detectors.oracle import OracleDetector
        return OracleDetector(num_keypoints, seed)
    if name == "transporter":
        from articulated_goal.transporter.detector import TransporterDetector
        from articulated_goal.transporter.views import DEFAULT_YAW_VIEWS
        detector = TransporterDetector.from_checkpoint(
            checkpoint, seed=seed, yaw_views=DEFAULT_YAW_VIEWS if yaw_views is None else yaw_views)
        if num_keypoints is not None and detector.num_keypoints != num_keypoints:
            raise ValueError(f"--num-keypoints {num_keypoints} contradicts the checkpoint {detector.path}: "
                             f"{detector.settings.describe()}; leave --num-keypoints out to use its count")
        return detector
    raise ValueError(f"unknown detector {name!r}; valid detectors: {', '.join(DETECTORS)}")


__all__ = ["DETECTORS", "DEFAULT_NUM_KEYPOINTS", "make_detector"]
