"""Training samples: ordered frame triplets of one sequence, augmented, normalized, with occupancy queries.

A sample (docs/paper_notes.md §3.3, with its bugs fixed; B-numbers are §6.2's) is three frames i₁ < i₂ < i₃ of one
sequence whose consecutive joint changes lie in ``gap_range`` (fraction of the joint range; the authors' 5–14 states of
0.03), in time order or reversed with probability ½ (the losses ignore direction; the authors' index wrap-around made
60% of triplets unordered, B3). All frames get one extra yaw about world z and per-point Gaussian jitter (the authors'
jitter was a constant shift, B2), are resampled to N₁ points, and are normalized by their joint bounding box (all three
frames, B1). Occupancy queries of frame 2: points of its clean cloud (label 1) and uniform points of the cube (label 0).
Optional, for training runs: the triplets of benchmark-like motions (:func:`benchmark_triplets`) and the
augmentations of ``transporter.augment`` (tilt, anisotropic scale, dropouts, depth noise, sparser clouds), which map
the inputs and the occupancy targets by the same transform.

Training indices are global sample numbers 0, 1, 2, … (see :class:`SampleStream`): sample k is drawn from a seeded
RNG of (seed, k) from a per-epoch permutation, so a run is reproducible and resumes mid-epoch exactly, whatever the
worker count. Validation indices 0 … size−1 are fixed samples (B4: the authors' val set was re-augmented each time).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import torch
from articulated_goal.envs.episodes import GOAL_LOW_FRACTION, START_DISTANCE_FRACTION
from articulated_goal.transporter.augment import Augmentation, augment_frames
from articulated_goal.transporter.config import DataConfig
from articulated_goal.transporter.normalize import resample_indices, shared_frame, to_normalized
from articulated_goal.transporter.sequences import list_sequences, load_sequence
from torch.utils.data import Dataset, Sampler

TRAIN_STREAM, VAL_STREAM = 0, 1  # RNG stream ids: train and val never share draws


def ordered_triplets(fractions: np.ndarray, gap_range: tuple[float, float]) -> np.ndarray:
    """All (i₁, i₂, i₃), i₁ < i₂ < i₃, whose two joint changes lie in ``gap_range`` -> (K, 3) int."""
    lo, hi = gap_range
    gap = np.abs(fractions[None, :] - fractions[:, None])
    ok = (gap >= lo - 1e-6) & (gap <= hi + 1e-6)  # tolerance: fractions are float32 multiples of the step
    t = len(fractions)
    return np.array(
        [(a, b, c) for a in range(t) for b in range(a + 1, t) for c in range(b + 1, t) if ok[a, b] and ok[b, c]],
        dtype=np.int64,
    ).reshape(-1, 3)


def benchmark_triplets(fractions: np.ndarray) -> np.ndarray:
    """All (i₁, i₂, i₃), i₁ < i₂ < i₃, whose ends are a benchmark episode's goal and start: one end at a goal value
    (lower + 0.1·range or the upper limit, UMPNet's) and the other 0.45–0.9 of the range away (``envs.episodes``),
    the middle frame anywhere between -> (K, 3) int. The policy's (current, goal) pairs span such motions, larger
    than :func:`ordered_triplets`' (docs/results.md, "Generalization to unseen categories")."""
    lo, hi = START_DISTANCE_FRACTION
    goal = (np.abs(fractions - GOAL_LOW_FRACTION) < 1e-4) | (np.abs(fractions - 1.0) < 1e-4)
    t = len(fractions)
    return np.array(
        [
            (a, b, c)
            for a in range(t)
            for c in range(a + 2, t)
            for b in range(a + 1, c)
            if (goal[a] or goal[c]) and lo - 1e-4 <= abs(fractions[c] - fractions[a]) <= hi + 1e-4
        ],
        dtype=np.int64,
    ).reshape(-1, 3)


TRIPLET_RULES = ("gap", "benchmark", "both")


def sequence_triplets(fractions: np.ndarray, cfg: DataConfig, rule: str) -> np.ndarray:
    """The triplets a sequence offers under ``rule``: ``gap`` (:func:`ordered_triplets`, the shipped recipe),
    ``benchmark`` (:func:`benchmark_triplets`) or ``both`` (their union)."""
    if rule not in TRIPLET_RULES:
        raise ValueError(f"unknown triplet rule {rule!r}; valid: {', '.join(TRIPLET_RULES)}")
    parts = ([ordered_triplets(fractions, cfg.gap_range)] if rule != "benchmark" else []) + (
        [benchmark_triplets(fractions)] if rule != "gap" else []
    )
    return np.unique(np.concatenate(parts), axis=0) if len(parts) > 1 else parts[0]


class TripletDataset(Dataset):
    """Triplet samples of the sequences under one or several roots (optionally only those of ``categories``, which
    a root need not all have), in memory; ``aug`` and ``triplet_rule`` as in :func:`make_sample` and
    :func:`sequence_triplets`.

    With several roots (e.g. procedural and real PartNet-Mobility sequences) every stored frame is one middle frame
    per epoch, so each root is drawn in proportion to its frames.
    """

    def __init__(
        self,
        roots: str | Path | Sequence[str | Path],
        cfg: DataConfig,
        seed: int,
        val_size: int | None = None,
        categories: list[str] | tuple[str, ...] | None = None,
        aug: Augmentation | None = None,
        triplet_rule: str = "gap",
    ):
        self.cfg, self.seed, self.val_size = cfg, seed, val_size
        self.aug = aug or Augmentation()
        roots = [roots] if isinstance(roots, (str, Path)) else list(roots)
        paths = [
            p
            for root in roots
            for p in list_sequences(root)  # a root may lack some of ``categories``
            if categories is None or p.parent.name in categories
        ]
        if not paths:
            raise FileNotFoundError(
                f"{', '.join(map(str, roots))}: no sequence files (expected <Category>/<instance>_<k>.npz)"
            )
        self.points, self.triplets = [], []
        for path in paths:
            seq = load_sequence(path)
            triplets = sequence_triplets(seq["fractions"], cfg, triplet_rule)
            if not len(triplets):
                raise ValueError(
                    f"{path}: no frame triplet under the {triplet_rule!r} rule (gap range {cfg.gap_range}, "
                    f"fractions {np.round(seq['fractions'], 3).tolist()})"
                )
            self.points.append(seq["points"].astype(np.float16))  # the files' precision; halves the memory
            self.triplets.append(triplets)
        self.paths = paths
        self.epoch_size = sum(len(p) for p in self.points)  # one middle frame per stored frame, as the authors
        self._order: tuple[int, np.ndarray] | None = None

    def __len__(self) -> int:
        return self.val_size if self.val_size is not None else self.epoch_size

    def _sequence_of(self, k: int) -> int:
        if self.val_size is not None:
            return k % len(self.points)
        epoch, pos = divmod(k, self.epoch_size)
        if self._order is None or self._order[0] != epoch:
            perm = np.random.default_rng((self.seed, TRAIN_STREAM, epoch, 0)).permutation(self.epoch_size)
            self._order = (epoch, perm % len(self.points))
        return int(self._order[1][pos])

    def __getitem__(self, k: int) -> dict[str, torch.Tensor]:
        if self.val_size is not None and not 0 <= k < self.val_size:
            raise IndexError(k)
        s = self._sequence_of(k)
        rng = np.random.default_rng((self.seed, VAL_STREAM if self.val_size is not None else TRAIN_STREAM, k, 1))
        return make_sample(self.points[s], self.triplets[s], self.cfg, rng, self.aug)


def make_sample(
    points: np.ndarray, triplets: np.ndarray, cfg: DataConfig, rng: np.random.Generator, aug: Augmentation | None = None
) -> dict[str, torch.Tensor]:
    """One training sample from a sequence's frames (T, N, 3) world metres and its valid triplets; ``aug``
    (``transporter.augment``) maps the inputs and the occupancy targets alike."""
    frames = triplets[rng.integers(len(triplets))]
    if rng.random() < 0.5:
        frames = frames[::-1]
    world = [points[f].astype(np.float64) for f in frames]
    clouds, _, linear = augment_frames(world, aug or Augmentation(), cfg.yaw_range, rng)
    target = world[1] @ linear.T  # the clean surface of frame 2 under the sample's map
    inputs = []
    for cloud in clouds:
        picked = cloud[resample_indices(len(cloud), cfg.num_points, rng)]
        noise = np.clip(rng.normal(0.0, cfg.jitter_sigma, picked.shape), -cfg.jitter_clip, cfg.jitter_clip)
        inputs.append(picked + noise)
    center, scale = shared_frame(inputs)
    on = target[resample_indices(len(target), cfg.on_queries, rng)]
    off = rng.uniform(-0.5, 0.5, (cfg.off_queries, 3)).astype(np.float32)
    queries = np.concatenate([to_normalized(on, center, scale), off])
    labels = np.concatenate([np.ones(cfg.on_queries), np.zeros(cfg.off_queries)]).astype(np.float32)
    pc1, pc2, pc3 = (torch.from_numpy(to_normalized(c, center, scale)) for c in inputs)
    return {
        "pc1": pc1,
        "pc2": pc2,
        "pc3": pc3,
        "queries": torch.from_numpy(queries),
        "labels": torch.from_numpy(labels),
    }


class SampleStream(Sampler[int]):
    """Endless global sample numbers for one rank: start + rank, start + rank + world, … (resume = a new start)."""

    def __init__(self, start: int = 0, rank: int = 0, world: int = 1):
        self.start, self.rank, self.world = start, rank, world

    def __iter__(self) -> Iterator[int]:
        k = self.start + self.rank
        while True:
            yield k
            k += self.world
