"""The input checks the keypoint detectors share, and the paper's keypoint count.

Every detector here implements ``policies.base.KeypointDetector``.
"""

from __future__ import annotations

from typing import overload

import numpy as np

DEFAULT_NUM_KEYPOINTS = 6  # m = 6 for every method in the paper (§4.3)


def check_cloud(pc, name: str) -> np.ndarray:
    a = np.asarray(pc, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) == 0:
        raise ValueError(f"{name} must be a non-empty (N, 3) point cloud, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


@overload
def check_mask(mask: None, n: int, name: str) -> None: ...


@overload
def check_mask(mask: np.ndarray, n: int, name: str) -> np.ndarray: ...


def check_mask(mask: np.ndarray | None, n: int, name: str) -> np.ndarray | None:
    """``mask`` as a boolean array of ``n`` (None stays None); ``ValueError`` naming ``name`` otherwise."""
    if mask is None:
        return None
    m = np.asarray(mask)
    if m.dtype != bool or m.shape != (n,):
        raise ValueError(f"{name} must be a boolean array of shape ({n},), got {m.dtype} {m.shape}")
    return m


def candidates(mask: np.ndarray | None, n: int) -> np.ndarray:
    """Indices of the points a detector may use: all, or those of the mask."""
    return np.arange(n) if mask is None else np.flatnonzero(mask)


def empty() -> tuple[np.ndarray, np.ndarray]:
    return np.zeros((0, 3)), np.zeros((0, 3))
