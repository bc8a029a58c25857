"""Unit directions on a Fibonacci sphere, and CEM over directions: shared by the collector and the learned baselines.

UMPNet samples drag directions from a Fibonacci sphere (64 at test time, 1024 for CEM perturbations) and refines the
best ones by the cross-entropy method (docs/paper_notes.md §8.4): resample ∝ exp(β·score), perturb by a small
Fibonacci offset, renormalize, rescore.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

NUM_DIRECTIONS = 64  # UMPNet's direction candidates per step
CEM_BETA = 20.0  # UMPNet: weights ∝ exp(20·score)
CEM_PERTURBATION = 2.0 / np.sqrt(64)  # UMPNet: Fibonacci(1024) / √64 · 2


def fibonacci_sphere(n: int = NUM_DIRECTIONS) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the sphere (golden-angle spiral)."""
    if n < 1:
        raise ValueError(f"need at least one direction, got {n}")
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def cem_directions(
    score: Callable[[np.ndarray], np.ndarray],
    rng: np.random.Generator,
    candidates: int = NUM_DIRECTIONS,
    iterations: int = 1,
) -> tuple[np.ndarray, float]:
    """Best unit direction and its score under ``score`` ((K, 3) -> (K,)), UMPNet-style CEM from a Fibonacci start."""
    dirs = fibonacci_sphere(candidates)
    scores = np.asarray(score(dirs), dtype=np.float64)
    offsets = fibonacci_sphere(1024) * CEM_PERTURBATION
    for _ in range(iterations):
        w = np.exp(CEM_BETA * (scores - scores.max()))
        parents = dirs[rng.choice(len(dirs), candidates, p=w / w.sum())]
        children = parents + offsets[rng.integers(len(offsets), size=candidates)]
        children /= np.linalg.norm(children, axis=1, keepdims=True)
        child_scores = np.asarray(score(children), dtype=np.float64)
        dirs, scores = np.concatenate([dirs, children]), np.concatenate([scores, child_scores])
    best = int(np.argmax(scores))
    return dirs[best], float(scores[best])
