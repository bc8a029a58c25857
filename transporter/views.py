"""Test-time yaw views of a cloud pair: the pair turned about the vertical, and keypoints turned back.

The Transporter was trained under random yaw about world z (``transporter.dataset``), so the keypoints it finds on
a turned pair are those of the pair, turned, up to an error that differs from view to view. Averaging the views'
keypoints row by row keeps what they agree on. Three views 45° apart, chosen on the val and held-out sequences, cut
the pair ACKD by 14–20%, but no policy succeeds more often with them, so the default is the network alone
(docs/results.md, "Test-time yaw views").
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Sequence

import numpy as np
from articulated_goal.common.geometry import rotation_matrix

DEFAULT_YAW_VIEWS = (0.0,)  # degrees: one pass (docs/results.md, "Test-time yaw views")
MAX_YAW_VIEWS = 16
UP = np.array([0.0, 0.0, 1.0])  # world z, the axis the objects stand along (docs/design.md §5.1)


def check_yaw_views(yaw_views: Iterable[float]) -> tuple[float, ...]:
    """The views as a tuple of finite angles in degrees; ``ValueError`` naming the problem otherwise."""
    views = tuple(float(v) for v in yaw_views)
    if not 1 <= len(views) <= MAX_YAW_VIEWS or not np.isfinite(views).all():
        raise ValueError(f"yaw views must be 1 to {MAX_YAW_VIEWS} finite angles in degrees, got {list(views)}")
    return views


def parse_yaw_views(text: str) -> tuple[float, ...]:
    """``--yaw-views`` as argparse reads it: comma-separated degrees (negative ones as ``--yaw-views=-45,0,45``)."""
    try:
        return check_yaw_views(float(v) for v in text.split(",") if v.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: {exc}") from None


def yaw_turn(degrees: float) -> np.ndarray | None:
    """The rotation of a view about the vertical, None for the unturned view (so that it stays bit for bit)."""
    return rotation_matrix(UP, np.deg2rad(degrees)) if degrees else None


def turn(points: np.ndarray, rotation: np.ndarray | None, pivot: np.ndarray) -> np.ndarray:
    """``points`` (N, 3) turned by ``rotation`` about the vertical line through ``pivot``."""
    return points if rotation is None else (points - pivot) @ rotation.T + pivot


def turn_back(points: np.ndarray, rotation: np.ndarray | None, pivot: np.ndarray) -> np.ndarray:
    """The inverse of :func:`turn`."""
    return points if rotation is None else (points - pivot) @ rotation + pivot


def average_views(keypoints: Sequence[np.ndarray]) -> np.ndarray:
    """Row-by-row mean of the views' keypoints (each (m, 3), rows corresponding), float64."""
    return np.mean(np.asarray(keypoints, dtype=np.float64), axis=0)
