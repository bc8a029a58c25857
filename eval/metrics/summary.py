"""Per-category summaries of benchmark episodes, with 95% confidence intervals, and cross-policy comparisons.

Success rates get Wilson score intervals; mean normalized distances get a seeded percentile bootstrap (so the same
episodes always give the same table); both from ``scipy.stats``. Train/test means are plain means over the evaluated
categories (the authors' code divided by the total category count instead: docs/paper_notes.md §5.7).
"""

from __future__ import annotations

import csv
from collections import defaultdict
from collections.abc import Callable, Hashable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
from articulated_goal.common.jobs import RecordSchema, read_config, read_jsonl
from articulated_goal.envs.categories import ALL_CATEGORIES, TEST_CATEGORIES, TRAIN_CATEGORIES
from scipy import stats

CONFIDENCE = 0.95
# Categories the models trained on (test_seen episodes), the paper's test categories, and the novel ones with any
# category outside every group (docs/design.md §3.12).
GROUPS = ("train", "test", "novel")
SUCCESS_RULES = (("success", "strict"), ("success_paper", "paper rule"))  # record field, name in tables
BOOTSTRAP_SAMPLES = 2000
# The record of one benchmark episode, as eval/run_benchmark.py writes it to episodes.jsonl, and as every reader of
# episodes (the summaries, failures, compare, --merge) takes it through read_episodes: here, below both. Records of
# before a field was logged lack it (per_step, group, unobservable_draws), so only what each reader needs is required;
# every field a reader counts has its kind checked ("success": "no" is not a success).
EPISODE_RECORD = RecordSchema(
    "episode record",
    required={"split": str, "category": str, "index": int, "success": bool},
    optional={
        "normalized_distance": float,
        "success_paper": bool,
        "normalized_distance_paper": float,
        "steps": int,
        "max_steps": int,
        "wall_s": float,
        "policy": str,
        "joint_type": str,
        "group": str,
        "unobservable_draws": int,
        "attached_steps": int,
        "on_target_steps": int,
        "trajectory": list,
        "per_step": list,
        "spec": dict,
        "d0": float,
        "distance": float,
        "keypoint_diagnostics": dict,
    },
)


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """The 95% Wilson score interval of a success rate (``scipy.stats.binomtest``); NaNs for no episodes."""
    if n == 0:
        return (float("nan"), float("nan"))
    ci = stats.binomtest(int(successes), int(n)).proportion_ci(CONFIDENCE, method="wilson")
    return (float(ci.low), float(ci.high))


def bootstrap_interval(values: list[float], seed: int = 0) -> tuple[float, float]:
    """The 95% percentile-bootstrap interval of a mean, seeded (``scipy.stats.bootstrap``); one value is its own
    interval, no values give NaNs."""
    if len(values) < 2:  # scipy needs two observations
        return (float(values[0]), float(values[0])) if values else (float("nan"), float("nan"))
    res = stats.bootstrap(
        (np.asarray(values, dtype=float),),
        np.mean,
        n_resamples=BOOTSTRAP_SAMPLES,
        confidence_level=CONFIDENCE,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return (float(res.confidence_interval.low), float(res.confidence_interval.high))


def category_group(category: str) -> str:
    """``"train"`` for a train category, ``"test"`` for a paper test category, ``"novel"`` for any other."""
    return "train" if category in TRAIN_CATEGORIES else "test" if category in TEST_CATEGORIES else "novel"


def split_rates(records: list[dict]) -> dict:
    """Per group of categories (:data:`GROUPS`): episodes, each success rate with its Wilson interval, and the mean
    wall time per episode (NaNs for a group without episodes)."""
    out = {}
    for group in GROUPS:
        eps = [r for r in records if category_group(r["category"]) == group]
        row: dict[str, Any] = {
            "episodes": len(eps),
            "wall_s_per_episode": float(np.mean([r["wall_s"] for r in eps])) if eps else float("nan"),
        }
        for key, _ in SUCCESS_RULES:
            k = sum(bool(r[key]) for r in eps)
            row[key] = (k / len(eps) if eps else float("nan"), wilson_interval(k, len(eps)))
        out[group] = row
    return out


def run_policy(folder: str | Path) -> str:
    """The policy a benchmark run folder holds (its ``config.json``), else the folder's name."""
    config = Path(folder) / "config.json"
    return read_config(config)["policy"] if config.is_file() else Path(folder).name


def read_episodes(path: str | Path) -> list[dict]:
    """Episode records of a run folder's ``episodes.jsonl``, each an :data:`EPISODE_RECORD` (a torn or malformed
    last line from a kill is ignored; such a line before it is a ``ValueError`` naming it)."""
    path = Path(path)
    return read_jsonl(path / "episodes.jsonl" if path.is_dir() else path, EPISODE_RECORD)


def episode_key(record: dict) -> str:
    """The key of an episode record (``split/category/index``; records of before the key field get it built)."""
    return record.get("key", f"{record.get('split')}/{record['category']}/{record['index']}")


def unique_episodes(
    records: Iterable[dict], key: Callable[[dict], Hashable] = episode_key, repeats: bool = False
) -> list[dict]:
    """``records`` with each episode (``key``) once, in order. An episode recorded twice raises ``ValueError``
    naming it: counting it twice would narrow the intervals below what the data supports (two runs writing into one
    folder did that before run folders were locked). With ``repeats``, a record identical to the first of its
    episode (a folder or log named twice) is dropped instead, and only two different records are refused."""
    first: dict[Hashable, dict] = {}
    for r in records:
        k = key(r)
        if k not in first:
            first[k] = r
        elif not (repeats and first[k] == r):
            what = "with two different records" if repeats else "more than once in the records"
            raise ValueError(f"episode {k} appears {what}; a table would count it twice (two runs into one folder?)")
    return list(first.values())


def summarize(records: list[dict]) -> list[dict]:
    """One row per category (benchmark order), then mean rows over train, test, novel and all categories (a record's
    ``group`` decides where it has one: UMPNet's split for its official episodes); an episode that appears twice is
    refused (:func:`unique_episodes`)."""
    records = unique_episodes(records)
    by_cat: dict[str, list[dict]] = defaultdict(list)
    for r in records:
        by_cat[r["category"]].append(r)
    order = [c for c in ALL_CATEGORIES if c in by_cat] + sorted(c for c in by_cat if c not in ALL_CATEGORIES)
    rows = []
    for cat in order:
        eps = sorted(by_cat[cat], key=lambda r: r["index"])
        succ = [bool(r["success"]) for r in eps]
        nd = [float(r["normalized_distance"]) for r in eps]
        ndp = [float(r["normalized_distance_paper"]) for r in eps]
        rows.append(
            {
                "category": cat,
                "group": eps[0].get("group", category_group(cat)),
                "episodes": len(eps),
                "success_rate": float(np.mean(succ)),
                "success_ci": wilson_interval(sum(succ), len(succ)),
                "success_rate_paper": float(np.mean([bool(r["success_paper"]) for r in eps])),
                "normalized_distance": float(np.mean(nd)),
                "normalized_distance_ci": bootstrap_interval(nd),
                "normalized_distance_paper": float(np.mean(ndp)),
                "normalized_distance_paper_ci": bootstrap_interval(ndp),
                "steps": float(np.mean([r["steps"] for r in eps])),
                "wall_s": float(np.sum([r["wall_s"] for r in eps])),
                "unobservable_draws": int(sum(r.get("unobservable_draws", 0) for r in eps)),
            }
        )
    per_category = list(rows)
    for name, group in (("Mean train", "train"), ("Mean test", "test"), ("Mean novel", "novel"), ("Mean all", None)):
        sel = [r for r in per_category if group is None or r["group"] == group]
        if not sel:
            continue
        rows.append(
            {
                "category": name,
                "group": "mean",
                "episodes": sum(r["episodes"] for r in sel),
                **{
                    k: float(np.mean([r[k] for r in sel]))
                    for k in (
                        "success_rate",
                        "success_rate_paper",
                        "normalized_distance",
                        "normalized_distance_paper",
                        "steps",
                    )
                },
                "wall_s": float(np.sum([r["wall_s"] for r in sel])),
                "unobservable_draws": int(sum(r["unobservable_draws"] for r in sel)),
            }
        )
    return rows


def _ci(row: dict, key: str) -> str:
    ci = row.get(key)
    return f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else ""


def summary_markdown(rows: list[dict], title: str) -> str:
    lines = [
        f"## {title}",
        "",
        (
            "| category | episodes | success ↑ (95% CI) | success, paper rule ↑ | norm. dist. ↓ (95% CI) | "
            "norm. dist., paper rule ↓ | steps | wall s |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        name = f"**{r['category']}**" if r["group"] == "mean" else r["category"]
        lines.append(
            f"| {name} | {r['episodes']} | {r['success_rate']:.2f}{_ci(r, 'success_ci')} | "
            f"{r['success_rate_paper']:.2f} | {r['normalized_distance']:.3f}"
            f"{_ci(r, 'normalized_distance_ci')} | {r['normalized_distance_paper']:.3f} | "
            f"{r['steps']:.1f} | {r['wall_s']:.0f} |"
        )
    dropped = [
        f"{r['category']} {r['unobservable_draws']}" for r in rows if r["group"] != "mean" and r["unobservable_draws"]
    ]
    if dropped:
        lines += [
            "",
            "Draws dropped because their goal was not observable, each replaced by the next draw "
            "(docs/design.md §3.12): " + ", ".join(dropped) + ".",
        ]
    return "\n".join(lines) + "\n"


def write_summary(run_dir: str | Path, title: str, keys: set[str] | None = None, note: str | None = None) -> list[dict]:
    """Write ``summary.md`` (with ``note`` below the table) and ``summary.csv`` of a run folder (only the episodes of
    ``keys`` when given: what the command asked for); return the rows."""
    run_dir = Path(run_dir)
    records = read_episodes(run_dir)
    rows = summarize(records if keys is None else [r for r in records if r["key"] in keys])
    (run_dir / "summary.md").write_text(summary_markdown(rows, title) + ("" if note is None else f"\n{note}\n"))
    fields = [
        "category",
        "group",
        "episodes",
        "success_rate",
        "success_lo",
        "success_hi",
        "success_rate_paper",
        "normalized_distance",
        "nd_lo",
        "nd_hi",
        "normalized_distance_paper",
        "steps",
        "wall_s",
        "unobservable_draws",
    ]
    with open(run_dir / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for r in rows:
            s_ci = r.get("success_ci", (None, None))
            n_ci = r.get("normalized_distance_ci", (None, None))
            w.writerow(
                {
                    **{k: r[k] for k in fields if k in r},
                    "success_lo": s_ci[0],
                    "success_hi": s_ci[1],
                    "nd_lo": n_ci[0],
                    "nd_hi": n_ci[1],
                }
            )
    return rows
