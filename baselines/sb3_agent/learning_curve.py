"""Learning curves of SB3 runs from their monitor files: success rate and progress per episode over env steps.

    articulated-goal-learning-curve runs/sb3_ppo runs/sb3_ppo_state --out docs/sb3_learning_curve.png \
        --labels "PPO on point clouds" "PPO on the privileged state"
"""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

import numpy as np
from articulated_goal.common.cli import command_parser

logger = logging.getLogger(__name__)

WINDOW = 100  # episodes in the rolling mean


def read_monitor(run: str | Path) -> dict[str, np.ndarray]:
    """Episodes of a run in time order, from all ``monitor-*.monitor.csv`` segments of resumed runs: steps
    (cumulative), return, success, and time (s since the first segment started).

    SB3's ``Monitor`` format: a ``#{json}`` line with the segment's ``t_start`` (Unix time), a header, one row per
    episode with ``r`` (return), ``l`` (length), ``t`` (s since ``t_start``) and the info keywords (``success``).
    """
    files = sorted(Path(run).glob("*monitor.csv"))
    if not files:
        raise FileNotFoundError(f"{run}: no monitor-*.monitor.csv files (not an SB3 training run folder?)")
    segments = []
    for path in files:
        with path.open(newline="") as f:
            first = f.readline()
            if not first.startswith("#"):
                raise ValueError(f"{path}: not an SB3 monitor file (no '#{{...}}' first line)")
            t_start = float(json.loads(first[1:])["t_start"])
            segments.append((t_start, list(csv.DictReader(f))))
    t0 = min(t for t, _ in segments)
    rows = sorted(
        ((t - t0 + float(row["t"]), row) for t, episodes in segments for row in episodes), key=lambda item: item[0]
    )
    lengths = np.array([int(row["l"]) for _, row in rows], int)
    success = [row.get("success") in ("True", "1", "1.0") for _, row in rows]
    return {
        "steps": np.cumsum(lengths),
        "return": np.array([float(row["r"]) for _, row in rows]),
        "success": np.array(success, float),
        "time": np.array([t for t, _ in rows], float),
    }


def rolling(x: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Means over each full window of ``window`` consecutive episodes (len(x) - window + 1 values)."""
    c = np.cumsum(np.insert(np.asarray(x, float), 0, 0.0))
    return (c[window:] - c[:-window]) / window


def plot(runs: list[str], out: str | Path, labels: list[str] | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for run, label in zip(runs, labels or [Path(r).name for r in runs]):
        m = read_monitor(run)
        window = min(WINDOW, len(m["steps"]))
        axes[0].plot(m["steps"][window - 1 :], rolling(m["success"], window), label=label)
        axes[1].plot(m["steps"][window - 1 :], rolling(m["return"], window), label=label)
    axes[0].set_ylabel(f"training success rate ({WINDOW}-episode mean)")
    axes[1].set_ylabel("episode return = 1 − d_T/d_0")
    for ax in axes:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> None:
    p = command_parser(__doc__, "articulated-goal-learning-curve")
    p.add_argument("runs", nargs="+", help="SB3 run folders (written by baselines.sb3_agent.train)")
    p.add_argument("--labels", nargs="+", help="legend labels, one per run (default: the folder names)")
    p.add_argument("--out", default="results/sb3_learning_curve.png", help="PNG path (default: %(default)s)")
    args = p.parse_args(argv)
    logger.info(plot(args.runs, args.out, args.labels))


if __name__ == "__main__":
    main()
