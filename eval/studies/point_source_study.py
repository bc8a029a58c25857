"""The point-source study: rendered against mesh-sampled clouds (``point_source="mesh"``) on the same episodes.

Three parts, each on the benchmark episodes of the paper's 19 categories (``--split paper``, both test splits):

- **Clouds**: per episode, the full-resolution clouds of its start and goal states from both sources (one env of
  each, the same spec): the mean distance from each cloud's points to the other's (their sum is the Chamfer
  distance) and the share of each cloud's points with a point of the other within 1 cm, per category.
- **Perception**: the shipped Transporter on each source's (start, goal) observation pair of the same episodes,
  scored against the target part's true motion (``eval/metrics/perception.py``: ACKD, ADD with 95% bootstrap intervals).
- **Policies**: each policy on both sources, each an ``eval/run_benchmark.py`` run folder ``OUT/<source>/<policy>``
  (resumable), tabulated as the resolution study tabulates resolutions (``eval/studies/resolution_study.py``): Wilson
  intervals, whether the mesh rates lie inside the rendered ones', and the paired exact McNemar test of the same
  episodes (``paired_p``, the smallest over both splits and both success rules).

    articulated-goal-point-source-study --workers 2                    # 20 episodes per category, every policy
    articulated-goal-point-source-study --categories Door,Laptop --episodes-per-category 2 --policies oracle,keypoint
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
from articulated_goal.common.cli import command_parser, parse_list, positive_int
from articulated_goal.common.jobs import JsonlLog, config_digest, prepare_folder
from articulated_goal.envs.categories import PAPER_CATEGORIES, check_categories, evaluation_split
from articulated_goal.eval.benchmark.registry import RESULTS_TABLE_POLICIES
from articulated_goal.eval.metrics.perception import pair_metrics
from articulated_goal.eval.metrics.summary import bootstrap_interval
from articulated_goal.eval.studies.resolution_study import PERCEPTION_METRICS, policy_study, study_table
from scipy.spatial import cKDTree

logger = logging.getLogger(__name__)

SOURCES = ("render", "mesh")  # the reference first
DEFAULT_POLICIES = RESULTS_TABLE_POLICIES
NEAR = 0.01  # m: a point with a point of the other cloud this near is matched
CLOUD_LOG = "clouds.jsonl"
GUARDED = ("categories", "episodes_per_category", "seed")


def cloud_match(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Mean distance of ``a``'s points to ``b`` and back, and the shares of each within ``NEAR`` of the other."""
    a_to_b, b_to_a = cKDTree(b).query(a)[0], cKDTree(a).query(b)[0]
    return {
        "render_to_mesh": float(a_to_b.mean()),
        "mesh_to_render": float(b_to_a.mean()),
        "render_near_mesh": float(np.mean(a_to_b < NEAR)),
        "mesh_near_render": float(np.mean(b_to_a < NEAR)),
    }


def episode_record(envs: dict, detector, category: str, index: int, spec, seed: int) -> dict:
    """Both sources' cloud match and Transporter pair metrics of one episode (``envs``: one env per source)."""
    clouds, pairs = {}, {}
    for source, env in envs.items():
        obs, _ = env.reset(seed=seed, options={"episode": spec})
        u = env.unwrapped
        clouds[source] = (u.episode.start_render, u.episode.goal_render)
        part = obs["pointcloud"][obs["segmentation"] == u.target_link]
        kp_start, kp_goal = detector.detect(obs["pointcloud"], obs["goal_pointcloud"])
        pairs[source] = pair_metrics(kp_start, kp_goal, u.target_motion_to_goal(), part)
    return {
        "key": f"{category}/{index}",
        "category": category,
        "index": index,
        "spec": spec.to_dict(),
        "start": cloud_match(*(clouds[s][0] for s in SOURCES)),
        "goal": cloud_match(*(clouds[s][1] for s in SOURCES)),
        "perception": pairs,
    }


def measure_clouds(out: Path, categories: list[str], per_category: int, seed: int) -> list[dict]:
    """The cloud and perception records of every episode, appended to ``OUT/clouds.jsonl`` as they finish (an
    interrupted study resumes)."""
    import articulated_goal.envs  # noqa: F401
    import gymnasium as gym
    import torch
    from articulated_goal.transporter.detector import TransporterDetector

    torch.set_num_threads(1)
    config = {"categories": categories, "episodes_per_category": per_category, "seed": seed}
    prepare_folder(out, config, GUARDED, name="clouds_config.json", log=CLOUD_LOG)
    log = JsonlLog(out / CLOUD_LOG, config_digest(config, GUARDED))
    done = log.keys()
    detector = TransporterDetector.from_checkpoint(device="cpu")
    with log:
        for split in sorted({evaluation_split(c) for c in categories}):
            cats = [c for c in categories if evaluation_split(c) == split]
            envs = {
                s: gym.make("ArticulatedGoal-v0", split=split, categories=cats, privileged=True, point_source=s)
                for s in SOURCES
            }
            try:
                for category in cats:
                    specs = envs["render"].unwrapped.benchmark_episodes(  # type: ignore[attr-defined]  # v0's own
                        category, per_category, seed
                    )
                    for index, spec in enumerate(specs):
                        if f"{category}/{index}" not in done:
                            log.append(episode_record(envs, detector, category, index, spec, seed))
            finally:
                for env in envs.values():
                    env.close()
    keys = {f"{c}/{i}" for c in categories for i in range(per_category)}
    return [r for r in log.records() if r["key"] in keys]


def cloud_table(records: list[dict]) -> str:
    """Per category (start and goal states pooled): both mean distances and both shares, means over episodes."""
    lines = [
        (
            "| category | states | rendered → mesh (cm) | mesh → rendered (cm) | Chamfer (cm) | rendered within "
            "1 cm of mesh | mesh within 1 cm of rendered |"
        ),
        "|---|---|---|---|---|---|---|",
    ]
    for category in [c for c in PAPER_CATEGORIES if any(r["category"] == c for r in records)] + ["all"]:
        states = [r[s] for r in records if category in ("all", r["category"]) for s in ("start", "goal")]
        mean = {k: float(np.mean([s[k] for s in states])) for k in states[0]}
        chamfer = mean["render_to_mesh"] + mean["mesh_to_render"]
        lines.append(
            f"| {category} | {len(states)} | {100 * mean['render_to_mesh']:.2f} | "
            f"{100 * mean['mesh_to_render']:.2f} | {100 * chamfer:.2f} | {mean['render_near_mesh']:.3f} | "
            f"{mean['mesh_near_render']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def perception_table(records: list[dict]) -> str:
    """The Transporter's ACKD and ADD on each source's pairs, 95% bootstrap intervals, and the paired mean
    difference (mesh − rendered) with its interval."""
    lines = ["| source | pairs | ACKD (m) | ADD (m) |", "|---|---|---|---|"]
    for source in SOURCES:
        cells = []
        for metric in PERCEPTION_METRICS:
            values = [r["perception"][source][metric] for r in records]
            low, high = bootstrap_interval(values)
            cells.append(f"{np.mean(values):.3f} [{low:.3f}, {high:.3f}]")
        lines.append(f"| {source} | {len(records)} | {' | '.join(cells)} |")
    cells = []
    for metric in PERCEPTION_METRICS:
        diff = [r["perception"]["mesh"][metric] - r["perception"]["render"][metric] for r in records]
        low, high = bootstrap_interval(diff)
        cells.append(f"{np.mean(diff):+.3f} [{low:+.3f}, {high:+.3f}]")
    lines.append(f"| mesh − render (paired) | {len(records)} | {' | '.join(cells)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    p = command_parser(__doc__, "articulated-goal-point-source-study")
    p.add_argument(
        "--policies",
        type=parse_list,
        default=list(DEFAULT_POLICIES),
        help="comma-separated policies (default: %(default)s)",
    )
    p.add_argument("--categories", type=parse_list, help="comma-separated categories of the paper's 19 (default: all)")
    p.add_argument(
        "--episodes-per-category", type=positive_int, default=20, help="episodes per category (default: %(default)s)"
    )
    p.add_argument("--workers", type=positive_int, default=1, help="benchmark worker processes (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="benchmark seed (default: %(default)s)")
    p.add_argument("--out", default="results/point_source_study", help="results folder (default: %(default)s)")
    args = p.parse_args(argv)
    categories = list(PAPER_CATEGORIES) if args.categories is None else args.categories
    try:
        check_categories(categories, PAPER_CATEGORIES, "the point-source study (the paper's categories)")
    except ValueError as exc:
        p.error(str(exc))
    out = Path(args.out)
    records = measure_clouds(out, categories, args.episodes_per_category, args.seed)
    try:
        results = policy_study(
            out,
            {source: {"point_source": source} for source in SOURCES},
            args.policies,
            categories=categories,
            seed=args.seed,
            episodes_per_category=args.episodes_per_category,
            workers=args.workers,
        )
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    table = (
        cloud_table(records)
        + "\n"
        + perception_table(records)
        + "\n"
        + study_table(results, list(SOURCES), list(args.policies), setting="source")
    )
    (out / "study.md").write_text(table)
    (out / "study.json").write_text(json.dumps({"policies": results, "clouds": records}, indent=1))
    logger.info(table)
    logger.info(f"wrote {out / 'study.md'}")


if __name__ == "__main__":
    main()
