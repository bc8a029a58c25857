"""Matching keypoints of two clouds by their descriptors, as the paper matches its baselines (§4.2: FPFH
descriptors, nearest-neighbour search) with the authors' selection (docs/paper_notes.md §4.2: mutual nearest
neighbours first, non-maximum suppression at 0.05 m, at most m kept).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

NMS_RADIUS = 0.05  # metres (tools/eval_repeat.py)


def match_by_descriptor(
    pts_a: np.ndarray, desc_a: np.ndarray, pts_b: np.ndarray, desc_b: np.ndarray, m: int, nms_radius: float = NMS_RADIUS
) -> tuple[np.ndarray, np.ndarray]:
    """Pair each candidate of A with the candidate of B nearest in descriptor space; keep up to ``m`` pairs.

    Pairs are ranked mutual-nearest first, then by descriptor distance; a pair whose A point lies within
    ``nms_radius`` of a kept one is dropped (``nms_radius=0`` keeps every pair).
    """
    if len(pts_a) == 0 or len(pts_b) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    dist = cdist(desc_a, desc_b)
    nn_ab, nn_ba = dist.argmin(axis=1), dist.argmin(axis=0)
    mutual = nn_ba[nn_ab] == np.arange(len(pts_a))
    order = np.lexsort((dist[np.arange(len(pts_a)), nn_ab], ~mutual))
    kept: list[int] = []
    for i in order:
        if len(kept) == m:
            break
        if nms_radius > 0 and kept and np.min(np.linalg.norm(pts_a[kept] - pts_a[i], axis=1)) < nms_radius:
            continue
        kept.append(int(i))
    kept_arr = np.asarray(kept, dtype=int)
    return pts_a[kept_arr], pts_b[nn_ab[kept_arr]]
