"""Training curves of a Transporter run: training and validation loss, and validation ACKD of its snapshots.

    articulated-goal-plot-training runs/transporter_cpu2 --snapshots runs/transporter_cpu2_snapshots \\
        --val-data data/perception/val data/perception/real_val --out docs/transporter_training.png

The losses come from the run's ``log.csv`` (``transporter.train``). ACKD (paper §4.3) is measured on fixed pairs of
the validation sequences (``eval.metrics.perception_pairs``, no mask) for every checkpoint ``*.pt`` under
``--snapshots`` (e.g. ``step_<k>.pt`` files kept during training) plus the run's ``last.pt``; each checkpoint's figures
are cached in ``results/plot_training/<figure name>.json``, so a rerun only scores new snapshots.
"""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

import numpy as np
from articulated_goal.common.cli import command_parser, count
from articulated_goal.common.progress import progress
from articulated_goal.eval.benchmark.run_perception import evaluate_pair
from articulated_goal.eval.metrics.perception_pairs import evaluation_pairs
from articulated_goal.transporter.checkpoint import read_checkpoint
from articulated_goal.transporter.detector import TransporterDetector
from articulated_goal.transporter.sequences import list_sequences

logger = logging.getLogger(__name__)


def read_log(run: Path) -> dict[str, list[dict]]:
    """The run's logged rows by split (``train``, ``val``, and ``holdout`` for a leave-categories-out run), numbers
    as floats."""
    rows: dict[str, list[dict]] = {"train": [], "val": []}
    with open(run / "log.csv", newline="") as f:
        for row in csv.DictReader(f):
            rows.setdefault(row["split"], []).append(
                {k: float(v) for k, v in row.items() if k != "split" and v not in ("", None)}
            )
    return rows


def snapshot_ackd(path: Path, roots: list[Path], pairs_per_category: int) -> dict:
    """Mean validation ACKD over the categories of ``roots`` for one checkpoint, and its step."""
    detector = TransporterDetector.from_checkpoint(path, device="cpu")
    per_category: dict[str, list[float]] = {}
    for root in roots:
        categories = sorted({p.parent.name for p in list_sequences(root)})
        for pair in evaluation_pairs(root, categories, pairs_per_category):
            record = evaluate_pair(detector, root, pair, use_mask=False, seed=0)
            per_category.setdefault(f"{root.name}/{pair.category}", []).append(record["ackd"])
    means = {k: float(np.mean(v)) for k, v in per_category.items()}
    return {
        "step": int(read_checkpoint(path)["meta"]["step"]),
        "ackd": float(np.mean(list(means.values()))),
        "per_category": means,
    }


def plot(log: dict[str, list[dict]], scores: list[dict], out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_loss, ax_ackd) = plt.subplots(1, 2, figsize=(11, 4))
    train = log["train"]
    ax_loss.plot([r["step"] for r in train], [r["loss"] for r in train], lw=0.8, alpha=0.7, label="training loss")
    ax_loss.plot([r["step"] for r in log["val"]], [r["loss"] for r in log["val"]], "o-", label="validation loss")
    ax_loss.set_xlabel("optimizer step")
    ax_loss.set_ylabel("loss (Eq. 8)")
    ax_loss.legend()
    ax_loss.grid(alpha=0.3)
    scores = sorted(scores, key=lambda s: s["step"])
    ax_ackd.plot([s["step"] for s in scores], [s["ackd"] for s in scores], "o-", color="tab:green")
    ax_ackd.set_xlabel("optimizer step")
    ax_ackd.set_ylabel("validation ACKD (m), no mask")
    ax_ackd.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    p = command_parser(__doc__, "articulated-goal-plot-training")
    p.add_argument("run", type=Path, help="run folder of transporter.train (log.csv, last.pt)")
    p.add_argument("--snapshots", type=Path, help="folder of checkpoints saved during the run (default: none)")
    p.add_argument("--val-data", type=Path, nargs="+", required=True, help="validation sequence folders")
    p.add_argument(
        "--pairs-per-category", type=count(high=10**4), default=20, help="validation pairs per category (default: 20)"
    )
    p.add_argument(
        "--out", type=Path, default=Path("results/transporter_training.png"), help="figure path (default: %(default)s)"
    )
    args = p.parse_args(argv)
    checkpoints = sorted(args.snapshots.glob("*.pt")) if args.snapshots else []
    if (args.run / "last.pt").is_file():
        checkpoints.append(args.run / "last.pt")
    cache_path = Path("results/plot_training") / f"{args.out.stem}.json"
    cache = json.loads(cache_path.read_text()) if cache_path.is_file() else {}
    for path in progress(checkpoints, desc="validation ACKD", unit="checkpoint"):
        key = f"{path.resolve()}:{path.stat().st_mtime_ns}"
        if key not in cache:
            cache[key] = snapshot_ackd(path, args.val_data, args.pairs_per_category)
            cache_path.parent.mkdir(parents=True, exist_ok=True)
            cache_path.write_text(json.dumps(cache, indent=1))
    scores = list({s["step"]: s for s in cache.values()}.values())
    plot(read_log(args.run), scores, args.out, f"Transporter training ({args.run.name})")
    best = min(scores, key=lambda s: s["ackd"]) if scores else None
    logger.info(
        f"wrote {args.out}" + (f"; best validation ACKD {best['ackd']:.3f} at step {best['step']}" if best else "")
    )


if __name__ == "__main__":
    main()
