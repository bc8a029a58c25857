"""The 3D Implicit Transporter (``transporter.detector``) as a detector of ``make_detector``: the learned one, on a
checkpoint (default: the shipped one) with its test-time views. torch is imported when one is made, not here."""

from __future__ import annotations

from articulated_goal.policies.base import KeypointDetector
from articulated_goal.policies.registration import DetectorEntry


def make_transporter(
    num_keypoints: int | None, seed: int, checkpoint: str | None, yaw_views: tuple[float, ...] | None
) -> KeypointDetector:
    """The Transporter of ``checkpoint``; ``yaw_views`` None: ``transporter.views.DEFAULT_YAW_VIEWS``. A
    ``num_keypoints`` that contradicts the checkpoint's is a ``ValueError`` naming ``--num-keypoints``."""
    from articulated_goal.transporter.detector import TransporterDetector
    from articulated_goal.transporter.views import DEFAULT_YAW_VIEWS

    detector = TransporterDetector.from_checkpoint(
        checkpoint, seed=seed, yaw_views=DEFAULT_YAW_VIEWS if yaw_views is None else yaw_views
    )
    if num_keypoints is not None and detector.num_keypoints != num_keypoints:
        raise ValueError(
            f"--num-keypoints {num_keypoints} contradicts the checkpoint {detector.path}: "
            f"{detector.settings.describe()}; leave --num-keypoints out to use its count"
        )
    return detector


DETECTOR_ENTRIES = {"transporter": DetectorEntry(make_transporter, learned=True)}
