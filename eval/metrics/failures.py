"""Why episodes fail: classify every episode of benchmark run folders and tabulate per policy and joint type.

    articulated-goal-failures results/benchmark/keypoint results/benchmark/keypoint+ --out results/failures

Each episode gets one class, tested in this order:

- ``success`` — strict success;
- ``never_held`` — no step held the target part (the suction went elsewhere or nowhere);
- ``overshoot`` — the joint ended past the goal, or ended worse than its best by ``WORSE_MARGIN`` (it passed the goal
  or moved away and did not recover);
- ``gave_up`` — the last ``STALL_STEPS`` steps changed nothing (the joint did not move);
- ``out_of_steps`` — still holding the target part and moving it when the step budget ran out;
- ``other`` — still acting when the budget ran out, but its last step did not hold the target part;
- ``unknown`` — what the record does not say (records without the per-step fields, written before
  ``eval/run_benchmark.py`` logged them, keep the classes their trajectory and step counts decide).

``stalled_end`` counts, whatever the class, the failed episodes whose last ``STALL_STEPS`` steps changed nothing.

Runs with ``--keypoint-diagnostics`` also get ``diagnostics.md`` / ``.csv``: per policy, per category and per class,
the in-episode keypoint errors (``eval/metrics/keypoint_diagnostics.py``) averaged over the episodes that recorded them
(``DIAGNOSTIC_COLUMNS``); records without them are left out of that table, not of the failure table.
"""

from __future__ import annotations

import csv
import itertools
import logging
from collections import Counter
from pathlib import Path

import numpy as np
from articulated_goal.common.cli import command_parser
from articulated_goal.common.progress import progress
from articulated_goal.envs.categories import ALL_CATEGORIES
from articulated_goal.envs.metrics import SUCCESS_THRESHOLD
from articulated_goal.eval.metrics.keypoint_diagnostics import MEDIAN_FIELDS
from articulated_goal.eval.metrics.summary import episode_key, read_episodes, unique_episodes

logger = logging.getLogger(__name__)

CLASSES = ("success", "never_held", "overshoot", "gave_up", "out_of_steps", "other", "unknown")
STALL_STEPS = 4  # how far back "the last steps changed nothing" looks
STALL_PROGRESS = 0.01  # |Δ progress| (fraction of the start-to-goal distance) below which a step moved nothing
WORSE_MARGIN = 0.05  # ended this much (normalized distance) above its best: it moved away and did not recover


def _stalled(changes: list[float]) -> bool:
    tail = changes[-STALL_STEPS:]
    return len(tail) == STALL_STEPS and all(abs(c) < STALL_PROGRESS for c in tail)


def classify(record: dict) -> tuple[str, bool]:
    """(class, stalled at the end) of one episode record of ``episodes.jsonl``."""
    if record.get("success"):
        return "success", False
    steps = record.get("per_step")
    trajectory = record.get("trajectory")
    if steps:
        progress = [0.0] + [s["progress"] for s in steps]
        changes = [b - a for a, b in itertools.pairwise(progress)]
        distances = [abs(1 - p) for p in progress]  # the signed one is not clipped at d0
    elif trajectory:  # older records: the unsigned normalized distance (flat below the start: clipped at 1)
        changes = [b - a for a, b in itertools.pairwise(trajectory)]
        distances = trajectory
    else:
        return "unknown", False
    stalled = _stalled(changes)
    held = any(s["on_target"] for s in steps) if steps else record.get("on_target_steps", 1) > 0
    if not held:
        return "never_held", stalled
    past_goal = bool(steps) and progress[-1] > 1 + SUCCESS_THRESHOLD
    if past_goal or distances[-1] > min(distances) + WORSE_MARGIN:
        return "overshoot", stalled
    if stalled:
        return "gave_up", stalled
    if steps:
        return ("out_of_steps" if steps[-1]["on_target"] else "other"), stalled
    return "unknown", stalled


def policy_episodes_once(records: list[dict]) -> list[dict]:
    """Each episode of each policy once (:func:`eval.metrics.summary.unique_episodes`)."""
    return unique_episodes(records, lambda r: f"{r.get('policy', '?')} {episode_key(r)}", repeats=True)


def failure_table(records: list[dict]) -> list[dict]:
    """Rows (policy, joint type incl. "all") with the episode count per class and ``stalled_end``. Each episode of a
    policy counts once: an identical copy (a record or folder given twice) is dropped, two different records of one
    episode raise ``ValueError`` (:func:`eval.metrics.summary.unique_episodes`)."""
    records = policy_episodes_once(records)
    counts: dict[tuple[str, str], Counter] = {}
    for r in progress(records, unit="ep", desc="classifying", disable=len(records) < 1000):
        cls, stalled = classify(r)
        for joint in (r.get("joint_type", "unknown"), "all"):
            c = counts.setdefault((r.get("policy", "?"), joint), Counter())
            c[cls] += 1
            c["episodes"] += 1
            c["stalled_end"] += stalled
    policies = list(dict.fromkeys(p for p, _ in counts))
    rows = []
    for policy in policies:
        joints = sorted(j for p, j in counts if p == policy and j != "all") + ["all"]
        for joint in joints:
            c = counts[(policy, joint)]
            rows.append(
                {
                    "policy": policy,
                    "joint_type": joint,
                    "episodes": c["episodes"],
                    **{k: c[k] for k in CLASSES},
                    "stalled_end": c["stalled_end"],
                }
            )
    return rows


def table_markdown(rows: list[dict]) -> str:
    header = ["policy", "joint type", "episodes", *CLASSES, "stalled_end"]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for r in rows:
        joint = f"**{r['joint_type']}**" if r["joint_type"] == "all" else r["joint_type"]
        lines.append(
            f"| {r['policy']} | {joint} | {r['episodes']} | "
            + " | ".join(str(r[k]) for k in (*CLASSES, "stalled_end"))
            + " |"
        )
    return "\n".join(lines) + "\n"


# (column, episode field of ``keypoint_diagnostics``): episodes' means averaged, their median ratios' median taken
DIAGNOSTIC_COLUMNS = (
    ("ACKD", "ackd"),
    ("ADD", "add"),
    ("following", "following"),
    ("chosen error", "chosen_error"),
    ("direction error °", "flow_direction_error_deg"),
    ("flow away", "flow_away"),
    ("length ratio", "flow_length_ratio"),
    ("drag length ratio", "drag_length_ratio"),
)


def diagnostics_table(records: list[dict]) -> list[dict]:
    """Rows (policy, ``by`` = "category", "class" or "all", ``group``) with the episodes that recorded keypoint
    diagnostics and, per ``DIAGNOSTIC_COLUMNS`` field, the mean of the episodes' values (median for the length
    ratios, as per episode); None where no episode has the field. No rows when no record has diagnostics."""
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for r in records:
        diagnostics = r.get("keypoint_diagnostics")
        if not diagnostics:
            continue
        policy = r.get("policy", "?")
        for by, group in (("category", r.get("category", "?")), ("class", classify(r)[0]), ("all", "all")):
            groups.setdefault((policy, by, group), []).append(diagnostics)
    rank = {**{c: i for i, c in enumerate(ALL_CATEGORIES)}, **{c: i for i, c in enumerate(CLASSES)}}
    policies = list(dict.fromkeys(p for p, _, _ in groups))
    rows = []
    for key in sorted(
        groups,
        key=lambda k: (policies.index(k[0]), ("category", "class", "all").index(k[1]), rank.get(k[2], len(rank)), k[2]),
    ):
        found = groups[key]
        row = {"policy": key[0], "by": key[1], "group": key[2], "episodes": len(found)}
        for _, field in DIAGNOSTIC_COLUMNS:
            values = [d[field] for d in found if d.get(field) is not None]
            reduce = np.median if field in MEDIAN_FIELDS else np.mean
            row[field] = float(reduce(values)) if values else None
        rows.append(row)
    return rows


def diagnostics_markdown(rows: list[dict]) -> str:
    header = ["policy", "by", "group", "episodes", *(name for name, _ in DIAGNOSTIC_COLUMNS)]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for r in rows:
        cells = [
            "—" if r[f] is None else f"{r[f]:.3f}" if "deg" not in f else f"{r[f]:.1f}" for _, f in DIAGNOSTIC_COLUMNS
        ]
        group = f"**{r['group']}**" if r["by"] == "all" else r["group"]
        lines.append(f"| {r['policy']} | {r['by']} | {group} | {r['episodes']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_diagnostics(records: list[dict], dest: Path) -> list[dict]:
    """``diagnostics.md`` and ``diagnostics.csv`` of :func:`diagnostics_table` in ``dest``, when there are rows."""
    rows = diagnostics_table(records)
    for stale in (dest / "diagnostics.md", dest / "diagnostics.csv"):  # of an earlier run into ``dest``
        stale.unlink(missing_ok=True)
    if rows:
        (dest / "diagnostics.md").write_text(diagnostics_markdown(rows))
        with open(dest / "diagnostics.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    return rows


def write_failures(run_dirs: list[str], out: str | Path) -> list[dict]:
    """Classify the episodes of ``run_dirs``; write ``failures.md`` and ``failures.csv`` to ``out``."""
    records = []
    for folder in run_dirs:
        found = read_episodes(folder)
        if not found:
            raise SystemExit(f"{folder}: no episodes.jsonl records")
        records += found
    records = policy_episodes_once(records)  # for the diagnostics as for the failure table
    rows = failure_table(records)
    dest = Path(out)
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "failures.md").write_text(table_markdown(rows))
    with open(dest / "failures.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    write_diagnostics(records, dest)
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = command_parser(__doc__, "articulated-goal-failures")
    parser.add_argument("runs", nargs="+", help="run folders written by eval/run_benchmark.py")
    parser.add_argument("--out", default="results/failures", help="output folder (default: %(default)s)")
    args = parser.parse_args(argv)
    try:
        rows = write_failures(args.runs, args.out)
    except ValueError as exc:  # one line, no traceback
        raise SystemExit(f"error: {exc}") from None
    logger.info(table_markdown(rows))
    logger.info(f"wrote {Path(args.out) / 'failures.md'}, {Path(args.out) / 'failures.csv'}")
    diagnostics = Path(args.out) / "diagnostics.md"
    if diagnostics.is_file():
        logger.info(diagnostics.read_text())
        logger.info(f"wrote {diagnostics}, {diagnostics.with_suffix('.csv')}")


if __name__ == "__main__":
    main()
