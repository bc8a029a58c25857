"""Training augmentations of a triplet's frames beyond the yaw and jitter of ``transporter.dataset``
(docs/results.md, "Generalization to unseen categories").

Each is a small function of world-frame clouds, so its effect on correspondences is exact and testable: the
linear ones (a rotation with tilt, an anisotropic scale) map every point p of every frame, and the occupancy
queries, to A·p with one A per sample; the others move points along their camera ray (depth-like noise) or take
points away (patch dropout, a dropped view, sparser resampling) and leave the kept points where they were. The
sequence files keep the fused cloud, not each camera's points, so :func:`drop_view` approximates a missing camera by
removing the points that lie nearest to one camera's eye (the side that camera sees best).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np
from articulated_goal.common.geometry import rotation_matrix
from articulated_goal.envs.cameras import CAMERA_EYES

MIN_KEPT = 64  # points a frame keeps whatever the dropouts (the resampling needs a cloud)


@dataclass(frozen=True)
class Augmentation:
    """Which augmentations a training run applies, and how strongly; all off by default (the shipped recipe).

    ``tilt``: rad, a rotation about a random horizontal axis of up to this angle after the yaw; ``scale``: each
    axis scaled by U(1 − scale, 1 + scale); ``dropout``: with this probability per frame, a ball around a random
    point holding up to ``dropout_fraction`` of the points is removed; ``depth_noise``: m, Gaussian noise along the
    ray from the nearest camera (a depth sensor's error is along the ray); ``view_dropout``: probability per sample
    that the points nearest to one camera's eye vanish from every frame; ``sparse``: each frame is first cut to
    U(sparse, 1) of its points, so the resampling to N₁ repeats points as it does for a small or far object.
    """

    tilt: float = 0.0
    scale: float = 0.0
    dropout: float = 0.0
    dropout_fraction: float = 0.2
    depth_noise: float = 0.0
    view_dropout: float = 0.0
    sparse: float = 1.0

    def __post_init__(self) -> None:
        for name in ("tilt", "scale", "dropout", "dropout_fraction", "depth_noise", "view_dropout"):
            if getattr(self, name) < 0:
                raise ValueError(f"augmentation {name} must be non-negative, got {getattr(self, name)}")
        for name in ("dropout", "dropout_fraction", "view_dropout"):
            if getattr(self, name) > 1:
                raise ValueError(
                    f"augmentation {name} is a probability or fraction in [0, 1], got {getattr(self, name)}"
                )
        if not 0 < self.sparse <= 1:
            raise ValueError(f"augmentation sparse must lie in (0, 1], got {self.sparse}")
        if self.scale >= 1:
            raise ValueError(f"augmentation scale must be below 1 (a factor 1 ± scale), got {self.scale}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Augmentation:
        """Inverse of ``to_dict``; ``ValueError`` for unknown keys."""
        names = {f.name for f in fields(cls)}
        if set(d) - names:
            raise ValueError(f"augmentation: unknown keys {sorted(set(d) - names)}")
        return cls(**d)


def rotation(rng: np.random.Generator, yaw_range: float, tilt: float) -> np.ndarray:
    """A yaw U(±yaw_range) about world z, then a tilt U(±tilt) about a random horizontal axis -> (3, 3)."""
    yaw = rotation_matrix(np.array([0.0, 0.0, 1.0]), rng.uniform(-yaw_range, yaw_range))
    if tilt == 0:
        return yaw
    phi = rng.uniform(0.0, 2 * np.pi)
    return rotation_matrix(np.array([np.cos(phi), np.sin(phi), 0.0]), rng.uniform(-tilt, tilt)) @ yaw


def anisotropic_scale(rng: np.random.Generator, scale: float) -> np.ndarray:
    """diag(U(1 − scale, 1 + scale) per axis) -> (3, 3); the identity for ``scale`` 0."""
    return np.diag(rng.uniform(1 - scale, 1 + scale, 3)) if scale else np.eye(3)


def depth_noise(points: np.ndarray, sigma: float, rng: np.random.Generator, eyes: tuple = CAMERA_EYES) -> np.ndarray:
    """``points`` (N, 3) world, each moved by N(0, sigma) along the ray from its nearest camera eye."""
    eye_points = np.asarray(eyes, dtype=np.float64)
    offsets = points[:, None, :] - eye_points[None]
    dist = np.linalg.norm(offsets, axis=2)
    nearest = dist.argmin(1)
    rows = np.arange(len(points))
    ray = offsets[rows, nearest] / dist[rows, nearest][:, None]
    return points + ray * rng.normal(0.0, sigma, (len(points), 1))


def patch_dropout(points: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Indices of the points kept after removing the ``fraction`` of them nearest to a random one (a hole)."""
    drop = min(int(fraction * len(points)), len(points) - MIN_KEPT)
    if drop <= 0:
        return np.arange(len(points))
    centre = points[rng.integers(len(points))]
    order = np.argsort(np.linalg.norm(points - centre, axis=1), kind="stable")
    return np.sort(order[drop:])


def drop_view(points: np.ndarray, camera: int, eyes: tuple = CAMERA_EYES) -> np.ndarray:
    """Indices of the points not nearest to camera ``camera``'s eye (all of them if too few would stay)."""
    eye_points = np.asarray(eyes, dtype=np.float64)
    nearest = np.linalg.norm(points[:, None, :] - eye_points[None], axis=2).argmin(1)
    kept = np.flatnonzero(nearest != camera)
    return kept if len(kept) >= MIN_KEPT else np.arange(len(points))


def sparse_indices(count: int, keep: float, rng: np.random.Generator) -> np.ndarray:
    """A random subset of U(keep, 1) of ``count`` points (at least ``MIN_KEPT``), sorted."""
    n = max(min(MIN_KEPT, count), round(rng.uniform(keep, 1.0) * count))
    return np.sort(rng.choice(count, n, replace=False))


def augment_frames(
    frames: list[np.ndarray], aug: Augmentation, yaw_range: float, rng: np.random.Generator
) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """Augment one sample's world clouds: (the input clouds, the indices of each frame's points they kept, the
    linear map A applied to all). Input cloud k is A·(frames[k][kept[k]] + depth noise along the rays); the
    occupancy targets take A·p of the clean points, so every frame and target share the map."""
    linear = anisotropic_scale(rng, aug.scale) @ rotation(rng, yaw_range, aug.tilt)
    view = int(rng.integers(len(CAMERA_EYES))) if aug.view_dropout and rng.random() < aug.view_dropout else None
    clouds, kept = [], []
    for points in frames:
        idx = np.arange(len(points))
        if view is not None:
            idx = idx[drop_view(points[idx], view)]
        if aug.dropout and rng.random() < aug.dropout:
            idx = idx[patch_dropout(points[idx], aug.dropout_fraction, rng)]
        if aug.sparse < 1:
            idx = idx[sparse_indices(len(idx), aug.sparse, rng)]
        picked = points[idx]
        if aug.depth_noise:
            picked = depth_noise(picked, aug.depth_noise, rng)
        clouds.append(picked @ linear.T)
        kept.append(idx)
    return clouds, kept, linear
