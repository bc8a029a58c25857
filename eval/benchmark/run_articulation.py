"""Joint estimation from keypoints: type, axis and axis position of the moving joint, read off a detector's keypoints
on the perception benchmark's pairs and scored against the simulator's joints.

    articulated-goal-articulation --detector transporter --split test_seen --pairs-per-category 20
    articulated-goal-articulation --detector oracle --split test_unseen --out results/articulation/x
    articulated-goal-articulation --detector transporter --split val   # the split to tune an estimator on
    articulated-goal-articulation --detector iss --split test_unseen --workers 2

Each pair of ``eval.metrics.perception_pairs`` (sequences of ``--data``, default ``data/perception/<split>``, written by
``articulated-goal-make-dataset``) gets the detector's keypoints on both clouds (as ``eval/benchmark/run_perception.py``
finds them) and the joints ``baselines.joint_estimation`` reads from them (``ESTIMATORS``: the Kabsch fit of all
keypoints, the consensus fit, the upright prior), the joint read off the keypoints and the clouds' differing points
together (``baselines.joint_from_points.estimate_joint_with_difference``), and, beside them, the joint that baseline
fits to the raw goal-difference points without keypoints, with and without the upright prior, and with it and the slide
test; all are scored by ``eval.metrics.articulation``, and where the keypoints stand against the true motion
(``eval.metrics.articulation.keypoint_sources``) is recorded. Pairs are appended to ``OUT/pairs.jsonl`` as they finish
(an interrupted run resumes); ``OUT/summary.md`` holds per category and per split: type accuracy, median axis error
(degrees) and median axis position error (cm, revolute pairs estimated revolute), pooled over the split's pairs in
the mean row; then the keypoints' error sources per category, and the axis error against the correspondence error
over the motion.
"""

from __future__ import annotations

import argparse
import itertools
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
from articulated_goal.baselines.joint_estimation import JointEstimate, estimate_joint, estimate_joint_ransac
from articulated_goal.baselines.joint_from_points import estimate_joint_from_difference, estimate_joint_with_difference
from articulated_goal.common.cli import command_parser, positive_int
from articulated_goal.common.executor import Worker
from articulated_goal.common.jobs import JsonlLog, RecordSchema, config_digest, prepare_folder, run_tasks
from articulated_goal.eval.benchmark.run_perception import (
    SPLITS,
    _sequence,
    add_pair_arguments,
    check_data,
    detector_views,
    evaluate_pair,
    pair_detector,
    split_selection,
)
from articulated_goal.eval.metrics.articulation import joint_errors, keypoint_sources, true_joint
from articulated_goal.eval.metrics.perception_pairs import EvalPair, evaluation_pairs
from articulated_goal.policies.base import KeypointDetector

logger = logging.getLogger(__name__)

DEFAULT_PAIRS_PER_CATEGORY = 20
GUARDED = ("detector", "checkpoint", "yaw_views", "split", "num_keypoints", "seed", "pair_seed", "data", "estimators")
KEYPOINT_ESTIMATORS: dict[str, Callable[[np.ndarray, np.ndarray], JointEstimate]] = {
    "keypoints": estimate_joint,
    "keypoints_ransac": estimate_joint_ransac,
    "keypoints_upright": partial(estimate_joint, upright=True),
}
CLOUD_ESTIMATORS = {"keypoints_difference": estimate_joint_with_difference}  # keypoints and clouds
BASELINES = ("goal_difference", "goal_difference_upright", "goal_difference_landing")  # the raw points, no keypoints
ESTIMATORS = (*KEYPOINT_ESTIMATORS, *CLOUD_ESTIMATORS, *BASELINES)
LABELS = {
    "keypoints": "keypoints",
    "keypoints_ransac": "consensus",
    "keypoints_upright": "upright prior",
    "keypoints_difference": "keypoints + goal diff.",
    "goal_difference": "goal diff.",
    "goal_difference_upright": "goal diff. + upright",
    "goal_difference_landing": "goal diff. + landing",
}
ESTIMATOR_CELLS = (("type_acc", ".2f"), ("axis_deg", ".1f"), ("position_cm", ".1f"))  # summary.md's columns
NOISE_BINS = (0.0, 0.5, 1.0, np.inf)  # correspondence error over true displacement (the keypoints' medians)
SPLIT_CHOICES = ("val", *SPLITS)  # val: the split to tune an estimator on (never a test split)
# The record of one pair in this driver's pairs.jsonl (PairJointWorker): each estimator's errors, or null for a pair
# with too few keypoints to estimate from.
ARTICULATION_RECORD = RecordSchema(
    "articulation pair record",
    required={"category": str, "true_amount": float, **dict.fromkeys(ESTIMATORS, (dict, None))},
    optional={
        "joint_type": str,
        "fraction_change": float,
        "ackd": float,
        "sources": (dict, None),
        "goal_difference_s": float,
    },
)


@dataclass
class ArticulationWorker(Worker):
    """Scores both joint estimates of pairs with one detector (built by the driver)."""

    detector: KeypointDetector
    root: Path
    seed: int

    def __call__(self, pair: EvalPair) -> dict:
        perception = evaluate_pair(self.detector, self.root, pair, False, self.seed)
        seq = _sequence(str(self.root / pair.sequence))
        truth = true_joint(seq, pair.source, pair.target)
        kp_a, kp_b = np.asarray(perception["kp_source"]), np.asarray(perception["kp_target"])
        record = {k: perception[k] for k in ("key", "category", "instance", "joint_type", "fraction_change", "ackd")}
        record["true_amount"] = truth.amount
        enough = len(kp_a) >= 3
        pc_a, pc_b = seq["points"][pair.source], seq["points"][pair.target]
        for name, estimator in KEYPOINT_ESTIMATORS.items():
            record[name] = joint_errors(estimator(kp_a, kp_b), truth) if enough else None
        for name, cloud_estimator in CLOUD_ESTIMATORS.items():
            record[name] = joint_errors(cloud_estimator(kp_a, kp_b, pc_a, pc_b), truth) if enough else None
        record["sources"] = keypoint_sources(seq, pair.source, pair.target, kp_a, kp_b) if len(kp_a) else None
        t0 = time.perf_counter()
        record["goal_difference"] = joint_errors(estimate_joint_from_difference(pc_a, pc_b), truth)
        record["goal_difference_s"] = time.perf_counter() - t0
        record["goal_difference_upright"] = joint_errors(
            estimate_joint_from_difference(pc_a, pc_b, upright=True), truth
        )
        record["goal_difference_landing"] = joint_errors(
            estimate_joint_from_difference(pc_a, pc_b, upright=True, landing=True), truth
        )
        return record


def per_category_rows(row: Callable[[str, list[dict]], dict], records: list[dict], categories: list[str]) -> list[dict]:
    """``row(category, its records)`` for each of ``categories`` with records, then ``row("All pairs", records)``."""
    rows = [
        row(c, [r for r in records if r["category"] == c])
        for c in categories
        if any(r["category"] == c for r in records)
    ]
    return rows + [row("All pairs", records)] if records else rows


def summary_rows(records: list[dict], categories: list[str]) -> list[dict]:
    """Per category with pairs, then the split's pooled row: per estimator type accuracy, median axis error (deg) and
    median axis position error (cm). A pair with fewer than three keypoints counts as a wrong type and a 90° axis."""

    def row(name: str, rs: list[dict]) -> dict:
        out = {"category": name, "pairs": len(rs)}
        for est in ESTIMATORS:
            scores = [r[est] for r in rs]
            out[f"{est}_type_acc"] = float(np.mean([bool(s and s["type_correct"]) for s in scores]))
            out[f"{est}_axis_deg"] = float(np.median([s["axis_error_deg"] if s else 90.0 for s in scores]))
            pos = [s["axis_position_error_m"] for s in scores if s and s["axis_position_error_m"] is not None]
            out[f"{est}_position_cm"] = float(np.median(pos)) * 100 if pos else float("nan")
        return out

    return per_category_rows(row, records, categories)


def source_rows(records: list[dict], categories: list[str]) -> list[dict]:
    """Per category with pairs, then pooled: the mean keypoints on the part, following its motion, still and wrong
    (``eval.metrics.articulation.keypoint_sources``), the medians of the correspondence error and the true displacement
    (cm) and of the true motion (rad or m)."""

    def row(name: str, rs: list[dict]) -> dict:
        ss = [r["sources"] for r in rs if r.get("sources")]
        out = {"category": name, "pairs": len(rs), "amount": float(np.median([r["true_amount"] for r in rs]))}
        for k in ("on_part", "following", "still", "wrong"):
            out[k] = float(np.mean([s[k] for s in ss])) if ss else float("nan")
        for k in ("correspondence_error_m", "true_displacement_m"):
            out[k] = float(np.median([s[k] for s in ss])) * 100 if ss else float("nan")
        return out

    return per_category_rows(row, records, categories)


def noise_rows(records: list[dict]) -> list[dict]:
    """The pooled pairs binned by ``NOISE_BINS`` of correspondence error over true displacement: per bin the pairs,
    and per keypoint estimator the type accuracy and median axis error."""
    rows = []
    for low, high in itertools.pairwise(NOISE_BINS):
        rs = [
            r
            for r in records
            if r.get("sources")
            and low <= r["sources"]["correspondence_error_m"] / max(r["sources"]["true_displacement_m"], 1e-9) < high
        ]
        out = {"bin": f"{low:g}–{high:g}" if np.isfinite(high) else f"≥ {low:g}", "pairs": len(rs)}
        for est in KEYPOINT_ESTIMATORS:
            scores = [r[est] for r in rs]
            out[f"{est}_type_acc"] = (
                float(np.mean([bool(s and s["type_correct"]) for s in scores])) if rs else float("nan")
            )
            out[f"{est}_axis_deg"] = (
                float(np.median([s["axis_error_deg"] if s else 90.0 for s in scores])) if rs else float("nan")
            )
        rows.append(out)
    return rows


def _markdown_table(header: list[str], rows: list[list]) -> list[str]:
    """The lines of a markdown table: the header, its separator and a line of cells per row."""
    return [
        "| " + " | ".join(header) + " |",
        "|---" * len(header) + "|",
        *("| " + " | ".join(map(str, r)) + " |" for r in rows),
    ]


def _estimator_table(rows: list[dict], title: str) -> list[str]:
    """The title, the legend of the estimators and their type accuracy and axis errors per category."""
    header = ["category", "pairs"]
    header += [f"{column} ({LABELS[e]})" for e in ESTIMATORS for column in ("type acc.", "axis °", "axis cm")]
    cells = [
        [
            f"**{r['category']}**" if r["category"] == "All pairs" else r["category"],
            r["pairs"],
            *(f"{r[f'{e}_{field}']:{digits}}" for e in ESTIMATORS for field, digits in ESTIMATOR_CELLS),
        ]
        for r in rows
    ]
    return [
        f"# {title}",
        "",
        (
            "Type accuracy ↑, median axis error ↓ (degrees), median axis position error ↓ (cm, "
            "revolute pairs estimated revolute); keypoints = the Kabsch fit of this detector's keypoints, "
            "consensus = the same on the keypoints one rigid motion agrees with, upright prior = axes snapped "
            "to vertical or horizontal; keypoints + goal diff. = prismatic if a slide lands the differing points "
            "on their goal pose (or a level slide what the cameras could see of them, with no turn), revolute if "
            "none comes near, else the type from the turn of the keypoints and "
            "of the differing points, then the motion of that type fitted to the differing points; goal diff. = "
            "ICP on the raw differing points (no keypoints), + upright = with the same prior, + landing = "
            "upright and typed by the slide first, as keypoints + goal diff. is."
        ),
        "",
        *_markdown_table(header, cells),
    ]


def _sources_table(sources: list[dict]) -> list[str]:
    """Where the keypoints stand: on the moving part, following it, still or wrong, per category."""
    header = ["category", "pairs", "on part", "following", "still", "wrong"]
    header += ["corr. error cm", "displacement cm", "motion"]
    fields = ("on_part", "following", "still", "wrong", "correspondence_error_m", "true_displacement_m")
    cells = [[r["category"], r["pairs"], *(f"{r[f]:.1f}" for f in fields), f"{r['amount']:.2f}"] for r in sources]
    return [
        "",
        "## Where the keypoints stand",
        "",
        (
            "Mean keypoints per pair on the moving part, following "
            "its true motion (within 3 cm), still (moved < 3 cm) and wrong (neither); medians of the "
            "correspondence error and of the true displacement (cm) and of the true motion (rad or m)."
        ),
        "",
        *_markdown_table(header, cells),
    ]


def _noise_table(noise: list[dict]) -> list[str]:
    """The keypoint estimators' type accuracy and axis error per bin of correspondence error over motion."""
    header = ["error / displacement", "pairs"]
    header += [f"{column} ({LABELS[e]})" for e in KEYPOINT_ESTIMATORS for column in ("type acc.", "axis °")]
    cells = [
        [
            r["bin"],
            r["pairs"],
            *(f"{r[f'{e}_{field}']:{digits}}" for e in KEYPOINT_ESTIMATORS for field, digits in ESTIMATOR_CELLS[:2]),
        ]
        for r in noise
    ]
    return ["", "## Axis error against correspondence error over motion", "", *_markdown_table(header, cells)]


def summary_markdown(
    rows: list[dict], title: str, sources: list[dict] | None = None, noise: list[dict] | None = None
) -> str:
    """summary.md: the estimators per category, then where the keypoints stand and the error bins, when given."""
    lines = _estimator_table(rows, title)
    if sources:
        lines += _sources_table(sources)
    if noise:
        lines += _noise_table(noise)
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> Path:
    root, out = Path(args.data), Path(args.out)
    data_split, categories = split_selection(None, args.split, args.categories)
    check_data(root, data_split, None)
    views = detector_views(args)
    detector = pair_detector(args, views)
    pairs = evaluation_pairs(root, categories, args.pairs_per_category, args.pair_seed)
    config = {
        "detector": args.detector,
        "checkpoint": args.checkpoint,
        "yaw_views": views,
        "split": args.split,
        "num_keypoints": args.num_keypoints,
        "seed": args.seed,
        "pair_seed": args.pair_seed,
        "data": str(root),
        "estimators": list(ESTIMATORS),
        "categories": categories,
        "pairs_per_category": args.pairs_per_category,
    }
    prepare_folder(out, config, GUARDED, log="pairs.jsonl", schema=ARTICULATION_RECORD)
    log = JsonlLog(out / "pairs.jsonl", config_digest(config, GUARDED), ARTICULATION_RECORD)  # pins the config
    done = log.keys()
    todo = [p for p in pairs if p.key not in done]
    logger.info(
        f"joint estimation, {args.detector} keypoints on {args.split}: {len(pairs)} pairs, "
        f"{len(pairs) - len(todo)} already done -> {out}"
    )
    with log:
        for record in run_tasks(
            ArticulationWorker(detector, root.resolve(), args.seed),
            todo,
            args.workers,
            "pair",
            lambda r: {"category": r["category"]},
        ):
            log.append(record)
    keys = {p.key for p in pairs}
    records = [r for r in log.records() if r["key"] in keys]
    (out / "summary.md").write_text(
        summary_markdown(
            summary_rows(records, categories),
            f"Joint estimation: {args.detector} keypoints, {args.split}",
            source_rows(records, categories),
            noise_rows(records),
        )
    )
    logger.info((out / "summary.md").read_text())
    return out


def build_parser() -> argparse.ArgumentParser:
    p = command_parser(__doc__, "articulated-goal-articulation")
    add_pair_arguments(p, DEFAULT_PAIRS_PER_CATEGORY, SPLIT_CHOICES)
    p.add_argument("--out", help="results folder (default: results/articulation/<split>/<detector>)")
    p.add_argument("--workers", type=positive_int, default=1, help="parallel worker processes (default: %(default)s)")
    return p


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    args.data = args.data or f"data/perception/{args.split}"
    args.out = args.out or f"results/articulation/{args.split}/{args.detector}"
    try:
        run(args)
    except (FileNotFoundError, ValueError) as exc:  # no sequences where --data points, a contradicting flag
        raise SystemExit(f"error: {exc}") from None


if __name__ == "__main__":
    main()
