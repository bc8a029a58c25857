"""One table across policies, in the layout of the paper's manipulation table, plus a bar chart.

    articulated-goal-compare results/benchmark/oracle results/benchmark/keypoint --out results/comparison

Rows are policies, columns categories (train categories, their mean, test categories, their mean, novel categories,
their mean); one block for
strict success rate, one for strict normalized distance, one for the paper-rule normalized distance.
"""
from __future__ import annotations

import csv
from pathlib import Path

from articulated_goal.envs.cli import command_parser
from articulated_goal.eval.summary import GROUPS, read_episodes, run_policy, summarize

METRICS = (("success_rate", "Success rate ↑"), ("normalized_distance", "Normalized distance ↓"),
           ("normalized_distance_paper", "Normalized distance, paper rule ↓"))


def compare(folders: list[str], out: str) -> Path:
    runs = {}
    for folder in folders:
        rows = summarize(read_episodes(folder))
        if not rows:
            raise SystemExit(f"{folder}: no episodes.jsonl records")
        runs[run_policy(folder)] = {r["category"]: r for r in rows}
    present = set().union(*(set(v) for v in runs.values()))
    groups = {c: row["group"] for rows in runs.values() for c, row in rows.items()}
    columns = [c for group in GROUPS
               for c in [c for c in groups if groups[c] == group] + [f"Mean {group}"] if c in present]
    dest = Path(out)
    dest.mkdir(parents=True, exist_ok=True)
    lines, csv_rows = [], []
    for key, title in METRICS:
        lines += [f"### {title}", "", "| policy | " + " | ".join(columns) + " |",
                  "|---" * (len(columns) + 1) + "|"]
        for policy, rows in runs.items():
            values = [rows[c][key] if c in rows else None for c in columns]
            lines.append(f"| {policy} | " + " | ".join("–" if v is None else f"{v:.2f}" for v in values) + " |")
            csv_rows.append({"metric": key, "policy": policy, **{c: v for c, v in zip(columns, values)}})
        lines.append("")
    episodes = {p: rows.get("Mean all", {}).get("episodes") for p, rows in runs.items()}
    lines.append("Episodes per policy: " + ", ".join(f"{p} {n}" for p, n in episodes.items()) + ".")
    (dest / "comparison.md").write_text("\n".join(lines) + "\n")
    with open(dest / "comparison.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["metric", "policy", *columns])
        writer.writeheader()
        writer.writerows(csv_rows)
    _bar_chart(runs, columns, dest / "comparison.png")
    print("\n".join(lines))
    print(f"wrote {dest / 'comparison.md'}, {dest / 'comparison.csv'}, {dest / 'comparison.png'}")
    return dest


def _bar_chart(runs: dict, columns: list[str], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(2, 1, figsize=(max(8.0, 0.6 * len(columns) + 2), 7), sharex=True)
    x = np.arange(len(columns))
    width = 0.8 / len(runs)
    palette = plt.get_cmap("tab20")  # its strong colours first, then the light ones: distinct for up to 20 runs
    colours = [palette(i) for i in (*range(0, 20, 2), *range(1, 20, 2))]
    for k, (policy, rows) in enumerate(runs.items()):
        for ax, key in zip(axes, ("success_rate", "normalized_distance")):
            vals = [rows[c][key] if c in rows else np.nan for c in columns]
            ax.bar(x + (k - (len(runs) - 1) / 2) * width, vals, width, label=policy, color=colours[k % 20])
    axes[0].set_ylabel("success rate ↑")
    axes[1].set_ylabel("normalized distance ↓")
    axes[0].legend(ncol=min(6, len(runs)), fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0))
    axes[1].set_xticks(x, columns, rotation=60, ha="right", fontsize=8)
    for ax in axes:
        ax.set_ylim(0, 1.05)
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = command_parser(__doc__, "articulated-goal-compare")
    parser.add_argument("runs", nargs="+", help="run folders written by eval/run_benchmark.py")
    parser.add_argument("--out", default="results/comparison", help="output folder (default: %(default)s)")
    args = parser.parse_args(argv)
    compare(args.runs, args.out)


if __name__ == "__main__":
    main()
