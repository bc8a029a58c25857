"""World ↔ normalized object frame, shared by every frame of a sample (docs/paper_notes.md §1.2).

center = middle of the axis-aligned bounding box of *all* the frames given (the authors' training box skipped the third
frame, docs/paper_notes.md §6.2 B1), scale = its longest side, so the object spans [-0.5, 0.5] on its longest axis (no
padding). Keypoints come out of the network in grid units [-1, 1]: world = kp / 2 · scale + center.
"""

from __future__ import annotations

import numpy as np

MIN_SCALE = 1e-6  # metres; a cloud smaller than this has no extent to normalize


def shared_frame(clouds: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """(center (3,), scale) of the joint bounding box of the clouds (each (N, 3)), in float64."""
    stacked = np.concatenate([np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in clouds])
    if not len(stacked) or not np.isfinite(stacked).all():
        raise ValueError("clouds must be non-empty and finite")
    lo, hi = stacked.min(0), stacked.max(0)
    scale = float((hi - lo).max())
    if scale < MIN_SCALE:
        raise ValueError(f"clouds span {scale:.2e} m; need a non-degenerate extent to normalize")
    return (lo + hi) / 2, scale


def to_normalized(points: np.ndarray, center: np.ndarray, scale: float) -> np.ndarray:
    return ((np.asarray(points, dtype=np.float64) - center) / scale).astype(np.float32)


def keypoints_to_world(keypoints: np.ndarray, center: np.ndarray, scale: float) -> np.ndarray:
    """Grid-unit keypoints (..., 3) -> world metres."""
    return np.asarray(keypoints, dtype=np.float64) / 2 * scale + center


def resample_indices(available: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` indices into ``available`` points: without replacement when there are enough, else all of them
    plus random repeats (the authors always drew with replacement, duplicating points needlessly)."""
    if available < 1:
        raise ValueError("cannot resample an empty cloud")
    if available >= count:
        return rng.choice(available, count, replace=False)
    return np.concatenate([rng.permutation(available), rng.choice(available, count - available)])
