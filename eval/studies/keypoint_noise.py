"""The error-to-success curve: the keypoint policies on ground-truth keypoints with controlled errors.

Each (policy, corruption level) is one resumable ``eval/run_benchmark.py`` run folder, ``OUT/<policy>@<level>``
(e.g. ``results/keypoint_noise/oracle-kp@sigma=0.02``), run with ``--keypoint-diagnostics`` on the same benchmark
episodes for every level. The corruptions (``baselines/detectors/corrupted.py``): isotropic noise of σ metres on
both clouds' keypoints (``--sigmas``; σ = 0 is the exact oracle every series starts from), and correspondence
errors, a fraction of the keypoints swapped in pairs (``--swaps``) or dropped for random surface points
(``--drops``). The plot gives strict and paper-rule success of each policy (``oracle-kp``: the paper's rules,
``oracle-kp+``: ``keypoint+``) on train and test categories against the in-episode ACKD the level produced (the
mean over episodes of ``keypoint_diagnostics.ackd``, ``eval/metrics/keypoint_diagnostics.py``); ``--mark RUN_DIR``
places a run of any keypoint policy recorded with ``--keypoint-diagnostics`` (the shipped Transporter's ``keypoint``) on
it.

    articulated-goal-keypoint-noise --workers 2                       # the sweep: 20 episodes per category
    articulated-goal-keypoint-noise --mark results/benchmark/keypoint-diag   # ... with the Transporter marked
    articulated-goal-keypoint-noise --sigmas 0,0.04 --swaps "" --drops "" --split test_unseen \\
        --categories Door,Box --episodes-per-category 1 --resolution 320x240 --out /tmp/kn --plot /tmp/kn.png
    articulated-goal-keypoint-noise --point-source mesh --out results/keypoint_noise_mesh   # the mesh source

Writes ``OUT/sweep.md`` (the markdown table it prints), ``OUT/sweep.json`` and the plot (``--plot``, default
``OUT/keypoint_noise.png``; the README's figure is ``--plot docs/keypoint_noise.png``).
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING

from articulated_goal.baselines.detectors.corrupted import Corruption
from articulated_goal.common.cli import (
    CommandParser,
    add_camera_resolution_argument,
    command_parser,
    parse_list,
    positive_int,
)
from articulated_goal.envs.point_source import add_point_source_argument
from articulated_goal.eval.benchmark.config import SPLIT_GROUPS, SPLITS, benchmark_splits
from articulated_goal.eval.benchmark.registry import CORRUPTIBLE
from articulated_goal.eval.benchmark.run_benchmark import episode_tasks, run_benchmark, task_key
from articulated_goal.eval.metrics.failures import DIAGNOSTIC_COLUMNS, diagnostics_table
from articulated_goal.eval.metrics.summary import (
    GROUPS,
    SUCCESS_RULES,
    category_group,
    read_episodes,
    run_policy,
    split_rates,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes

logger = logging.getLogger(__name__)

DEFAULT_POLICIES = CORRUPTIBLE  # the paper's rules and keypoint+, on ground-truth keypoints
DEFAULT_SIGMAS = (0.0, 0.01, 0.02, 0.03, 0.05, 0.08)  # m; ACKD ≈ 4σ/√π: 0 to 0.18, the Transporter's pair ACKD 0.11
DEFAULT_SWAPS = (0.33, 0.67)  # of m = 6 keypoints: one and two pairs on average
DEFAULT_DROPS = (0.33, 0.67)
PAPER_SUCCESS = {"train": 0.87, "test": 0.83}  # the paper's manipulation success (docs/paper_notes.md §7)


def parse_values(text: str) -> list[float]:
    """``"0,0.01"`` → [0.0, 0.01]; ``""`` → [] (no level of that kind)."""
    if not text.strip():
        return []
    try:
        return [float(v) for v in parse_list(text)]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"a comma-separated list of numbers, got {text!r}") from exc


def sweep_levels(sigmas: list[float], swaps: list[float], drops: list[float]) -> list[tuple[str, Corruption]]:
    """(kind, corruption) of every level, each once: ``noise`` per σ, ``swap`` and ``drop`` per fraction (without
    noise); ``ValueError`` for a value no corruption takes (a negative σ, a fraction outside [0, 1])."""
    levels = [("noise", Corruption(sigma=s)) for s in sigmas]
    levels += [("swap", Corruption(swap=f)) for f in swaps] + [("drop", Corruption(drop=f)) for f in drops]
    seen, out = set(), []
    for kind, corruption in levels:
        if corruption not in seen:
            seen.add(corruption)
            out.append((kind, corruption))
    if not out:
        raise ValueError("no corruption level: give --sigmas, --swaps or --drops")
    return out


def run_row(records: list[dict], policy: str, kind: str, label: str) -> dict:
    """One point of the curve per group of categories (train, test): the episodes' keypoint errors (the row of all
    episodes of ``eval.metrics.failures.diagnostics_table``, None for a group without episodes) and success rates with
    their 95% intervals (``eval.metrics.summary.split_rates``)."""
    if not any(r.get("keypoint_diagnostics") for r in records):
        raise ValueError(f"{policy} {label}: no episode has keypoint diagnostics (run with --keypoint-diagnostics)")
    groups = split_rates(records)
    for group, row in groups.items():
        members = [r for r in records if category_group(r["category"]) == group]
        summary = [d for d in diagnostics_table(members) if d["by"] == "all"]
        row.update({field: summary[0][field] if summary else None for _, field in DIAGNOSTIC_COLUMNS})
    return {"policy": policy, "kind": kind, "corruption": label, "episodes": len(records), "groups": groups}


def asked_records(folder: Path, asked: set[str]) -> list[dict]:
    """The records of ``folder`` among the episodes ``asked`` (a folder may hold more, of a larger run)."""
    return [r for r in read_episodes(folder) if r["key"] in asked]


def mark_row(run_dir: str, asked: set[str]) -> dict:
    """A run of any keypoint policy with diagnostics, as a point of the curve, on the sweep's episodes it has."""
    folder = Path(run_dir)
    records = asked_records(folder, asked)
    if not records:
        raise ValueError(f"{run_dir}: none of the sweep's {len(asked)} episodes (same --seed, splits, categories?)")
    if len(records) < len(asked):
        logger.info(f"note: {run_dir} holds {len(records)} of the sweep's {len(asked)} episodes; marked on those")
    return run_row(records, run_policy(folder), "mark", folder.name)


def _cell(value: float | None, digits: int = 3) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def sweep_table(rows: list[dict]) -> str:
    """Markdown: per point and group of categories, the in-episode errors and the success rates."""
    header = [
        "policy",
        "corruption",
        "categories",
        "episodes",
        *(name for name, _ in DIAGNOSTIC_COLUMNS),
        *(f"{title} success" for _, title in SUCCESS_RULES),
    ]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for r in rows:
        corruption = r["corruption"] if r["kind"] != "mark" else f"**{r['corruption']}** (marked)"
        for group in GROUPS:
            g = r["groups"][group]
            if not g["episodes"]:
                continue
            errors = [_cell(g[f], 1 if f.endswith("_deg") else 3) for _, f in DIAGNOSTIC_COLUMNS]
            rates = [f"{g[key][0]:.2f} [{g[key][1][0]:.2f}, {g[key][1][1]:.2f}]" for key, _ in SUCCESS_RULES]
            lines.append(
                f"| {r['policy']} | {corruption} | {group} | {g['episodes']} | " + " | ".join(errors + rates) + " |"
            )
    return "\n".join(lines) + "\n"


def _plot_policy_lines(
    ax: Axes, rows: list[dict], policies: list[str], colours: dict[str, str], group: str, key: str
) -> None:
    """One line per policy and kind of corruption, each through the exact oracle's σ = 0 point."""
    styles = {"noise": ("-", "o"), "swap": ("--", "s"), "drop": (":", "^")}
    for policy in policies:
        exact = [r for r in rows if r["policy"] == policy and r["corruption"] == "sigma=0"]
        for kind, (line, marker) in styles.items():
            series = [r for r in rows if r["policy"] == policy and r["kind"] == kind and r not in exact]
            if not series and not (kind == "noise" and exact):
                continue
            points = sorted(
                (r["groups"][group] for r in exact + series if r["groups"][group]["episodes"]),
                key=lambda p: p["ackd"],
            )
            ax.plot(
                [p["ackd"] for p in points],
                [p[key][0] for p in points],
                line,
                marker=marker,
                color=colours.get(policy, "k"),
                label=f"{policy}, {kind}",
            )


def _plot_marks(ax: Axes, rows: list[dict], group: str, key: str) -> None:
    """The marked runs as black stars, each named by its policy."""
    for r in rows:
        point = r["groups"][group]
        if r["kind"] == "mark" and point["episodes"]:
            ax.plot([point["ackd"]], [point[key][0]], "*", color="k", markersize=14)
            ax.annotate(
                r["policy"],
                (point["ackd"], point[key][0]),
                textcoords="offset points",
                xytext=(6, -12),
                fontsize=8,
            )


def _label_panel(ax: Axes, title: str, group: str, bottom: bool, left: bool) -> None:
    """The paper's success as a reference line, the panel's title and grid; axis labels on the bottom and left."""
    ax.axhline(PAPER_SUCCESS[group], color="0.5", linewidth=1, linestyle="-.")
    ax.text(
        0.0,
        PAPER_SUCCESS[group],
        f" paper {PAPER_SUCCESS[group]:.2f}",
        va="bottom",
        fontsize=8,
        color="0.4",
        transform=ax.get_yaxis_transform(),
    )
    ax.set_title(f"{title} success, {group} categories", fontsize=10)
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    if bottom:
        ax.set_xlabel("in-episode ACKD (m)")
    if left:
        ax.set_ylabel("success rate")


def plot_curve(rows: list[dict], path: str | Path) -> Path:
    """Success (rows: strict, paper rule) against in-episode ACKD, per group of categories (columns), one line
    per policy and kind of corruption (each through the exact oracle's σ = 0 point), marked runs as stars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    groups = [g for g in GROUPS if any(r["groups"][g]["episodes"] for r in rows)]
    fig, axes = plt.subplots(
        len(SUCCESS_RULES), len(groups), figsize=(5.2 * len(groups), 7.5), squeeze=False, sharex=True, sharey=True
    )
    policies = list(dict.fromkeys(r["policy"] for r in rows if r["kind"] != "mark"))
    colours = dict(zip(policies, ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")))
    for i, (key, title) in enumerate(SUCCESS_RULES):
        for j, group in enumerate(groups):
            _plot_policy_lines(axes[i][j], rows, policies, colours, group, key)
            _plot_marks(axes[i][j], rows, group, key)
            _label_panel(axes[i][j], title, group, bottom=i == len(SUCCESS_RULES) - 1, left=j == 0)
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def sweep(
    policies: list[str],
    levels: list[tuple[str, Corruption]],
    *,
    split: str = "paper",
    categories: list[str] | None = None,
    episodes_per_category: int = 20,
    seed: int = 0,
    workers: int = 1,
    out: str | Path = "results/keypoint_noise",
    camera_resolution: tuple[int, int] | None = None,
    asset_root: str | None = None,
    point_source: str = "render",
) -> tuple[list[dict], set[str]]:
    """Run (or resume) every (policy, level) folder, with the env's ``point_source`` (each folder's config.json
    records it, as ``eval/run_benchmark.py`` does); returns the curve's rows and the keys of its episodes."""
    out = Path(out)
    tasks = episode_tasks(benchmark_splits(split, asset_root), categories, episodes_per_category)
    asked = {task_key(*t) for t in tasks}
    rows = []
    for policy in policies:
        for kind, corruption in levels:
            name = f"{policy}@{corruption.label()}"
            folder = out / name
            run_benchmark(
                name,
                split=split,
                categories=categories,
                episodes_per_category=episodes_per_category,
                seed=seed,
                workers=workers,
                out=folder,
                camera_resolution=camera_resolution,
                asset_root=asset_root,
                keypoint_diagnostics=True,
                point_source=point_source,
            )
            rows.append(run_row(asked_records(folder, asked), policy, kind, corruption.label()))
    return rows, asked


def _add_level_arguments(p: CommandParser) -> None:
    """The corruption levels of the sweep and the policies they corrupt."""
    p.add_argument(
        "--sigmas",
        type=parse_values,
        default=list(DEFAULT_SIGMAS),
        help="noise levels σ, metres per coordinate (default: %(default)s)",
    )
    p.add_argument(
        "--swaps",
        type=parse_values,
        default=list(DEFAULT_SWAPS),
        help='fractions of keypoints swapped in pairs (default: %(default)s; "" for none)',
    )
    p.add_argument(
        "--drops",
        type=parse_values,
        default=list(DEFAULT_DROPS),
        help="fractions of keypoints replaced by random surface points (default: %(default)s)",
    )
    p.add_argument(
        "--policies",
        type=parse_list,
        default=list(DEFAULT_POLICIES),
        help="ground-truth keypoint policies to corrupt (default: %(default)s)",
    )


def _add_episode_arguments(p: CommandParser) -> None:
    """The benchmark episodes every level runs on, and how many workers run them."""
    p.add_argument(
        "--split",
        default="paper",
        choices=[*SPLITS, *SPLIT_GROUPS],
        help="episode split (default: %(default)s = test_seen and test_unseen; all adds test_novel)",
    )
    p.add_argument("--categories", type=parse_list, help="comma-separated categories (default: all)")
    p.add_argument(
        "--episodes-per-category",
        type=positive_int,
        default=20,
        help="episodes per category, the same for every level (default: %(default)s)",
    )
    p.add_argument("--seed", type=int, default=0, help="benchmark seed (default: %(default)s)")
    p.add_argument("--workers", type=positive_int, default=1, help="worker processes (default: %(default)s)")


def _add_env_arguments(p: CommandParser) -> None:
    """The env the episodes run in: its camera, its assets, its point source."""
    add_camera_resolution_argument(p, "override the env's camera resolution, WxH")
    p.add_argument("--asset-root", help="PartNet-Mobility tree for the env (default: the bundled assets)")
    add_point_source_argument(p)


def _add_output_arguments(p: CommandParser) -> None:
    """The runs to mark on the curve, and where the results and the figure go."""
    p.add_argument(
        "--mark",
        action="append",
        default=[],
        metavar="RUN_DIR",
        help="a benchmark run folder with --keypoint-diagnostics to place on the curve (repeatable)",
    )
    p.add_argument("--out", default="results/keypoint_noise", help="results folder (default: %(default)s)")
    p.add_argument("--plot", help="the figure (default: OUT/keypoint_noise.png)")


def build_parser() -> argparse.ArgumentParser:
    p = command_parser(__doc__, "articulated-goal-keypoint-noise")
    _add_level_arguments(p)
    _add_episode_arguments(p)
    _add_env_arguments(p)
    _add_output_arguments(p)
    return p


def main(argv: list[str] | None = None) -> None:
    p = build_parser()
    args = p.parse_args(argv)
    for policy in args.policies:
        if policy not in CORRUPTIBLE:
            p.error(f"--policies: {policy!r} takes no corruption; valid: {', '.join(CORRUPTIBLE)}")
    for run_dir in args.mark:
        if not (Path(run_dir) / "episodes.jsonl").is_file():
            p.error(f"--mark {run_dir}: not a benchmark run folder (no episodes.jsonl)")
    try:
        levels = sweep_levels(args.sigmas, args.swaps, args.drops)
        rows, asked = sweep(
            args.policies,
            levels,
            split=args.split,
            categories=args.categories,
            episodes_per_category=args.episodes_per_category,
            seed=args.seed,
            workers=args.workers,
            out=args.out,
            camera_resolution=args.camera_resolution,
            asset_root=args.asset_root,
            point_source=args.point_source,
        )
        rows += [mark_row(run_dir, asked) for run_dir in args.mark]
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    out = Path(args.out)
    table = sweep_table(rows)
    (out / "sweep.md").write_text(table)
    (out / "sweep.json").write_text(json.dumps(rows, indent=1))
    figure = plot_curve(rows, args.plot or out / "keypoint_noise.png")
    logger.info(table)
    logger.info(f"wrote {out / 'sweep.md'}, {out / 'sweep.json'}, {figure}")


if __name__ == "__main__":
    main()
