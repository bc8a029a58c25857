"""One table across policies, in the layout of the paper's manipulation table, plus a bar chart.

    articulated-goal-compare results/benchmark/oracle results/benchmark/keypoint --out results/comparison

Rows are runs, one per folder (labelled by the folder's name, or ``--label``, with the policy beside it when they
differ), columns categories (train categories, their mean, test categories, their mean, novel categories, their
mean); one block for strict success rate, one for strict normalized distance, one for the paper-rule normalized
distance. Runs of different episode sets, asset trees or env settings are compared all the same, with a warning
that names what differs.
"""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

from articulated_goal.common.cli import command_parser, parse_list
from articulated_goal.common.jobs import read_config
from articulated_goal.eval.metrics.summary import GROUPS, episode_key, read_episodes, run_policy, summarize

logger = logging.getLogger(__name__)

METRICS = (
    ("success_rate", "Success rate ↑"),
    ("normalized_distance", "Normalized distance ↓"),
    ("normalized_distance_paper", "Normalized distance, paper rule ↓"),
)


def run_labels(folders: list[str], labels: list[str] | None = None) -> list[str]:
    """One row label per run folder: ``labels`` if given (one each), else the folder's name, with its parent's
    name before it where two folders share a name; ``SystemExit`` for a label given twice or a wrong count."""
    if labels is not None:
        if len(labels) != len(folders) or len(set(labels)) != len(labels):
            raise SystemExit(f"error: --label needs one distinct label per run folder ({len(folders)}), got {labels}")
        bases = names = list(labels)
    else:
        paths = [Path(f).resolve() for f in folders]
        bases = [p.name for p in paths]
        names = [f"{p.parent.name}/{p.name}" if bases.count(p.name) > 1 else p.name for p in paths]
    policies = [run_policy(folder) for folder in folders]
    return [name if policy == base else f"{name} ({policy})" for name, base, policy in zip(names, bases, policies)]


def differences(folders: list[str], labels: list[str]) -> list[str]:
    """Warnings, one per way the runs differ that makes their rows unlike: the episodes they hold, the asset tree,
    the env settings (camera resolution) of their ``config.json``."""
    configs = {}
    for folder, label in zip(folders, labels):
        path = Path(folder) / "config.json"
        configs[label] = read_config(path) if path.is_file() else {}
    warnings = []
    for key, what in (("asset_root", "asset trees"), ("env_kwargs", "env settings"), ("protocol", "protocols")):
        seen = {label: c.get(key) for label, c in configs.items()}
        if len({json.dumps(v, sort_keys=True) for v in seen.values()}) > 1:
            warnings.append(
                f"the runs differ in {what}: " + "; ".join(f"{label}: {value}" for label, value in seen.items())
            )
    keys = {label: {episode_key(r) for r in read_episodes(folder)} for folder, label in zip(folders, labels)}
    common = set.intersection(*keys.values())
    if any(k != common for k in keys.values()):
        warnings.append(
            "the runs hold different episodes ("
            + ", ".join(f"{label} {len(k)}" for label, k in keys.items())
            + f", {len(common)} in all of them): their rows are "
            "of unlike episode sets"
        )
    return warnings


def compare(folders: list[str], out: str, labels: list[str] | None = None) -> Path:
    labels = run_labels(folders, labels)
    runs = {}
    for folder, label in zip(folders, labels):
        records = read_episodes(folder)
        rows = summarize(records)
        logger.debug(f"{folder}: {len(records)} episodes in {len(rows)} rows")
        if not rows:
            raise SystemExit(f"{folder}: no episodes.jsonl records")
        runs[label] = {r["category"]: r for r in rows}
    for warning in differences(folders, labels):
        logger.warning(warning)
    present = set().union(*(set(v) for v in runs.values()))
    groups = {c: row["group"] for rows in runs.values() for c, row in rows.items()}
    columns = [
        c for group in GROUPS for c in [c for c in groups if groups[c] == group] + [f"Mean {group}"] if c in present
    ]
    dest = Path(out)
    dest.mkdir(parents=True, exist_ok=True)
    lines, csv_rows = [], []
    for key, title in METRICS:
        lines += [f"### {title}", "", "| run | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
        for label, by_category in runs.items():
            values = [by_category[c][key] if c in by_category else None for c in columns]
            lines.append(f"| {label} | " + " | ".join("–" if v is None else f"{v:.2f}" for v in values) + " |")
            csv_rows.append({"metric": key, "run": label, **dict(zip(columns, values))})
        lines.append("")
    episodes = {p: rows.get("Mean all", {}).get("episodes") for p, rows in runs.items()}
    lines.append("Episodes per run: " + ", ".join(f"{p} {n}" for p, n in episodes.items()) + ".")
    (dest / "comparison.md").write_text("\n".join(lines) + "\n")
    with open(dest / "comparison.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["metric", "run", *columns])
        writer.writeheader()
        writer.writerows(csv_rows)
    _bar_chart(runs, columns, dest / "comparison.png")
    logger.info("\n".join(lines))
    logger.info(f"wrote {dest / 'comparison.md'}, {dest / 'comparison.csv'}, {dest / 'comparison.png'}")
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
    parser.add_argument("runs", nargs="+", help="run folders written by articulated-goal-benchmark")
    parser.add_argument("--out", default="results/comparison", help="output folder (default: %(default)s)")
    parser.add_argument(
        "--label", type=parse_list, help="comma-separated row labels, one per run folder (default: the folders' names)"
    )
    args = parser.parse_args(argv)
    compare(args.runs, args.out, args.label)


if __name__ == "__main__":
    main()
