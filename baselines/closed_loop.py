"""Closed-loop bookkeeping shared by the learned baselines: suction points that moved nothing are not tried again.

UMPNet bans directions that did not move the object until something moves (reference notes §1.10); with a
per-point suction choice the analogue is to ban the neighbourhood of a suction point after a step that changed
nothing near it (the keypoint policy's change test, :func:`policies.keypoint.changed`).
"""
from __future__ import annotations

import numpy as np

from policies.keypoint import changed

BAN_RADIUS = 0.05  # m around a failed suction point


class FailedPoints:
    def __init__(self, radius: float = BAN_RADIUS):
        self.radius = radius
        self.reset()

    def reset(self) -> None:
        self.banned: list[np.ndarray] = []
        self._prev_cloud: np.ndarray | None = None
        self._prev_point: np.ndarray | None = None

    def observe(self, cloud: np.ndarray) -> None:
        """Call with each new observation before choosing: bans the last point if nothing changed around it."""
        if self._prev_cloud is not None:
            if changed(self._prev_cloud, cloud, self._prev_point):
                self.banned.clear()
            else:
                self.banned.append(self._prev_point)

    def allowed(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of ``points`` (n, 3) away from every banned point (all True when that would leave none)."""
        ok = np.ones(len(points), dtype=bool)
        for b in self.banned:
            ok &= np.linalg.norm(points - b, axis=1) > self.radius
        return ok if ok.any() else np.ones(len(points), dtype=bool)

    def chose(self, cloud: np.ndarray, point: np.ndarray) -> None:
        self._prev_cloud, self._prev_point = np.asarray(cloud, np.float64), np.asarray(point, np.float64)
