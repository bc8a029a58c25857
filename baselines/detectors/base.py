"""What every keypoint detector implements (DESIGN §3.5), and the input checks they share.

``detect(pc_a (N, 3), pc_b (M, 3), mask_a=None, mask_b=None) -> (kp_a (m, 3), kp_b (m, 3))``: world-frame
keypoints of two observations of one object, row i of ``kp_a`` corresponding to row i of ``kp_b``. ``mask_a`` and
``mask_b`` (boolean, one per point) are the ground-truth moving-part masks of the paper's "w/ mask" setting: a
detector that takes them keeps only keypoints on the part. A detector may return fewer than m rows (none found).
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

DEFAULT_NUM_KEYPOINTS = 6  # m = 6 for every method in the paper (§4.3)


class KeypointDetector(Protocol):
    needs_ground_truth: bool  # True: call ``set_pair`` (oracle) before each ``detect``

    def detect(self, pc_a: np.ndarray, pc_b: np.ndarray, mask_a: np.ndarray | None = None,
               mask_b: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]: ...


def check_cloud(pc, name: str) -> np.ndarray:
    a = np.asarray(pc, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) == 0:
        raise ValueError(f"{name} must be a non-empty (N, 3) point cloud, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def check_mask(mask, n: int, name: str) -> np.ndarray | None:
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
