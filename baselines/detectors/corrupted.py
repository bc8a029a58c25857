"""Keypoints with controlled errors: a detector wrapper that corrupts another detector's keypoints (on the
ground-truth oracle, the x-axis of the error-to-success curve, docs/design.md §3.8).

Three kinds of error, applied in this order to each ``detect``:

- ``drop`` — a fraction of the keypoints lose their correspondence: each is replaced, in the current cloud and in
  the goal cloud independently, by a random point of that cloud (a surface point with no relation to the other);
- ``swap`` — a fraction of the keypoints exchange their goal positions in pairs (each swapped keypoint is matched
  to another keypoint's goal position: a correspondence error on the right surface);
- ``sigma`` — isotropic Gaussian noise of standard deviation σ (metres, per coordinate) on every keypoint of both
  clouds, so a true correspondence gets CKD = ‖n_goal − R·n_cur‖ with 3-d covariance 2σ²I: E[CKD] = 4σ/√π.

A fraction f of m keypoints is f·m keypoints, stochastically rounded (⌊f·m⌋, plus one with probability of the
remainder), so the expected fraction is f exactly; swaps take f·m/2 pairs the same way, at most ⌊m/2⌋ (for an odd
m an f near 1 saturates at (m − 1)/m). A dropped keypoint is not swapped again.

The draws come from their own generator, seeded by :meth:`CorruptedDetector.seed` (the benchmark seeds it per
episode) and advanced once per ``detect`` (per step): the same episode gives the same corruption, and the wrapped
detector's own draws (the oracle's farthest-point start) are the ones it makes unwrapped, so every corruption level
perturbs the same keypoints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import cast

import numpy as np
from articulated_goal.policies.base import GroundTruthDetector, KeypointDetector

CORRUPTION_STREAM = 0xC0FFEE  # second entropy word of the corruption generator: a stream apart from the detector's


@dataclass(frozen=True)
class Corruption:
    """What to do to each keypoint pair: ``sigma`` (m) of noise, ``swap`` and ``drop`` fractions in [0, 1]."""

    sigma: float = 0.0
    swap: float = 0.0
    drop: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"corruption {f.name} must be a finite number, got {value!r}")
        if self.sigma < 0:
            raise ValueError(
                f"corruption sigma is a standard deviation in metres and cannot be negative, got {self.sigma}"
            )
        for name in ("swap", "drop"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(
                    f"corruption {name} is a fraction of the keypoints, in [0, 1], got {getattr(self, name)}"
                )

    @classmethod
    def parse(cls, text: str) -> Corruption:
        """``"sigma=0.02"``, ``"swap=0.2,sigma=0.01"``: the ``@`` suffix of a corrupted-oracle policy name."""
        valid = ", ".join(f.name for f in fields(cls))
        values: dict[str, float] = {}
        for item in text.split(","):
            key, sep, value = item.partition("=")
            key = key.strip()
            if not sep or key not in {f.name for f in fields(cls)}:
                raise ValueError(
                    f"corruption {text!r}: expected comma-separated name=value items with names "
                    f"among {valid}, got {item!r}"
                )
            if key in values:
                raise ValueError(f"corruption {text!r}: {key} given twice")
            try:
                values[key] = float(value)
            except ValueError:
                raise ValueError(f"corruption {text!r}: {key} must be a number, got {value!r}") from None
        return cls(**values)

    def label(self) -> str:
        """The canonical text :meth:`parse` reads back: the non-zero items (``sigma=0`` when there is none)."""
        items = [f"{f.name}={getattr(self, f.name):g}" for f in fields(self) if getattr(self, f.name)]
        return ",".join(items) or "sigma=0"


def stochastic_count(expected: float, rng: np.random.Generator) -> int:
    """⌊expected⌋, plus one with probability expected − ⌊expected⌋: an integer count with that expectation."""
    whole = math.floor(expected)
    return whole + int(rng.random() < expected - whole)


def corrupt(
    kp_a: np.ndarray,
    kp_b: np.ndarray,
    pc_a: np.ndarray,
    pc_b: np.ndarray,
    corruption: Corruption,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Corrupted copies of the corresponding keypoints ``kp_a`` ↔ ``kp_b`` (rows), drawing replacement points of
    ``drop`` from the clouds ``pc_a`` and ``pc_b`` (module docstring)."""
    kp_a, kp_b = np.array(kp_a, dtype=np.float64), np.array(kp_b, dtype=np.float64)
    m = len(kp_a)
    if m == 0:
        return kp_a, kp_b
    order = rng.permutation(m)  # the keypoints that are dropped first, then those that are swapped
    n_drop = stochastic_count(corruption.drop * m, rng)
    dropped = order[:n_drop]
    kp_a[dropped] = pc_a[rng.integers(len(pc_a), size=n_drop)]
    kp_b[dropped] = pc_b[rng.integers(len(pc_b), size=n_drop)]
    kept = order[n_drop:]
    n_pairs = min(stochastic_count(corruption.swap * m / 2, rng), len(kept) // 2)
    first, second = kept[:n_pairs], kept[n_pairs : 2 * n_pairs]
    kp_b[first], kp_b[second] = kp_b[second].copy(), kp_b[first].copy()
    if corruption.sigma > 0:
        kp_a += rng.normal(0.0, corruption.sigma, kp_a.shape)
        kp_b += rng.normal(0.0, corruption.sigma, kp_b.shape)
    return kp_a, kp_b


class CorruptedDetector:
    """``detector``'s keypoints, corrupted by ``corruption`` (module docstring); a ``KeypointDetector`` itself."""

    def __init__(self, detector: KeypointDetector, corruption: Corruption, seed: int = 0):
        self.detector = detector
        self.corruption = corruption
        self.needs_ground_truth = bool(getattr(detector, "needs_ground_truth", False))
        self.seed(seed)

    def seed(self, seed: int) -> None:
        """Reseed the wrapped detector as it would be unwrapped, and the corruption's own generator."""
        self.detector.seed(seed)
        self.rng = np.random.default_rng([int(seed) % 2**63, CORRUPTION_STREAM])

    def set_pair(self, T_gt, part_mask_a) -> None:
        """Forwarded to a wrapped detector that needs the pair's ground truth (the perception oracle)."""
        cast(GroundTruthDetector, self.detector).set_pair(T_gt, part_mask_a)

    def detect(self, pc_a, pc_b, mask_a=None, mask_b=None) -> tuple[np.ndarray, np.ndarray]:
        kp_a, kp_b = self.detector.detect(pc_a, pc_b, mask_a, mask_b)
        return corrupt(
            kp_a, kp_b, np.asarray(pc_a, np.float64), np.asarray(pc_b, np.float64), self.corruption, self.rng
        )
