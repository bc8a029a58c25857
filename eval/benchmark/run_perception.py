"""The perception benchmark: correspondent keypoints of a detector on the fixed test pairs (paper §4.3, Tab. 1).

    articulated-goal-perception --detector random --split test_seen --mask
    articulated-goal-perception --detector iss --split test_unseen --no-mask --out results/perception/x
    articulated-goal-perception --detector oracle --split test_seen --categories Laptop,Kettle
    articulated-goal-perception --detector iss --split test_unseen --asset-root DIR --data data/perception/real
    articulated-goal-perception --detector iss --split test_seen --workers 8 --executor ray --address HOST:6379
    articulated-goal-perception --detector transporter --checkpoint runs/x/best.pt --split holdout

Pairs come from ``eval.metrics.perception_pairs`` on the sequences of ``--data`` (default ``data/perception/<split>``,
written by ``articulated-goal-make-dataset``); metrics from ``eval.metrics.perception``. ``--mask`` gives the detector
the ground-truth moving-part masks (the paper's setting for its baselines in Tab. 1); ``--no-mask`` does not.
Each finished pair is appended to ``OUT/pairs.jsonl`` at once, so an interrupted run resumes; ``OUT/summary.md`` and
``OUT/summary.csv`` hold the per-category table (the split mean is the plain mean over categories), and
``OUT/keypoints.png`` shows a few pairs with corresponding keypoints in the same colours. ``--asset-root DIR``
scores sequences that ``make_dataset --asset-root DIR`` made of a PartNet-Mobility tree, on the categories it has.
``--workers N`` scores pairs in N processes, ``--executor ray`` on N actors of a Ray cluster (docs/ray.md:
its nodes read ``--data`` at the same path).
"""

from __future__ import annotations

import argparse
import csv
import logging
import time
import zlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, cast

import numpy as np
from articulated_goal.baselines.detectors import DEFAULT_NUM_KEYPOINTS, detector_names, make_detector
from articulated_goal.common.cli import (
    add_executor_arguments,
    command_parser,
    count,
    parse_job_arguments,
    parse_list,
    positive_int,
)
from articulated_goal.common.executor import Interrupted, Worker, WorkerDied
from articulated_goal.common.jobs import JsonlLog, RecordSchema, config_digest, prepare_folder, read_config, run_tasks
from articulated_goal.envs.assets.loader import instances_digest, split_categories
from articulated_goal.envs.categories import HOLDOUT_CATEGORIES, check_categories
from articulated_goal.eval.metrics.perception import RR_THRESHOLDS, pair_metrics, relative_motion
from articulated_goal.eval.metrics.perception_pairs import DEFAULT_PAIRS_PER_CATEGORY, EvalPair, evaluation_pairs
from articulated_goal.policies.base import GroundTruthDetector, KeypointDetector
from articulated_goal.transporter.sequences import load_sequence
from articulated_goal.transporter.views import DEFAULT_YAW_VIEWS, parse_yaw_views

logger = logging.getLogger(__name__)

SPLITS = ("test_seen", "test_unseen", "val_novel", "test_novel", "holdout")
# The leave-categories-out selection split: the val-split sequences of envs.categories.HOLDOUT_CATEGORIES (made by
# `make_dataset --split val`), to rank training runs that held those categories out without a test category.
HOLDOUT_SPLIT, HOLDOUT_DATA_SPLIT = "holdout", "val"
GUARDED = (
    "detector",
    "checkpoint",
    "yaw_views",
    "split",
    "mask",
    "num_keypoints",
    "seed",
    "pair_seed",
    "data",
    "assets",
)
METRICS = ("ackd", *(f"rr@{r:g}" for r in RR_THRESHOLDS), "add")
FIGURE_PAIRS = 4
FIGURE_POINTS = 1500  # per cloud, so the keypoints stay visible


@lru_cache(maxsize=64)
def _sequence(path: str) -> dict:
    return load_sequence(path)


# The record of one scored pair in pairs.jsonl (evaluate_pair), as the tables here, eval/benchmark/benchmark_real.py and
# eval/studies/resolution_study.py read it.
PAIR_RECORD = RecordSchema(
    "pair record",
    required={
        "category": str,
        "ackd": float,
        "add": float,
        "n_keypoints": int,
        **{f"rr@{r:g}": float for r in RR_THRESHOLDS},
    },
    optional={
        "sequence": str,
        "source": int,
        "target": int,
        "joint_type": str,
        "fraction_change": float,
        "kp_source": list,
        "kp_target": list,
        "detect_s": float,
    },
)


def evaluate_pair(detector: KeypointDetector, root: Path, pair: EvalPair, use_mask: bool, seed: int) -> dict:
    """Run the detector on one pair and score it; returns the pair's JSON record."""
    seq = _sequence(str(root / pair.sequence))
    a, b = pair.source, pair.target
    pc_a, pc_b = seq["points"][a], seq["points"][b]
    part_a = seq["link_index"][a] == seq["moving_link"]
    part_b = seq["link_index"][b] == seq["moving_link"]
    T_gt = relative_motion(seq["moving_link_pose"][a], seq["moving_link_pose"][b])
    detector.seed(zlib.crc32(f"{seed}/{pair.key}".encode()))
    if detector.needs_ground_truth:
        cast(GroundTruthDetector, detector).set_pair(T_gt, part_a)  # what needs_ground_truth promises
    t0 = time.perf_counter()
    kp_a, kp_b = detector.detect(pc_a, pc_b, part_a if use_mask else None, part_b if use_mask else None)
    wall = time.perf_counter() - t0
    metrics = pair_metrics(kp_a, kp_b, T_gt, pc_a[part_a])
    return {
        "key": pair.key,
        "category": pair.category,
        "instance": seq["instance"],
        "sequence": pair.sequence,
        "source": a,
        "target": b,
        "joint_type": seq["joint_type"],
        "fraction_change": float(abs(seq["fractions"][b] - seq["fractions"][a])),
        **metrics,
        "kp_source": np.round(kp_a, 5).tolist(),
        "kp_target": np.round(kp_b, 5).tolist(),
        "detect_s": wall,
    }


@dataclass
class PairWorker(Worker):
    """Scores pairs with one detector (built by the driver, so a missing checkpoint fails before any work)."""

    detector: KeypointDetector
    root: Path
    use_mask: bool
    seed: int

    def __call__(self, pair: EvalPair) -> dict:
        return evaluate_pair(self.detector, self.root, pair, self.use_mask, self.seed)


# ------------------------------------------------------------------------------------------------ tables
def category_table(records: list[dict], categories: list[str]) -> list[dict]:
    """One row per category with pairs (mean of each metric), then the split mean over those categories."""
    rows: list[dict[str, Any]] = []
    for cat in categories:
        rs = [r for r in records if r["category"] == cat]
        if rs:
            rows.append(
                {
                    "category": cat,
                    "pairs": len(rs),
                    **{m: float(np.mean([r[m] for r in rs])) for m in METRICS},
                    "empty": sum(r["n_keypoints"] == 0 for r in rs),
                }
            )
    if rows:
        rows.append(
            {
                "category": "Mean",
                "pairs": sum(r["pairs"] for r in rows),
                **{m: float(np.mean([r[m] for r in rows])) for m in METRICS},
                "empty": sum(r["empty"] for r in rows),
            }
        )
    return rows


def write_summary(out: Path, title: str, rows: list[dict]) -> None:
    header = ["category", "pairs", *METRICS, "empty"]
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=header)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in r.items()})
    lines = [
        f"# {title}",
        "",
        (
            "ACKD and ADD in metres (lower is better); RR = fraction of keypoints within 0.1 / 0.05 m of the true "
            "motion (higher is better); 'empty' = pairs where the detector found no keypoint (scored RR 0, "
            "ACKD = ADD = 0.5 m)."
        ),
        "",
        "| " + " | ".join(["Category", "Pairs", "ACKD", "RR@0.1", "RR@0.05", "ADD", "Empty"]) + " |",
        "|" + "---|" * 7,
    ]
    for r in rows:
        name = f"**{r['category']}**" if r["category"] == "Mean" else r["category"]
        lines.append(f"| {name} | {r['pairs']} | " + " | ".join(f"{r[m]:.3f}" for m in METRICS) + f" | {r['empty']} |")
    (out / "summary.md").write_text("\n".join(lines) + "\n")


def write_figure(out: Path, root: Path, records: list[dict], title: str) -> None:
    """Source and target clouds of a few pairs (one per category), keypoints i drawn in colour i in both."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chosen, seen = [], set()
    for r in records:
        if r["category"] not in seen and r["n_keypoints"] > 0:
            chosen.append(r)
            seen.add(r["category"])
        if len(chosen) == FIGURE_PAIRS:
            break
    if not chosen:
        return
    fig = plt.figure(figsize=(8, 3.6 * len(chosen)))
    colours = plt.get_cmap("tab10")
    rng = np.random.default_rng(0)
    for row, r in enumerate(chosen):
        seq = _sequence(str(root / r["sequence"]))
        kps = (np.asarray(r["kp_source"]), np.asarray(r["kp_target"]))
        frames = (r["source"], r["target"])
        for col in range(2):
            ax = fig.add_subplot(len(chosen), 2, 2 * row + col + 1, projection="3d")
            pts, lab = seq["points"][frames[col]], seq["link_index"][frames[col]]
            idx = rng.choice(len(pts), size=min(FIGURE_POINTS, len(pts)), replace=False)
            moving = lab[idx] == seq["moving_link"]
            ax.scatter(*pts[idx][~moving].T, s=1, c="0.75", depthshade=False)
            ax.scatter(*pts[idx][moving].T, s=1, c="0.45", depthshade=False)
            for i, k in enumerate(kps[col]):
                ax.scatter(*k, s=60, color=colours(i % 10), edgecolors="k", depthshade=False)
            ax.set_title(
                f"{r['category']} {r['instance']} {'source' if col == 0 else 'target'} "
                f"(frame {frames[col]})" + (f"\nACKD {r['ackd']:.3f} m" if col else ""),
                fontsize=8,
            )
            ax.set_box_aspect(np.ptp(pts, axis=0) + 1e-3)
            ax.set_axis_off()
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "keypoints.png", dpi=90)
    plt.close(fig)


# ------------------------------------------------------------------------------------------------ driver
def check_data(root: Path, split: str, asset_root: str | None) -> None:
    """Refuse (``SystemExit``) sequences of another split or of other assets than ``asset_root`` (None: the bundled
    ones), as ``make_dataset`` recorded them in ``root/config.json``: scoring training instances as test data would
    report numbers on objects the detector was trained on, and real objects scored as bundled ones (or the reverse)
    would be filed under the wrong table."""
    path = root / "config.json"
    if not path.is_file():
        raise SystemExit(
            f"{root}: no config.json naming the split of its sequences (written by "
            f"`articulated-goal-make-dataset`); cannot check it is {split} data"
        )
    try:
        config = read_config(path)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    recorded = config.get("split")
    if recorded != split:
        raise SystemExit(
            f"{root} holds {recorded} sequences (its config.json), not {split}; pass the {split} "
            f"data folder with --data"
        )
    made_from = config.get("asset_root")
    if _resolved(made_from) != _resolved(asset_root):
        raise SystemExit(
            f"{root} holds sequences of {made_from or 'the bundled assets'} (its config.json), not of "
            f"{asset_root or 'the bundled assets'}; make them with `articulated-goal-make-dataset "
            f"--split {split}{f' --asset-root {asset_root}' if asset_root else ''} --out DIR` and "
            f"pass --data DIR"
        )


def _resolved(path: str | None) -> str | None:
    return None if path is None else str(Path(path).expanduser().resolve())


def split_selection(asset_root: str | None, split: str, requested: list[str] | None) -> tuple[str, list[str]]:
    """(the split the sequences of ``split`` were made as, the categories to score): ``holdout`` scores the
    held-out categories' val sequences; ``SystemExit`` for a category the split lacks."""
    data_split = HOLDOUT_DATA_SPLIT if split == HOLDOUT_SPLIT else split
    try:
        valid = split_categories(asset_root, data_split)
        if split == HOLDOUT_SPLIT:
            valid = tuple(c for c in valid if c in HOLDOUT_CATEGORIES)
        return data_split, check_categories(requested or list(valid), valid, f"split {split}")
    except ValueError as exc:
        raise SystemExit(str(exc)) from None


def pair_detector(args: argparse.Namespace, views: list[float] | None) -> KeypointDetector:
    """The detector the arguments name (``make_detector``), its keypoint count written back to
    ``args.num_keypoints`` (a Transporter's: its checkpoint's, which ``--num-keypoints`` may not contradict); what a
    checkpoint tells about itself is printed, with the resolution of the ``--data`` sequences where it differs."""
    detector = make_detector(
        args.detector, args.num_keypoints, args.seed, args.checkpoint, None if views is None else tuple(views)
    )
    # every detector has num_keypoints; the KeypointDetector protocol does not declare it
    args.num_keypoints = detector.num_keypoints  # type: ignore[attr-defined]
    settings = getattr(detector, "settings", None)
    if settings is not None:
        made = read_config(Path(args.data) / "config.json").get("camera_resolution")
        other = ""
        if made is not None and settings.resolution is not None and tuple(made) != settings.resolution:
            other = "; the sequences of --data are rendered at {}x{}".format(*made)
        path = detector.path  # type: ignore[attr-defined]  # a checkpoint's detector (it has settings) has one
        logger.info(f"checkpoint {path}: {settings.describe()}{other}")
    return detector


def run(args: argparse.Namespace) -> Path:
    root, out = Path(args.data), Path(args.out)
    data_split, categories = split_selection(args.asset_root, args.split, args.categories)
    check_data(root, data_split, args.asset_root)
    views = detector_views(args)
    detector = pair_detector(args, views)
    pairs = evaluation_pairs(root, categories, args.pairs_per_category, args.pair_seed)
    short = {c: sum(p.category == c for p in pairs) for c in categories}
    for c, n in short.items():
        if n < args.pairs_per_category:
            logger.warning(f"{c} has only {n} evaluation pairs in {root}")
    config = {
        "detector": args.detector,
        "checkpoint": args.checkpoint,
        "yaw_views": views,
        "split": args.split,
        "mask": args.mask,
        "num_keypoints": args.num_keypoints,
        "seed": args.seed,
        "pair_seed": args.pair_seed,
        "data": str(root),
        "categories": categories,
        "pairs_per_category": args.pairs_per_category,
        "asset_root": _resolved(args.asset_root),
        "assets": None if args.asset_root is None else instances_digest({p.sequence for p in pairs}),
    }
    prepare_folder(out, config, GUARDED, log="pairs.jsonl", schema=PAIR_RECORD)
    log = JsonlLog(out / "pairs.jsonl", config_digest(config, GUARDED), PAIR_RECORD)  # each record pins the config
    done = log.keys()
    todo = [p for p in pairs if p.key not in done]
    setting = "w/ mask" if args.mask else "w/o mask"
    logger.info(
        f"{args.detector} ({setting}) on {args.split}: {len(pairs)} pairs, {len(pairs) - len(todo)} already "
        f"done, {len(todo)} to run -> {out}"
    )
    t0 = time.perf_counter()
    with log:
        # the data folder as an absolute path: a Ray worker need not share this process's working directory
        for record in run_tasks(
            PairWorker(detector, root.resolve(), args.mask, args.seed),
            todo,
            args.workers,
            "pair",
            lambda r: {"category": r["category"], "ackd": f"{r['ackd']:.3f}"},
            args.executor,
            args.address,
            args.stall_timeout,
            args.connect_timeout,
        ):
            log.append(record)
    if todo:
        logger.info(f"ran {len(todo)} pairs in {time.perf_counter() - t0:.0f} s")
    keys = {p.key for p in pairs}
    records = [r for r in log.records() if r["key"] in keys]
    title = f"{args.detector} ({setting}), {args.split}, m = {args.num_keypoints}"
    write_summary(out, title, category_table(records, categories))
    write_figure(out, root, records, title)
    logger.info((out / "summary.md").read_text())
    return out


def add_pair_arguments(p: argparse.ArgumentParser, pairs_per_category: int, splits: tuple[str, ...] = SPLITS) -> None:
    """The arguments that pick a detector and the evaluation pairs, shared by the tools that score detections on
    the perception pairs (this one and ``eval/benchmark/run_articulation.py``, which also takes ``val`` to tune on)."""
    p.add_argument("--detector", required=True, choices=detector_names(), help="keypoint detector to evaluate")
    p.add_argument("--checkpoint", help="model checkpoint for the transporter detector")
    p.add_argument(
        "--yaw-views",
        type=parse_yaw_views,
        metavar="DEG[,DEG...]",
        help="the transporter detector's test-time views: yaw angles about the vertical whose keypoints "
        "are averaged (default: " + ",".join(f"{v:g}" for v in DEFAULT_YAW_VIEWS) + ", the network "
        "alone; --yaw-views=-45,0,45 is the best set measured, docs/results.md)",
    )
    p.add_argument(
        "--split",
        required=True,
        choices=splits,
        help="test split, val_novel (the novel categories to tune on), or holdout: the val sequences of "
        "the held-out train categories "
        f"({', '.join(HOLDOUT_CATEGORIES)}), for model selection",
    )
    p.add_argument("--categories", type=parse_list, help="comma-separated categories (default: all)")
    p.add_argument(
        "--pairs-per-category",
        type=count(high=10**4),
        default=pairs_per_category,
        help="evaluation pairs per category (default: %(default)s)",
    )
    p.add_argument(
        "--num-keypoints",
        type=positive_int,
        help="keypoints per cloud, m (default: the checkpoint's for the transporter detector, "
        f"{DEFAULT_NUM_KEYPOINTS} (the paper's) for the others)",
    )
    p.add_argument("--data", help="sequence folder (default: data/perception/<split>)")
    p.add_argument("--seed", type=int, default=0, help="seed of the detector's random draws (default: 0)")
    p.add_argument("--pair-seed", type=int, default=0, help="seed that selects the evaluation pairs (default: 0)")


def detector_views(args: argparse.Namespace) -> list[float] | None:
    """The yaw views the run's detector uses, for its config (None for a detector without views)."""
    if args.detector != "transporter":
        if args.yaw_views is not None:
            raise SystemExit(f"--yaw-views applies to --detector transporter, not {args.detector}")
        return None
    return list(args.yaw_views or DEFAULT_YAW_VIEWS)


def build_parser() -> argparse.ArgumentParser:
    p = command_parser(__doc__, "articulated-goal-perception")
    add_pair_arguments(p, DEFAULT_PAIRS_PER_CATEGORY)  # the paper's 100
    p.add_argument(
        "--mask",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="give the detector the ground-truth moving-part masks (default: --no-mask)",
    )
    p.add_argument(
        "--asset-root",
        help="the PartNet-Mobility tree the sequences of --data were made from "
        "(make_dataset's --asset-root; checked against their config.json) and "
        "whose categories are scored (default: the bundled assets)",
    )
    p.add_argument("--out", help="results folder (default: results/perception/<split>/<detector>[-mask])")
    p.add_argument("--workers", type=positive_int, default=1, help="parallel worker processes (default: %(default)s)")
    add_executor_arguments(p)
    return p


def main(argv: list[str] | None = None) -> None:
    args = parse_job_arguments(build_parser(), argv)
    args.data = args.data or f"data/perception/{args.split}"
    if args.out is None:
        suffix = "" if args.detector == "oracle" else ("-mask" if args.mask else "-nomask")
        args.out = f"results/perception/{args.split}/{args.detector}{suffix}"
    try:
        run(args)
    except (NotImplementedError, FileNotFoundError, WorkerDied, Interrupted) as exc:
        raise SystemExit(str(exc)) from exc
    except ValueError as exc:  # e.g. no Ray cluster at --address: one line, no traceback
        raise SystemExit(f"error: {exc}") from None


if __name__ == "__main__":
    main()
