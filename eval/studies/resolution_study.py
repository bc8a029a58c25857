"""The camera-resolution study: the same benchmark episodes for several policies at several camera resolutions.

The observation is a uniform sample of the fused pixels, so a lower resolution with enough fused points may give the
same results for less rendering. Each (resolution, policy) is one resumable ``eval/run_benchmark.py`` run folder,
``OUT/<W>x<H>/<policy>``; the table compares every resolution with the reference (the first of
``--resolution``): a rate agrees when it lies inside the reference's 95% Wilson interval, on both splits, for
strict and paper-rule success; beside it, the paired test of the same episodes (``paired_p``), which a
resolution passes with p ≥ 0.05. Wall time per episode is the runs' own (``wall_s`` of each record).

The perception half: ``eval/benchmark/run_perception.py`` run folders ``PERCEPTION/<W>x<H>/<split>`` on the sequences
that ``transporter.make_dataset --resolution WxH`` made of the same objects and states (same seed), tabulated as
ACKD and ADD with 95% bootstrap intervals; a resolution agrees when both means lie inside the reference's intervals.

    articulated-goal-resolution-study --workers 2          # the study of docs/results.md, 20 per category
    articulated-goal-resolution-study --policies oracle --resolution 640x480,320x240 --episodes-per-category 2
    for r in 640x480 320x240; do for s in test_seen test_unseen; do
      articulated-goal-make-dataset --split $s --resolution $r --out data/resolution/$r/$s
      articulated-goal-perception --detector transporter --split $s --no-mask --pairs-per-category 20 \
        --data data/resolution/$r/$s --out results/resolution_study/perception/$r/$s; done; done
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
from articulated_goal.common.cli import command_parser, old_spelling, parse_list, parse_resolution, positive_int
from articulated_goal.common.jobs import read_jsonl
from articulated_goal.eval.benchmark.run_benchmark import run_benchmark
from articulated_goal.eval.benchmark.run_perception import PAIR_RECORD
from articulated_goal.eval.metrics.summary import (
    SUCCESS_RULES,
    bootstrap_interval,
    category_group,
    read_episodes,
    split_rates,
)
from scipy.stats import binomtest

logger = logging.getLogger(__name__)

DEFAULT_POLICIES = ("oracle", "keypoint", "keypoint+", "inverse")
DEFAULT_RESOLUTIONS = ("640x480", "480x360", "320x240", "240x180")
PERCEPTION_SPLITS = ("test_seen", "test_unseen")
GROUPS = ("train", "test")  # the study's episodes: the paper's categories (test_seen, test_unseen)
PERCEPTION_METRICS = ("ackd", "add")


def paired_p(records: list[dict], reference: list[dict]) -> float:
    """The smallest exact McNemar p-value over both groups and both success rules: the same episodes run at two
    resolutions, compared episode by episode (a sign test on those that succeeded at one resolution only). Being
    paired, it sees a shift that the two rates' intervals, each as wide as 20 episodes per category allow, hide."""
    ref = {r["key"]: r for r in reference}
    pvalues = []
    for group in GROUPS:
        both = [(ref[r["key"]], r) for r in records if r["key"] in ref and category_group(r["category"]) == group]
        for key, _ in SUCCESS_RULES:
            lost = sum(bool(a[key]) and not b[key] for a, b in both)
            gained = sum(bool(b[key]) and not a[key] for a, b in both)
            pvalues.append(binomtest(lost, lost + gained).pvalue if lost + gained else 1.0)
    return float(min(pvalues))


def agrees(row: dict, reference: dict) -> bool:
    """Every rate of ``row`` inside the reference's 95% interval, on both groups."""
    return all(
        reference[g][key][1][0] <= row[g][key][0] <= reference[g][key][1][1] for g in GROUPS for key, _ in SUCCESS_RULES
    )


def study_table(
    results: dict[str, dict[str, dict]], resolutions: list[str], policies: list[str], setting: str = "resolution"
) -> str:
    """Per policy and setting (``resolutions``, or another ``setting`` such as the point source: the reference
    first), the success rates with their intervals, the wall time, and the verdicts against the reference."""
    ref = resolutions[0]
    lines = [
        (
            f"| policy | {setting} | strict train | strict test | paper rule train | paper rule test | "
            f"s / episode | inside {ref}'s intervals | paired p (min) |"
        ),
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for policy in policies:
        for res in resolutions:
            row = results[res].get(policy)
            if row is None:
                continue
            cells = [
                f"{row[g][key][0]:.2f} [{row[g][key][1][0]:.2f}, {row[g][key][1][1]:.2f}]"
                for key, _ in SUCCESS_RULES
                for g in GROUPS
            ]
            wall = np.mean([row[g]["wall_s_per_episode"] for g in GROUPS])
            verdict = (
                "—"
                if res == ref or policy not in results[ref]
                else ("yes" if agrees(row, results[ref][policy]) else "**no**")
            )
            paired = f"{row['paired_p']:.2f}" if "paired_p" in row else "—"
            lines.append(f"| {policy} | {res} | {' | '.join(cells)} | {wall:.2f} | {verdict} | {paired} |")
    return "\n".join(lines) + "\n"


def perception_table(root: Path, resolutions: list[str]) -> str | None:
    """ACKD and ADD per resolution and split of the perception run folders under ``root`` (None if the reference
    has none), each mean with its 95% bootstrap interval, and whether both lie inside the reference's."""
    stats: dict[tuple[str, str], dict[str, Any]] = {}
    for res in resolutions:
        for split in PERCEPTION_SPLITS:
            path = root / res / split / "pairs.jsonl"
            if path.is_file():
                records = read_jsonl(path, PAIR_RECORD)
                stats[res, split] = {
                    m: (float(np.mean([r[m] for r in records])), bootstrap_interval([r[m] for r in records]))
                    for m in PERCEPTION_METRICS
                }
                stats[res, split]["pairs"] = len(records)
    ref = resolutions[0]
    if not any((ref, split) in stats for split in PERCEPTION_SPLITS):
        return None
    lines = [f"| resolution | split | pairs | ACKD (m) | ADD (m) | agrees with {ref} |", "|---|---|---|---|---|---|"]
    for split in PERCEPTION_SPLITS:
        for res in resolutions:
            row, base = stats.get((res, split)), stats.get((ref, split))
            if row is None:
                continue
            cells = [f"{row[m][0]:.3f} [{row[m][1][0]:.3f}, {row[m][1][1]:.3f}]" for m in PERCEPTION_METRICS]
            inside = base is not None and all(base[m][1][0] <= row[m][0] <= base[m][1][1] for m in PERCEPTION_METRICS)
            verdict = "—" if res == ref else ("yes" if inside else "**no**")
            lines.append(f"| {res} | {split} | {row['pairs']} | {' | '.join(cells)} | {verdict} |")
    return "\n".join(lines) + "\n"


def policy_study(out: Path, settings: dict[str, dict], policies: list[str], **benchmark) -> dict[str, dict[str, dict]]:
    """Every policy under every setting (name -> its ``run_benchmark`` arguments; the first is the reference) on the
    paper's episodes, in ``out/<setting>/<policy>``: per setting and policy the success rates per group, with the
    paired p against the reference's records of the same episodes."""
    results: dict[str, dict[str, dict]] = {name: {} for name in settings}
    reference: dict[str, list[dict]] = {}  # each policy's records under the reference setting (run first)
    for name, kwargs in settings.items():
        for policy in policies:
            folder = out / name / policy
            run_benchmark(policy, split="paper", out=folder, **benchmark, **kwargs)
            records = read_episodes(folder)
            results[name][policy] = split_rates(records)
            if policy in reference:
                results[name][policy]["paired_p"] = paired_p(records, reference[policy])
            else:
                reference[policy] = records
    return results


def main(argv: list[str] | None = None) -> None:
    p = command_parser(__doc__, "articulated-goal-resolution-study")
    p.add_argument(
        "--policies",
        type=parse_list,
        default=list(DEFAULT_POLICIES),
        help="comma-separated policies (default: %(default)s)",
    )
    p.add_argument(
        "--resolution",
        dest="resolutions",
        type=parse_list,
        default=list(DEFAULT_RESOLUTIONS),
        help="comma-separated camera resolutions WxH, the reference first (default: %(default)s)",
    )
    old_spelling(p, "--resolution", "--resolutions")
    p.add_argument(
        "--episodes-per-category",
        type=positive_int,
        default=20,
        help="episodes per category, both test splits (default: %(default)s)",
    )
    p.add_argument("--workers", type=positive_int, default=1, help="worker processes (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="benchmark seed (default: %(default)s)")
    p.add_argument("--out", default="results/resolution_study", help="results folder (default: %(default)s)")
    p.add_argument("--perception", help="folder of the perception runs, <W>x<H>/<split> (default: OUT/perception)")
    args = p.parse_args(argv)
    sizes = {r: parse_resolution(r) for r in args.resolutions}
    out = Path(args.out)
    results = policy_study(
        out,
        {r: {"camera_resolution": size} for r, size in sizes.items()},
        args.policies,
        episodes_per_category=args.episodes_per_category,
        seed=args.seed,
        workers=args.workers,
    )
    table = study_table(results, list(args.resolutions), list(args.policies))
    perception = perception_table(Path(args.perception or out / "perception"), list(args.resolutions))
    if perception:
        table += "\n" + perception
    (out / "study.md").write_text(table)
    (out / "study.json").write_text(json.dumps(results, indent=1))
    logger.info(table)
    logger.info(f"wrote {out / 'study.md'}")


if __name__ == "__main__":
    main()
