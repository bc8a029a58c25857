"""The real-object suite: the perception and manipulation benchmarks on a PartNet-Mobility tree (``make
benchmark-real``), with their tables.

    articulated-goal-benchmark-real --asset-root DIR                          # every policy and detector, both splits
    articulated-goal-benchmark-real --asset-root DIR --episodes-per-category 3 --policies oracle,keypoint
    articulated-goal-benchmark-real --asset-root DIR --umpnet            # also UMPNet's official test episodes

The tree is the env's ``asset_root`` (README, "How do I… use real PartNet-Mobility objects?"); a missing tree is skipped
with a message, not an error, so the target runs anywhere. Each step is one of the suite's own commands, run as a
subprocess into its own folder (``common.jobs``: an interrupted run resumes where it stopped): per test split the
tree has instances of, ``transporter.make_dataset`` renders its sequences into ``DATA/<split>``, then
``eval/benchmark/run_perception.py`` scores every detector on them (no mask); ``eval/run_benchmark.py`` runs every
policy on both splits. ``OUT/tables.md`` holds both tables: manipulation success (successes/episodes per category, 95%
Wilson intervals on the means) and normalized distance (bootstrap intervals), perception ACKD, ADD and RR@0.1 per
category (bootstrap intervals over the pairs on the means).
"""

from __future__ import annotations

import argparse
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
from articulated_goal.baselines.detectors import detector_names
from articulated_goal.common.cli import command_parser, count, parse_list, positive_int
from articulated_goal.common.jobs import read_jsonl
from articulated_goal.eval.benchmark.config import benchmark_splits
from articulated_goal.eval.benchmark.run_perception import PAIR_RECORD
from articulated_goal.eval.metrics.summary import (
    GROUPS,
    bootstrap_interval,
    category_group,
    read_episodes,
    wilson_interval,
)

logger = logging.getLogger(__name__)

POLICIES = (
    "oracle",
    "oracle-kp",
    "keypoint",
    "keypoint+",
    "inverse",
    "where2act",
    "umpnet",
    "sb3",
    "random-kp",
    "random-action",
)
DEFAULT_EPISODES = (
    5  # per category: the whole suite in about an hour on 2 workers of a shared machine (docs/results.md)
)
MAX_EPISODES = 10  # per category, hence per instance at most
EVAL = Path(__file__).resolve().parent


def run(command: list[str]) -> None:
    """Run one of the suite's commands; stop (``SystemExit``) if it fails."""
    logger.info("+ " + " ".join(command))
    if subprocess.run([sys.executable, *command]).returncode:
        raise SystemExit(f"failed: {' '.join(command)}")


def perception_folder(out: Path, split: str, detector: str) -> Path:
    return out / "perception" / split / (detector if detector == "oracle" else f"{detector}-nomask")


def manipulation_table(out: Path, policies: list[str], per_category: int | None) -> list[str]:
    """Success (successes/episodes per category) and normalized distance per category, policies as rows, of
    episodes ``0..per_category-1`` (a folder may hold more; None: all of them)."""
    runs = {
        p: [r for r in read_episodes(out / p) if per_category is None or r["index"] < per_category]
        for p in policies
        if (out / p / "episodes.jsonl").exists()
    }
    if not runs:
        return []
    cats = list(dict.fromkeys(r["category"] for rows in runs.values() for r in rows))
    lines = []
    for metric, title in (
        ("success_rate", "Success rate (strict) ↑: successes/episodes; means with 95% Wilson intervals"),
        ("normalized_distance", "Normalized distance (strict) ↓; means with 95% bootstrap intervals"),
    ):
        groups = [(f"Mean {group}", [c for c in cats if category_group(c) == group]) for group in GROUPS]
        groups = [(name, members) for name, members in groups if members]
        header = [c for name, members in groups for c in (*members, name)]
        lines += [f"**{title}**", "", "| policy | " + " | ".join(header) + " |", "|---" * (len(header) + 1) + "|"]
        for policy, episodes in runs.items():
            cells = []
            for _, members in groups:
                for c in members:
                    eps = [r for r in episodes if r["category"] == c]
                    cells.append(_cell(metric, eps, per_category=True))
                cells.append(_cell(metric, [r for r in episodes if r["category"] in members], per_category=False))
            lines.append(f"| {policy} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _cell(metric: str, episodes: list[dict], per_category: bool) -> str:
    if not episodes:
        return "–"
    if metric == "success_rate":
        k, n = sum(bool(r["success"]) for r in episodes), len(episodes)
        if per_category:
            return f"{k}/{n}"
        lo, hi = wilson_interval(k, n)
        return f"{k / n:.2f} [{lo:.2f}, {hi:.2f}]"
    values = [float(r["normalized_distance"]) for r in episodes]
    if per_category:
        return f"{np.mean(values):.2f}"
    lo, hi = bootstrap_interval(values)
    return f"{np.mean(values):.2f} [{lo:.2f}, {hi:.2f}]"


def perception_table(out: Path, split: str, detectors: list[str]) -> list[str]:
    """ACKD, ADD and RR@0.1 per category of every detector's run on ``split``; means with bootstrap intervals."""
    records = {d: read_jsonl(perception_folder(out, split, d) / "pairs.jsonl", PAIR_RECORD) for d in detectors}
    records = {d: rs for d, rs in records.items() if rs}
    if not records:
        return []
    cats = list(dict.fromkeys(r["category"] for rs in records.values() for r in rs))
    lines = [
        f"**{split}**",
        "",
        "| detector | metric | " + " | ".join(cats) + " | mean |",
        "|---" * (len(cats) + 3) + "|",
    ]
    for detector, rs in records.items():
        for metric, label in (("ackd", "ACKD ↓"), ("add", "ADD ↓"), ("rr@0.1", "RR@0.1 ↑")):
            means = [np.mean([r[metric] for r in rs if r["category"] == c]) for c in cats]
            lo, hi = bootstrap_interval([float(r[metric]) for r in rs])
            lines.append(
                f"| {detector} | {label} | "
                + " | ".join(f"{m:.2f}" for m in means)
                + f" | {np.mean(means):.2f} [{lo:.2f}, {hi:.2f}] |"
            )
    return lines + [""]


def build_parser() -> argparse.ArgumentParser:
    """The suite's options: the tree, how many episodes and workers, which policies and detectors, where to write."""
    p = command_parser(__doc__, "articulated-goal-benchmark-real")
    p.add_argument("--asset-root", required=True, help="the PartNet-Mobility tree (raw or UMPNet layout)")
    p.add_argument(
        "--episodes-per-category",
        type=count(high=10**4),
        default=DEFAULT_EPISODES,
        help=f"manipulation episodes per category, at most {MAX_EPISODES} (default: %(default)s)",
    )
    p.add_argument("--workers", type=positive_int, default=2, help="worker processes per step (default: 2)")
    p.add_argument("--policies", type=parse_list, default=list(POLICIES), help="comma-separated (default: all)")
    p.add_argument(
        "--detectors",
        type=parse_list,
        default=detector_names(),
        help="comma-separated, run with no mask; the oracle is the ground truth (default: all)",
    )
    p.add_argument(
        "--umpnet",
        action="store_true",
        help="also run every policy on UMPNet's official test episodes whose objects the tree holds "
        "(the benchmark's --protocol umpnet), into OUT/umpnet",
    )
    p.add_argument(
        "--data", default="data/perception/real", help="sequence folders, DATA/<split> (default: %(default)s)"
    )
    p.add_argument("--out", default="results/benchmark-real", help="results folder (default: %(default)s)")
    return p


def score_detectors(args: argparse.Namespace, splits: list[str], out: Path, data: Path) -> None:
    """Per split: render its sequences into ``DATA/<split>``, then score every detector on them with no mask."""
    assets = ["--asset-root", args.asset_root]
    for split in splits:
        make_dataset = ["-m", "articulated_goal.transporter.make_dataset", "--split", split, *assets]
        run([*make_dataset, "--out", str(data / split), "--workers", str(args.workers)])
        for detector in args.detectors:
            perception = [str(EVAL / "run_perception.py"), "--detector", detector, "--split", split, "--no-mask"]
            folder = perception_folder(out, split, detector)
            run([*perception, *assets, "--data", str(data / split), "--out", str(folder)])


def run_policies(args: argparse.Namespace, out: Path) -> None:
    """Every policy on both splits into ``OUT/<policy>``; with ``--umpnet`` also on UMPNet's episodes."""
    episodes, workers = ["--episodes-per-category", str(args.episodes_per_category)], ["--workers", str(args.workers)]
    for policy in args.policies:
        benchmark = [str(EVAL / "run_benchmark.py"), "--policy", policy, "--asset-root", args.asset_root]
        run([*benchmark, *episodes, *workers, "--out", str(out / policy)])
        if args.umpnet:
            run([*benchmark, "--protocol", "umpnet", *workers, "--out", str(out / "umpnet" / policy)])


def tables(args: argparse.Namespace, splits: list[str], out: Path) -> list[str]:
    """The lines of ``OUT/tables.md``: manipulation (and UMPNet's episodes with ``--umpnet``), then perception."""
    umpnet = (
        [
            "## Manipulation, UMPNet's official test episodes",
            "",
            *manipulation_table(out / "umpnet", args.policies, None),
        ]
        if args.umpnet
        else []
    )
    return [
        "# Real PartNet-Mobility objects",
        "",
        f"Assets: {args.asset_root}",
        "",
        "## Manipulation",
        "",
        *manipulation_table(out, args.policies, args.episodes_per_category),
        *umpnet,
        "## Perception (no mask)",
        "",
        *(line for split in splits for line in perception_table(out, split, args.detectors)),
    ]


def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    if args.episodes_per_category > MAX_EPISODES:
        p.error(f"--episodes-per-category is at most {MAX_EPISODES}, got {args.episodes_per_category}")
    if not Path(args.asset_root).expanduser().is_dir():
        logger.info(
            f"skipping the real-object benchmarks: no PartNet-Mobility tree at {args.asset_root} (the README's "
            f"'use real PartNet-Mobility objects' says where to get one; pass ASSETS=DIR to make)"
        )
        return 0
    splits = list(benchmark_splits("all", args.asset_root))
    out, data = Path(args.out), Path(args.data)
    score_detectors(args, splits, out, data)
    run_policies(args, out)
    lines = tables(args, splits, out)
    (out / "tables.md").write_text("\n".join(lines) + "\n")
    logger.info("\n".join(lines))
    logger.info(f"wrote {out / 'tables.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
