"""The fixed evaluation pairs of the perception benchmark, drawn deterministically from test-split sequences.

A pair is (sequence, source frame a, target frame b) with |a − b| ≥ 2 frames (0.18 of the joint range with the
default 11 frames), in either time order. Per category, each sequence's candidate pairs are shuffled by a seed fixed
by (seed, category), and pairs are taken round-robin over the (shuffled) sequences, so every instance contributes
about equally and the set depends only on the files, the seed and the count. Pairs where either frame shows fewer
than ``MIN_PART_POINTS`` points of the moving part are left out: the metrics need the part (the authors skipped
such pairs: docs/paper_notes.md §4.2).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from articulated_goal.transporter.sequences import list_sequences, load_sequence

DEFAULT_PAIRS_PER_CATEGORY = 100  # the paper's 100 test pairs per category (docs/paper_notes.md §3.2)
MIN_FRAME_GAP = 2
MIN_PART_POINTS = 10


@dataclass(frozen=True)
class EvalPair:
    """One evaluation pair; ``sequence`` is the file's path relative to the data root."""

    category: str
    sequence: str
    source: int
    target: int

    @property
    def key(self) -> str:
        return f"{self.sequence}:{self.source}-{self.target}"


def _candidates(seq: dict) -> list[tuple[int, int]]:
    visible = (seq["link_index"] == seq["moving_link"]).sum(axis=1) >= MIN_PART_POINTS
    t = len(visible)
    return [(a, b) for a in range(t) for b in range(t) if abs(a - b) >= MIN_FRAME_GAP and visible[a] and visible[b]]


def category_pairs(
    root: str | Path, category: str, per_category: int = DEFAULT_PAIRS_PER_CATEGORY, seed: int = 0
) -> list[EvalPair]:
    """Up to ``per_category`` pairs of ``category`` (fewer only if its sequences hold fewer candidates)."""
    root = Path(root)
    paths = list_sequences(root, [category])
    if not paths:
        raise FileNotFoundError(f"{root / category}: no sequence files")
    rng = np.random.default_rng(zlib.crc32(f"{seed}/{category}".encode()))
    pools = []
    for path in paths:
        cands = _candidates(load_sequence(path))
        rng.shuffle(cands)
        pools.append((path.relative_to(root).as_posix(), cands))
    order = rng.permutation(len(pools))
    pairs: list[EvalPair] = []
    depth = 0
    while len(pairs) < per_category and any(depth < len(c) for _, c in pools):
        for i in order:
            rel, cands = pools[i]
            if depth < len(cands) and len(pairs) < per_category:
                pairs.append(EvalPair(category, rel, *cands[depth]))
        depth += 1
    return pairs


def evaluation_pairs(
    root: str | Path,
    categories: list[str] | tuple[str, ...],
    per_category: int = DEFAULT_PAIRS_PER_CATEGORY,
    seed: int = 0,
) -> list[EvalPair]:
    """The pairs of every category in ``categories``, in category order."""
    if per_category < 1:
        raise ValueError(f"pairs per category must be positive, got {per_category}")
    return [p for c in categories for p in category_pairs(root, c, per_category, seed)]
