"""Why episodes fail: classify every episode of benchmark run folders and tabulate per policy and joint type.

    python eval/failures.py results/benchmark/keypoint results/benchmark/keypoint+ --out results/failures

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
"""
from __future__ import annotations

import argparse
import csv
import sys
from collections import Counter
from pathlib import Path

from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from envs.metrics import SUCCESS_THRESHOLD  # noqa: E402
from eval.summary import episode_key, read_episodes, unique_episodes  # noqa: E402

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
        changes = [b - a for a, b in zip(progress, progress[1:])]
    elif trajectory:  # older records: the unsigned normalized distance (flat below the start: clipped at 1)
        changes = [b - a for a, b in zip(trajectory, trajectory[1:])]
    else:
        return "unknown", False
    stalled = _stalled(changes)
    held = any(s["on_target"] for s in steps) if steps else record.get("on_target_steps", 1) > 0
    if not held:
        return "never_held", stalled
    distances = [abs(1 - p) for p in progress] if steps else trajectory  # the signed one is not clipped at d0
    past_goal = bool(steps) and progress[-1] > 1 + SUCCESS_THRESHOLD
    if past_goal or distances[-1] > min(distances) + WORSE_MARGIN:
        return "overshoot", stalled
    if stalled:
        return "gave_up", stalled
    if steps:
        return ("out_of_steps" if steps[-1]["on_target"] else "other"), stalled
    return "unknown", stalled


def failure_table(records: list[dict]) -> list[dict]:
    """Rows (policy, joint type incl. "all") with the episode count per class and ``stalled_end``. Each episode of a
    policy counts once: an identical copy (a record or folder given twice) is dropped, two different records of one
    episode raise ``ValueError`` (:func:`eval.summary.unique_episodes`)."""
    records = unique_episodes(records, lambda r: f"{r.get('policy', '?')} {episode_key(r)}", repeats=True)
    counts: dict[tuple[str, str], Counter] = {}
    for r in tqdm(records, unit="ep", desc="classifying", disable=len(records) < 1000):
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
            rows.append({"policy": policy, "joint_type": joint, "episodes": c["episodes"],
                         **{k: c[k] for k in CLASSES}, "stalled_end": c["stalled_end"]})
    return rows


def table_markdown(rows: list[dict]) -> str:
    header = ["policy", "joint type", "episodes", *CLASSES, "stalled_end"]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for r in rows:
        joint = f"**{r['joint_type']}**" if r["joint_type"] == "all" else r["joint_type"]
        lines.append(f"| {r['policy']} | {joint} | {r['episodes']} | "
                     + " | ".join(str(r[k]) for k in (*CLASSES, "stalled_end")) + " |")
    return "\n".join(lines) + "\n"


def write_failures(run_dirs: list[str], out: str | Path) -> list[dict]:
    """Classify the episodes of ``run_dirs``; write ``failures.md`` and ``failures.csv`` to ``out``."""
    records = []
    for folder in run_dirs:
        found = read_episodes(folder)
        if not found:
            raise SystemExit(f"{folder}: no episodes.jsonl records")
        records += found
    rows = failure_table(records)
    dest = Path(out)
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "failures.md").write_text(table_markdown(rows))
    with open(dest / "failures.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("runs", nargs="+", help="run folders written by eval/run_benchmark.py")
    parser.add_argument("--out", default="results/failures", help="output folder (default: %(default)s)")
    args = parser.parse_args(argv)
    try:
        rows = write_failures(args.runs, args.out)
    except ValueError as exc:  # one line, no traceback
        raise SystemExit(f"error: {exc}") from None
    print(table_markdown(rows))
    print(f"wrote {Path(args.out) / 'failures.md'}, {Path(args.out) / 'failures.csv'}")


if __name__ == "__main__":
    main()
