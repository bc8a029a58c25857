"""What one benchmark run is asked to do: the options the command line parses, ``run_benchmark`` takes as keywords,
the run folder's ``config.json`` records and the episode workers carry, as one dataclass checked in one place.

A :class:`BenchmarkConfig` is checked when it is made: a bad option raises ``ValueError`` (``FileNotFoundError`` for
an asset tree that is not there) with one line naming the field and its flag, before anything is built or written.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

from articulated_goal.common.cli import MAX_RESOLUTION_SIDE, MIN_RESOLUTION_SIDE, resolution_fits
from articulated_goal.common.executor import DEFAULT_CONNECT_TIMEOUT, DEFAULT_STALL_TIMEOUT
from articulated_goal.common.jobs import check_executor
from articulated_goal.envs.assets.loader import assets_digest, split_categories
from articulated_goal.envs.categories import check_categories
from articulated_goal.envs.point_source import POINT_SOURCES
from articulated_goal.envs.umpnet_episodes import shipped_episodes
from articulated_goal.eval.benchmark.registry import PolicyEntry, check_picklable, policy_entry, trusting

PROTOCOL_EPISODES = {"quick": 10, "full": 100}  # full: the paper's 100 episodes per category
UMPNET = "umpnet"  # the protocol of UMPNet's official test episodes, and the split its records carry
PROTOCOLS = (*PROTOCOL_EPISODES, UMPNET)
UMPNET_NEEDS_OBJECTS = (
    "the umpnet protocol replays UMPNet's official episodes on PartNet-Mobility objects: pass "
    "--asset-root DIR, a PartNet-Mobility tree (https://sapien.ucsd.edu/downloads; README, "
    "'use real PartNet-Mobility objects')"
)
SPLITS = ("test_seen", "test_unseen", "test_novel")  # what --split all runs
TUNING_SPLITS = ("val_novel",)  # only when named: the novel categories to choose and tune on (docs/design.md §3.12)
SPLIT_GROUPS = {"all": SPLITS, "paper": ("test_seen", "test_unseen")}  # paper: the 19 categories the paper has
MAX_EPISODES_PER_CATEGORY = 10**4  # 100 times the full protocol: more is a typo
FLAGS = {"camera_resolution": "--resolution"}  # a field whose flag is not its name in dashes


def flag(field: str) -> str:
    """The command-line flag of a :class:`BenchmarkConfig` field."""
    return FLAGS.get(field, "--" + field.replace("_", "-"))


def benchmark_splits(split: str, asset_root: str | Path | None) -> dict[str, tuple[str, ...]]:
    """The splits ``split`` names (``all``: the three test splits, ``paper``: test_seen and test_unseen) with their
    categories under ``asset_root``; a group leaves out a split the tree has no instance of. Raises ``ValueError``
    when nothing is left."""
    if split not in (*SPLITS, *TUNING_SPLITS, *SPLIT_GROUPS):
        raise ValueError(f"unknown split {split!r}; valid: {', '.join((*SPLITS, *TUNING_SPLITS, *SPLIT_GROUPS))}")
    names = list(SPLIT_GROUPS.get(split, (split,)))
    found = {s: split_categories(asset_root, s) for s in names}
    kept = {s: cats for s, cats in found.items() if cats}
    if not kept:
        raise ValueError(f"{asset_root}: no instances for split {split!r}")
    return kept


@dataclass(frozen=True)
class BenchmarkConfig:
    """A benchmark run: ``policy`` (a name of ``eval.benchmark.registry``) and the options of
    ``articulated-goal-benchmark`` (each field is the flag of the same name; ``camera_resolution`` is
    ``--resolution``). ``asset_root`` is kept resolved (absolute), as the env and ``config.json`` take it; what
    the run derives when the config is made: ``split_categories`` (:func:`benchmark_splits`) and ``recording``
    ((absolute folder, first N episodes per category or None for all) to record, or (None, None)), resolved here
    so that a worker elsewhere (a Ray actor) records to the same place."""

    policy: str
    split: str = "all"
    categories: list[str] | None = None
    episodes_per_category: int | None = None  # None: the protocol's
    protocol: str = "quick"
    seed: int = 0
    workers: int = 1
    out: str | Path | None = None  # None: results/benchmark/<policy>
    checkpoint: str | None = None
    shard: tuple[int, int] | None = None
    camera_resolution: tuple[int, int] | None = None
    asset_root: str | None = None
    point_source: str = "render"
    video: int = 0
    record: str | Path | None = None
    record_episodes: int | None = None
    trust_checkpoint: bool = False
    keypoint_diagnostics: bool = False
    executor: str = "local"
    address: str | None = None
    stall_timeout: float = DEFAULT_STALL_TIMEOUT
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT
    split_categories: dict[str, tuple[str, ...]] = field(init=False, repr=False, compare=False)
    recording: tuple[str | None, int | None] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.asset_root is not None:
            object.__setattr__(self, "asset_root", str(Path(self.asset_root).expanduser().resolve()))
        policy_entry(self.policy)  # ValueError: an unknown policy, with the valid ones
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"unknown protocol {self.protocol!r} ({flag('protocol')}); valid: {', '.join(PROTOCOLS)}")
        if self.protocol == UMPNET and self.asset_root is None:
            raise ValueError(UMPNET_NEEDS_OBJECTS)
        # an unknown split, or a tree without its instances, is refused here
        object.__setattr__(self, "split_categories", benchmark_splits(self.split, self.asset_root))
        self._check_episodes()
        self._check_counts()
        object.__setattr__(self, "recording", self._recording())
        check_executor(self.executor, self.address)
        if self.workers > 1 or self.executor == "ray":
            check_picklable(self.policy)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> BenchmarkConfig:
        """The config of a parsed ``articulated-goal-benchmark`` command line (its flags' dests are the fields)."""
        return cls(**{f.name: getattr(args, f.name) for f in fields(cls) if f.init})

    # ------------------------------------------------------------------ checks, one line each
    def _check_episodes(self) -> None:
        if self.categories is not None:
            if self.protocol == UMPNET:
                valid, where = tuple(sorted({r["category"] for r in shipped_episodes()})), "the umpnet protocol"
            else:
                valid, where = tuple(c for cats in self.split_categories.values() for c in cats), f"split {self.split}"
            check_categories(self.categories, valid, where)
        if self.point_source not in POINT_SOURCES:
            raise ValueError(
                f"unknown point_source {self.point_source!r} ({flag('point_source')}); valid: "
                f"{', '.join(POINT_SOURCES)}"
            )
        if self.camera_resolution is not None and not resolution_fits(self.camera_resolution):
            raise ValueError(
                f"camera_resolution ({flag('camera_resolution')}) must be (width, height), each side "
                f"from {MIN_RESOLUTION_SIDE} to {MAX_RESOLUTION_SIDE} pixels, got {self.camera_resolution}"
            )

    def _check_counts(self) -> None:
        per_category = self.episodes_per_category
        if per_category is not None and not 1 <= per_category <= MAX_EPISODES_PER_CATEGORY:
            raise ValueError(
                f"episodes_per_category ({flag('episodes_per_category')}) must be from 1 to "
                f"{MAX_EPISODES_PER_CATEGORY:,}, got {per_category}"
            )
        if self.workers < 1:
            raise ValueError(f"workers ({flag('workers')}) must be at least 1, got {self.workers}")
        if self.shard is not None and not (len(self.shard) == 2 and 0 <= self.shard[0] < self.shard[1]):
            raise ValueError(f"shard ({flag('shard')}) is (i, n) with 0 <= i < n, got {self.shard}")
        for name in ("stall_timeout", "connect_timeout"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} ({flag(name)}) must be seconds above 0, got {value}")

    def _recording(self) -> tuple[str | None, int | None]:
        """``recording`` from ``video``, ``record`` and ``record_episodes``; ``ValueError`` for a request that
        contradicts itself."""
        video, record, record_episodes = self.video, self.record, self.record_episodes
        if video < 0 or (record_episodes is not None and record_episodes < 1):
            raise ValueError(f"--video must be >= 0 and --record-episodes >= 1, got {video} and {record_episodes}")
        if video and (record is not None or record_episodes is not None):
            raise ValueError("--video N stands for --record OUT/videos --record-episodes N: give one or the other")
        if video:
            return str((self.folder / "videos").resolve()), video
        if record_episodes is not None and record is None:
            raise ValueError("--record-episodes needs --record DIR (or use --video N)")
        return None if record is None else str(Path(record).resolve()), record_episodes

    # ------------------------------------------------------------------ what the run derives from it
    def entry(self) -> PolicyEntry:
        """The policy's registry entry, trusting its checkpoint's pickled objects with ``trust_checkpoint``."""
        entry = policy_entry(self.policy)
        return trusting(entry, self.policy) if self.trust_checkpoint else entry

    @property
    def folder(self) -> Path:
        """The run folder: ``out``, or ``results/benchmark/<policy>`` (``-umpnet`` for that protocol)."""
        suffix = "-umpnet" if self.protocol == UMPNET else ""
        # a plugin's name is MODULE:FACTORY
        return Path(self.out or f"results/benchmark/{self.policy.replace(':', '-')}{suffix}")

    @property
    def env_kwargs(self) -> dict:
        """The env settings the run folder records (``config.json``'s ``env_kwargs``)."""
        env_kwargs: dict = {"camera_resolution": list(self.camera_resolution)} if self.camera_resolution else {}
        if self.point_source != "render":  # the default stays out: folders of earlier runs resume unchanged
            env_kwargs["point_source"] = self.point_source
        return env_kwargs

    def folder_config(self, splits: list[str], per_category: int | None, coverage: dict | None) -> dict:
        """``config.json`` of the run folder, for the env ``splits`` its episodes run in, ``per_category`` episodes
        each (None: UMPNet's official ones) and, for the umpnet protocol, its ``coverage``."""
        config = {
            "policy": self.policy,
            "checkpoint": self.checkpoint,
            "splits": splits,
            "categories": self.categories,
            "episodes_per_category": per_category,
            "seed": self.seed,
            "shard": self.shard,
            "env_kwargs": self.env_kwargs,
            "asset_root": self.asset_root,
            "assets": assets_digest(self.asset_root, splits),
            "keypoint_diagnostics": bool(self.keypoint_diagnostics),
            "protocol": self.protocol,
        }
        if coverage is not None:
            config["umpnet_coverage"] = coverage
        return config
