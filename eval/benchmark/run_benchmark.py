"""The manipulation benchmark: run a policy on the fixed episode sets of ``ArticulatedGoal-v0``.

    articulated-goal-benchmark --policy keypoint                      # quick protocol, both test splits
    articulated-goal-benchmark --policy oracle --protocol full --workers 2
    articulated-goal-benchmark --policy oracle --asset-root DIR       # a PartNet-Mobility tree: its categories
    articulated-goal-benchmark --policy oracle --shard 0/4 --out results/oracle-s0   # one job of an array
    articulated-goal-benchmark --merge results/oracle-s0 results/oracle-s1 ... --out results/oracle
    articulated-goal-benchmark --compare results/oracle results/keypoint --out results/comparison
    articulated-goal-benchmark --policy keypoint --keypoint-diagnostics --out results/benchmark/keypoint-diag
    articulated-goal-benchmark --policy oracle-kp@sigma=0.02 --keypoint-diagnostics   # noisy ground truth
    articulated-goal-benchmark --policy keypoint --video 2            # 2 episodes per category -> OUT/videos
    articulated-goal-benchmark --policy oracle --workers 32 --executor ray --address HOST:6379   # a Ray cluster

Episodes are the same for every policy: episode i of (split, category) is drawn from a seed fixed by
(--seed, split, category, i) among the category's instances (of an asset tree: those whose digest the folder's
``config.json`` pins). Each finished episode is appended to ``OUT/episodes.jsonl`` at once, so an interrupted run
resumes where it stopped; ``OUT/summary.md`` and ``OUT/summary.csv`` hold the per-category table
of exactly the episodes this command asked for (a narrower rerun into a folder of a larger run reuses the finished
episodes and reports only its own). A folder takes one run at a time. ``--executor ray`` runs the episodes on the
actors of a Ray cluster (``common/ray_executor.py``); their records come back to ``OUT`` the same way.
``--record DIR`` also saves every episode (observations, actions, rewards, infos and a GIF: the camera-0 render with
the goal cloud, the suction point and drag of each step, the final state and a caption) with
``envs.recording.RecordEpisode``, or with ``--record-episodes N`` the first N episodes of each category;
``--video N`` is ``--record OUT/videos --record-episodes N``. ``--keypoint-diagnostics`` adds to each step of a
keypoint policy's records the error of the keypoints it acted on against the simulator's ground truth, and their
episode means (``eval/metrics/keypoint_diagnostics.py``); it only observes, so the episodes stay the same.

Ground-truth keypoints with controlled errors (the error-to-success curve, ``articulated-goal-keypoint-noise``): the
policy names ``oracle-kp@CORRUPTION`` (the paper's rules) and ``oracle-kp+@CORRUPTION`` (``keypoint+``), CORRUPTION a
comma-separated list of ``sigma=M`` (isotropic Gaussian noise, metres per coordinate, on both clouds' keypoints),
``swap=F`` (a fraction of the keypoints exchange their goal positions in pairs) and ``drop=F`` (a fraction replaced by
random points of each cloud), e.g. ``oracle-kp@sigma=0.02``, ``oracle-kp+@swap=0.33,sigma=0.01``
(``baselines/detectors/corrupted.py``). From Python: :func:`run_benchmark`, with policies of your own added by
``eval.benchmark.registry.register_policy`` (README, "How do I… add my own policy?").
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from articulated_goal.common.cli import (
    CommandParser,
    add_camera_resolution_argument,
    add_executor_arguments,
    command_parser,
    count,
    parse_list,
    parse_shard,
    positive_int,
)
from articulated_goal.common.executor import Interrupted, Worker, WorkerDied
from articulated_goal.common.jobs import (
    JsonlLog,
    check_config,
    config_digest,
    join_cluster,
    lock_folder,
    merge_logs,
    prepare_folder,
    read_config,
    run_tasks,
    shard_tasks,
)
from articulated_goal.envs.assets.loader import split_categories
from articulated_goal.envs.cameras import DEFAULT_CAMERA_RESOLUTION
from articulated_goal.envs.episodes import EpisodeSpec, benchmark_seed
from articulated_goal.envs.observability import reset_observable
from articulated_goal.envs.point_source import add_point_source_argument
from articulated_goal.envs.umpnet_episodes import replay_episodes, umpnet_group
from articulated_goal.eval.benchmark.config import (
    MAX_EPISODES_PER_CATEGORY,
    PROTOCOL_EPISODES,
    PROTOCOLS,
    SPLIT_GROUPS,
    SPLITS,
    TUNING_SPLITS,
    UMPNET,
    BenchmarkConfig,
)
from articulated_goal.eval.benchmark.registry import (
    CORRUPTED_NAMES,
    PLUGIN_NAMES,
    POLICIES,
    PolicyEntry,
    build_policy,
    check_checkpoint,
)
from articulated_goal.eval.metrics.keypoint_diagnostics import EpisodeDiagnostics
from articulated_goal.eval.metrics.summary import EPISODE_RECORD, write_summary
from articulated_goal.policies.base import DecidingPolicy

logger = logging.getLogger(__name__)

GUARDED = ("policy", "checkpoint", "seed", "env_kwargs", "assets")  # what a resumed run folder must agree on
LOG = "episodes.jsonl"


def episode_tasks(
    splits: dict[str, tuple[str, ...]], categories: list[str] | None, per_category: int
) -> list[tuple[str, str, int]]:
    tasks = []
    for split, split_cats in splits.items():
        for cat in split_cats:
            if categories is None or cat in categories:
                tasks += [(split, cat, i) for i in range(per_category)]
    return tasks


def task_key(split: str, category: str, index: int) -> str:
    return f"{split}/{category}/{index}"


def step_record(info: dict) -> dict:
    """What ``eval/metrics/failures.py`` needs of one step, from the step's ``info``: whether the gripper held
    something, whether it held the target part, and the target joint's signed progress (``info["progress"]``: 1 =
    goal, > 1 past it, < 0 moved away from it), which the unsigned normalized distance cannot tell apart."""
    return {
        "attached": bool(info["attached"]),
        "on_target": bool(info["on_target_link"]),
        "progress": float(info["progress"]),
    }


@dataclass
class Played:
    """What an episode's steps gave: the normalized distance after the reset and each step, the per-step records,
    how many steps held something and the target part, the last step's ``info``, and the keypoint diagnostics."""

    trajectory: list[float]
    per_step: list[dict] = field(default_factory=list)
    attached: int = 0
    on_target: int = 0
    info: dict = field(default_factory=dict)
    diagnostics: EpisodeDiagnostics | None = None


@dataclass
class EpisodeWorker(Worker):
    """One env and policy per split, built on first use in each process; a call runs one benchmark episode."""

    config: BenchmarkConfig
    entry: PolicyEntry  # carried, not looked up by name: a policy registered in the parent exists only there
    replays: dict = field(default_factory=dict)  # task key -> (env split, spec dict): episodes given, not drawn
    envs: dict = field(default_factory=dict, repr=False)

    def setup(self) -> None:
        import torch

        torch.set_num_threads(1)

    def _env_for(self, split: str):
        import articulated_goal.envs  # noqa: F401
        import gymnasium as gym

        if split not in self.envs:
            kwargs = {**self.entry.env_kwargs, **self.config.env_kwargs, "asset_root": self.config.asset_root}
            record_dir = self.config.recording[0]
            if record_dir is None:
                env = gym.make("ArticulatedGoal-v0", split=split, **kwargs)
            else:
                from articulated_goal.envs.recording import RecordEpisode

                env = RecordEpisode(
                    gym.make("ArticulatedGoal-v0", split=split, render_mode="rgb_array", **kwargs), record_dir
                )
            self.envs[split] = (env, build_policy(self.entry, env, self.config.checkpoint, self.config.seed))
        return self.envs[split]

    def __call__(self, task: tuple[str, str, int]) -> dict:
        """Run one benchmark episode; returns its JSON record."""
        import torch

        split, category, index = task
        replay = self.replays.get(task_key(*task))
        env, policy = self._env_for(split if replay is None else replay[0])
        seed = benchmark_seed(split, category, index, self.config.seed)
        t0 = time.perf_counter()
        np.random.seed(seed % 2**32)  # the authors reseed before every episode; here with the episode's own seed
        torch.manual_seed(seed)
        policy.seed(seed)
        record_dir, first = self.config.recording
        recording = record_dir is not None and (first is None or index < first)
        obs, info, spec, dropped = self._reset(env, task, seed, replay, recording)
        policy.reset(obs, info)
        played = self._play(env, policy, obs, info, recording)
        record = self._record(task, played, time.perf_counter() - t0, spec, dropped)
        if replay is not None:
            record["group"] = umpnet_group(category)  # UMPNet's split decides the train / test columns
        if played.diagnostics is not None:
            record["keypoint_diagnostics"] = played.diagnostics.summary()
        return record

    def _reset(
        self, env, task: tuple[str, str, int], seed: int, replay: tuple[str, dict] | None, recording: bool
    ) -> tuple[dict, dict, EpisodeSpec, int]:
        """Start the episode: (obs, info, its spec, draws dropped because their goal was not observable)."""
        split, category, index = task

        def before_reset(draw: int) -> None:
            if self.config.recording[0] is None:
                return
            if draw:
                env.discard()  # a draw whose goal was not observable: no files for it
            if recording:
                env.set_name(f"{split}_{category}_{index}")
            else:
                env.skip_next()

        if replay is not None:  # an official episode, as it is
            before_reset(0)
            spec = EpisodeSpec.from_dict(replay[1])
            obs, info = env.reset(seed=seed, options={"episode": spec})
            return obs, info, spec, 0
        # episodes whose goal the clouds cannot show are dropped, the next draw taken (envs/observability.py)
        return reset_observable(env, np.random.default_rng(seed), category, seed, before_reset)

    def _play(self, env, policy, obs: dict, info: dict, recording: bool) -> Played:
        """Step the policy until the episode ends; with ``recording`` the video marks the keypoints it acted on."""
        played = Played(
            [info["normalized_distance"]],
            info=info,
            diagnostics=EpisodeDiagnostics(env, policy) if self.config.keypoint_diagnostics else None,
        )
        decides = recording and isinstance(policy, DecidingPolicy)
        done = False
        while not done:
            action = policy.act(obs)
            # before the step: the state the policy decided on
            measured = played.diagnostics.observe(obs) if played.diagnostics is not None else None
            decided = policy.decision if decides else None
            if decided is not None and decided.keypoints is not None:  # a keypoint policy's keypoints
                env.mark_keypoints(decided.keypoints, decided.goal_keypoints)
            obs, _, terminated, truncated, info = env.step(action)
            played.trajectory.append(info["normalized_distance"])
            played.per_step.append(step_record(info))
            if played.diagnostics is not None:
                played.per_step[-1]["keypoint_diagnostics"] = measured
            played.attached += info["attached"]
            played.on_target += info["on_target_link"]
            done = terminated or truncated
        played.info = info
        return played

    def _record(
        self, task: tuple[str, str, int], played: Played, wall_s: float, spec: EpisodeSpec, dropped: int
    ) -> dict:
        """The episode's JSON record (``eval.metrics.summary.EPISODE_RECORD``)."""
        split, category, index = task
        info = played.info
        return {
            "key": task_key(*task),
            "split": split,
            "category": category,
            "index": index,
            "instance": info["instance"],
            "joint_type": info["joint_type"],
            "policy": self.config.policy,
            "success": bool(info["success"]),
            "success_paper": bool(info["success_paper"]),
            "normalized_distance": info["normalized_distance"],
            "normalized_distance_paper": info["normalized_distance_paper"],
            "d0": info["d0"],
            "distance": info["distance"],
            "steps": info["step"],
            "max_steps": info["max_steps"],
            "attached_steps": played.attached,
            "on_target_steps": played.on_target,
            "trajectory": played.trajectory,
            "per_step": played.per_step,
            "wall_s": wall_s,
            "spec": spec.to_dict(),
            "unobservable_draws": dropped,
        }


@dataclass(frozen=True)
class EpisodePlan:
    """The episodes a config asks for: the (split, category, index) tasks of its shard, the env splits they run in,
    the episodes per category (None: UMPNet's official ones), the replayed specs by task key and, for the umpnet
    protocol, its coverage (recorded in ``config.json``)."""

    tasks: list[tuple[str, str, int]]
    splits: list[str]
    per_category: int | None
    replays: dict = field(default_factory=dict)
    coverage: dict | None = None

    @property
    def description(self) -> str:
        if self.per_category is None:
            return "UMPNet's official episodes"
        return f"{self.per_category} per category, {', '.join(self.splits)}"


def plan_episodes(config: BenchmarkConfig) -> EpisodePlan:
    """The episodes of ``config``: drawn per (split, category, index), or UMPNet's official ones replayed."""
    if config.protocol != UMPNET:
        per_category = config.episodes_per_category
        per_category = PROTOCOL_EPISODES[config.protocol] if per_category is None else per_category
        tasks = episode_tasks(config.split_categories, config.categories, per_category)
        return EpisodePlan(shard_tasks(tasks, config.shard), list(config.split_categories), per_category)
    fits, refused, held = replay_episodes(config.asset_root, config.categories)
    logger.info(umpnet_coverage(fits, refused, held))
    replays = {task_key(UMPNET, spec.category, r["index"]): (env_split, spec.to_dict()) for env_split, spec, r in fits}
    coverage = {
        "run": len(fits),
        "official": sum(t for _, t in held.values()),
        "held": {c: h for c, (h, _) in held.items() if h},
        "refused": {task_key(UMPNET, r["category"], r["index"]): why for r, why in refused},
    }
    return EpisodePlan(
        shard_tasks([(UMPNET, spec.category, r["index"]) for _, spec, r in fits], config.shard),
        sorted({env_split for env_split, _, _ in fits}),
        None,
        replays,
        coverage,
    )


def run_benchmark(policy: str, **options: Any) -> list[dict]:
    """Run ``policy`` (a name of ``eval.benchmark.registry``, built-in or registered) on the benchmark episodes; returns
    the summary rows (per category, then the train/test/all means) that ``OUT/summary.md`` tabulates. ``options``
    are the fields of :class:`BenchmarkConfig`, the flags of ``articulated-goal-benchmark``:

    ``split``: ``test_seen``, ``test_unseen``, ``test_novel``, ``val_novel``, ``all`` (the three test splits) or
    ``paper`` (test_seen and test_unseen); ``episodes_per_category`` overrides ``protocol`` (quick = 10, full =
    100; umpnet replays UMPNet's official episodes on the objects of ``asset_root``, docs/design.md §3.13); ``out``
    defaults to ``results/benchmark/<policy>`` and resumes an interrupted run of the same configuration;
    ``asset_root`` is the env's (a PartNet-Mobility folder, None for the bundled assets); ``record`` is a folder for
    the ``envs.recording`` files (episode arrays and GIF) of every episode, or of the first ``record_episodes`` of
    each category; ``video=N`` is ``record=OUT/videos, record_episodes=N``; ``trust_checkpoint`` lets an SB3
    checkpoint's pickled objects be read (they can run code; without it the weights are read as data alone,
    ``baselines/sb3_agent/agent.py``); ``keypoint_diagnostics`` records the errors of a keypoint policy's keypoints
    against the ground truth per step and per episode (``eval/metrics/keypoint_diagnostics.py``; a policy without a
    decision to measure raises ``ValueError`` in its first episode); ``executor="ray"`` runs the episodes on
    ``workers`` actors of the Ray cluster at ``address`` (None: one of this machine alone, started for the run;
    ``common/ray_executor.py``), with the same records; ``stall_timeout`` and ``connect_timeout`` bound the waits
    (``common.jobs.run_tasks``); ``point_source`` is the env's (``mesh``: clouds from the meshes' samples, recorded
    in the folder's env settings like ``camera_resolution``). Bad arguments, and a checkpoint the policy cannot use,
    raise ``ValueError`` before anything is written; a folder that another run holds or is using, ``SystemExit``.
    """
    return run_config(BenchmarkConfig(policy, **options))


def run_config(config: BenchmarkConfig) -> list[dict]:
    """:func:`run_benchmark` of a config made already (the command line's)."""
    entry = config.entry()
    check_run_checkpoint(config, entry)
    plan = plan_episodes(config)
    folder_config = config.folder_config(plan.splits, plan.per_category, plan.coverage)
    join_cluster(config.executor, config.address, config.connect_timeout)  # no answer: nothing written
    out = config.folder
    prepare_folder(out, folder_config, GUARDED, shard=config.shard, log=LOG, schema=EPISODE_RECORD)
    # each record pins the configuration
    log = JsonlLog(out / LOG, config_digest(folder_config, GUARDED), EPISODE_RECORD)
    done = log.keys()
    todo = [t for t in plan.tasks if task_key(*t) not in done]
    where = " on Ray" if config.executor == "ray" else ""
    logger.info(
        f"{config.policy}: {len(plan.tasks)} episodes ({plan.description}), {len(plan.tasks) - len(todo)} "
        f"already done, {len(todo)} to run, {config.workers} worker(s){where} -> {out}"
    )
    run_episodes(config, EpisodeWorker(config, entry, plan.replays), todo, log)
    asked = {task_key(*t) for t in plan.tasks}
    others = len(log.keys() - asked)
    if others:
        logger.info(f"{out} also holds {others} episodes outside this command's request; the summary leaves them out")
    title = plan.description if config.protocol == UMPNET else ", ".join(plan.splits)
    rows = write_summary(out, f"{config.policy} ({title})", asked)
    logger.info((out / "summary.md").read_text())
    return rows


def check_run_checkpoint(config: BenchmarkConfig, entry: PolicyEntry) -> None:
    """Refuse (``ValueError``) a checkpoint the policy cannot use, before the folder is touched or an env built; note
    a Transporter checkpoint trained at another resolution than the run renders at."""
    loaded = check_checkpoint(entry, config.policy, config.checkpoint)
    settings = getattr(loaded, "settings", None)  # a Transporter's: what its checkpoint tells
    rendered = tuple(config.camera_resolution or DEFAULT_CAMERA_RESOLUTION)
    if settings is not None and settings.resolution not in (None, rendered):
        logger.info(
            f"note: {loaded.path}: {settings.describe()}; this run renders at {rendered[0]}x{rendered[1]} "
            f"(--resolution sets it)"
        )


def run_episodes(
    config: BenchmarkConfig, worker: EpisodeWorker, todo: list[tuple[str, str, int]], log: JsonlLog
) -> None:
    """Run the episodes ``todo`` on ``config.workers`` workers, appending each record to ``log`` as it comes."""
    t0 = time.perf_counter()
    with log:
        for result in run_tasks(
            worker,
            todo,
            config.workers,
            "ep",
            lambda r: {"success": r["success"], "category": r["category"]},
            config.executor,
            config.address,
            config.stall_timeout,
            config.connect_timeout,
        ):
            log.append(result)
    elapsed = time.perf_counter() - t0
    if todo:
        logger.info(f"ran {len(todo)} episodes in {elapsed:.0f} s ({60 * len(todo) / elapsed:.1f} episodes/min)")


def umpnet_coverage(fits: list, refused: list, held: dict[str, tuple[int, int]]) -> str:
    """One line: how many of UMPNet's official episodes run here, per category, and how many are skipped and why."""
    total = sum(t for _, t in held.values())
    runs = Counter(spec.category for _, spec, _ in fits)
    reasons = Counter(record["category"] for record, _ in refused)
    absent = total - sum(h for h, _ in held.values())
    return (
        f"umpnet protocol: {len(fits)} of {total} official episodes run here ("
        + ", ".join(f"{c} {n}/{held[c][1]}" for c, n in runs.most_common())
        + f"); skipped: {absent} whose object the tree lacks, {len(refused)} whose object differs from UMPNet's "
        + "copy ("
        + ", ".join(f"{c} {n}" for c, n in sorted(reasons.items()))
        + ")"
    )


# What fixes a run's episode list: shards of one job agree on it, and --merge checks that they hold all of it.
TASK_LIST = ("splits", "categories", "episodes_per_category", "protocol")
LISTED_MISSING = 6  # missing episodes a refused merge names before it counts the rest


def expected_tasks(config: dict) -> list[tuple[str, str, int]]:
    """Every episode (split, category, index) of the unsharded run that ``config`` (a run folder's) describes."""
    asset_root, categories = config.get("asset_root"), config.get("categories")
    if config.get("protocol") == UMPNET:
        fits, _, _ = replay_episodes(asset_root, categories)
        return [(UMPNET, spec.category, r["index"]) for _, spec, r in fits]
    split_cats = {s: split_categories(asset_root, s) for s in config["splits"]}
    return episode_tasks(split_cats, categories, config["episodes_per_category"])


def shard_set_problem(configs: dict[str, dict], records: list[dict]) -> str | None:
    """Why the run folders ``configs`` (folder -> its config) with their merged ``records`` are not one whole run:
    folders of different episode lists, shards of different counts, or missing shards and episodes; None when the
    records hold every episode the configs promise."""
    for key in TASK_LIST:
        seen = {json.dumps(c.get(key, "quick" if key == "protocol" else None)) for c in configs.values()}
        if len(seen) > 1:
            return (
                f"the folders list different episodes ({key}: "
                + "; ".join(f"{f} {c.get(key)!r}" for f, c in configs.items())
                + ")"
            )
    shards = {f: c.get("shard") for f, c in configs.items()}
    counts = {s[1] for s in shards.values() if s is not None}
    if len(counts) > 1:
        return (
            "the folders are shards of different counts ("
            + ", ".join(f"{f} {'unsharded' if s is None else f'{s[0]}/{s[1]}'}" for f, s in shards.items())
            + ")"
        )
    expected = [task_key(*t) for t in expected_tasks(next(iter(configs.values())))]
    missing = [k for k in expected if k not in {r["key"] for r in records}]
    if not missing:
        return None
    parts = [f"they hold {len(expected) - len(missing)} of the {len(expected)} episodes their config promises"]
    if counts and None not in shards.values():
        n = counts.pop()
        absent = sorted(set(range(n)) - {s[0] for s in shards.values() if s is not None})
        if absent:
            parts.append("missing shards " + ", ".join(f"{i}/{n}" for i in absent))
    listed = ", ".join(missing[:LISTED_MISSING])
    more = f" and {len(missing) - LISTED_MISSING} more" if len(missing) > LISTED_MISSING else ""
    return "; ".join(parts) + f"; missing episodes {listed}{more}"


def merge(folders: list[str], out: str, allow_partial: bool = False) -> None:
    """Merge shard folders into one run folder (each episode once). Refused (``SystemExit``): folders of different
    runs, an ``out`` that holds a run of another configuration, an episode with two different records (among
    the folders or with those ``out`` already holds), and a shard set that is not one whole run (missing shards or
    episodes, shards of different counts or episode lists: :func:`shard_set_problem`) unless ``allow_partial``,
    which merges what there is and says so in the summary; a repeated merge changes nothing."""
    configs = {}
    for folder in folders:
        path = Path(folder) / "config.json"
        if not path.is_file():
            raise SystemExit(f"{folder} is not a benchmark run folder (no config.json)")
        try:
            configs[folder] = read_config(path)
        except ValueError as exc:
            raise SystemExit(f"error: cannot merge {folder}: {exc}") from None
    if len({json.dumps([c.get(k) for k in GUARDED]) for c in configs.values()}) > 1:
        raise SystemExit(f"cannot merge runs that differ in {', '.join(GUARDED)}")
    first = configs[folders[0]]
    config = {**first, "shard": None, "merged_from": folders}
    dest = lock_folder(out)
    check_config(dest, config, GUARDED, log=LOG, schema=EPISODE_RECORD)
    partial = []

    def whole_run(records: list[dict]) -> None:
        problem = shard_set_problem(configs, records)
        if problem and not allow_partial:
            raise ValueError(
                f"an incomplete or inconsistent shard set: {problem} (pass --allow-partial to merge what is there)"
            )
        partial.extend([problem] if problem else [])

    try:
        ordered = merge_logs(
            [Path(f) / LOG for f in folders],
            dest / LOG,
            lambda r: (r["split"], r["category"], r["index"]),
            EPISODE_RECORD,
            whole_run,
        )
    except (ValueError, FileNotFoundError) as exc:
        raise SystemExit(f"cannot merge into {dest}: {exc}") from None
    if partial:
        config["partial_merge"] = partial[0]
    prepare_folder(dest, config, GUARDED, log=LOG, schema=EPISODE_RECORD)
    note = f"A partial merge (--allow-partial): {partial[0]}." if partial else None
    write_summary(dest, f"{first['policy']} (merged)", note=note)
    logger.info(f"merged {len(ordered)} episodes from {len(folders)} folders -> {dest}")
    logger.info((dest / "summary.md").read_text())


def _add_policy_arguments(p: CommandParser) -> None:
    """Which policy to evaluate, and the checkpoint it loads."""
    p.add_argument(
        "--policy",
        help=f"policy to evaluate: {', '.join(POLICIES)}; ground truth with controlled "
        f"errors: {CORRUPTED_NAMES}, e.g. oracle-kp@sigma=0.02 (see below); a policy "
        f"of your own: {PLUGIN_NAMES}",
    )
    p.add_argument("--checkpoint", help="model checkpoint for learned policies (default: the shipped one)")
    p.add_argument(
        "--trust-checkpoint",
        action="store_true",
        help="read the pickled objects of an SB3 checkpoint (they can run code: only for a file you "
        "trust); without it the weights are read as data and a checkpoint that needs more is refused",
    )


def _add_episode_arguments(p: CommandParser) -> None:
    """Which episodes: the split, the categories, how many per category."""
    p.add_argument(
        "--split",
        default="all",
        choices=[*SPLITS, *TUNING_SPLITS, *SPLIT_GROUPS],
        help="episode split (default: %(default)s = the three test splits; paper: test_seen and "
        "test_unseen, the paper's 19 categories; val_novel: the novel categories to tune on)",
    )
    p.add_argument("--categories", type=parse_list, help="comma-separated categories (default: all)")
    p.add_argument(
        "--episodes-per-category",
        type=count(high=MAX_EPISODES_PER_CATEGORY),
        help="episodes per category (overrides --protocol)",
    )
    p.add_argument(
        "--protocol",
        default="quick",
        choices=PROTOCOLS,
        help="quick = 10 episodes per category, full = the paper's 100, umpnet = UMPNet's 2,200 official "
        "test episodes on the objects of --asset-root (default: %(default)s)",
    )


def _add_execution_arguments(p: CommandParser) -> None:
    """How the episodes run: worker processes, the executor, a shard, the seed."""
    p.add_argument("--workers", type=positive_int, default=1, help="parallel worker processes (default: %(default)s)")
    add_executor_arguments(p)
    p.add_argument("--shard", type=parse_shard, help="run only shard i of n (i/n), for job arrays")
    p.add_argument("--seed", type=int, default=0, help="benchmark seed: selects the episode set (default: 0)")


def _add_env_arguments(p: CommandParser) -> None:
    """The env the episodes run in: its camera, its point source, videos of it, its assets."""
    add_camera_resolution_argument(p, "override the env's camera resolution, WxH")
    add_point_source_argument(p)
    p.add_argument(
        "--video",
        type=count(low=0),
        default=0,
        metavar="N",
        help="record the first N episodes of each category to OUT/videos: short for --record OUT/videos "
        "--record-episodes N (default: none)",
    )
    p.add_argument(
        "--asset-root",
        help="PartNet-Mobility tree for the env, as its asset_root: raw or UMPNet layout; "
        "--split all takes the test splits it has instances of (default: the "
        "bundled assets)",
    )


def _add_output_arguments(p: CommandParser) -> None:
    """What is kept of a run: recordings, keypoint diagnostics, the results folder."""
    p.add_argument(
        "--record",
        metavar="DIR",
        help="save every episode (observations, actions, rewards, infos, and a GIF with the goal, the "
        "suction point and drag, and the final state) to DIR (envs/recording.py)",
    )
    p.add_argument(
        "--record-episodes",
        type=positive_int,
        metavar="N",
        help="with --record: only the first N episodes of each category (default: all)",
    )
    p.add_argument(
        "--keypoint-diagnostics",
        action="store_true",
        help="record per step the error of the keypoints a keypoint policy acted on against the ground "
        "truth (ACKD, ADD, chosen keypoint, suction displacement), and episode means",
    )
    p.add_argument("--out", help="results folder (default: results/benchmark/<policy>)")


def _add_folder_arguments(p: CommandParser) -> None:
    """The commands on finished folders: merging shards, comparing runs."""
    p.add_argument(
        "--merge",
        nargs="+",
        metavar="DIR",
        help="merge these shard folders into --out and exit; refused unless they hold every episode of the run",
    )
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="with --merge: merge the episodes the folders hold even when shards or episodes are missing "
        "(the summary says which)",
    )
    p.add_argument("--compare", nargs="+", metavar="DIR", help="write a comparison table of these runs and exit")


def build_parser() -> argparse.ArgumentParser:
    p = command_parser(__doc__, "articulated-goal-benchmark")
    _add_policy_arguments(p)
    _add_episode_arguments(p)
    _add_execution_arguments(p)
    _add_env_arguments(p)
    _add_output_arguments(p)
    _add_folder_arguments(p)
    return p


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.compare:
        from articulated_goal.eval.metrics.compare import compare

        compare(args.compare, args.out or "results/comparison")
        return
    if args.merge:
        if not args.out:
            parser.error("--merge needs --out")
        merge(args.merge, args.out, args.allow_partial)
        return
    if args.allow_partial:
        parser.error("--allow-partial goes with --merge")
    if not args.policy:
        parser.error(f"--policy is required; valid policies: {', '.join(POLICIES)}")
    try:
        config = BenchmarkConfig.from_args(args)
        join_cluster(config.executor, config.address, config.connect_timeout)  # no answer: one line, nothing written
    except (ValueError, FileNotFoundError) as exc:
        parser.error(str(exc))
    try:
        run_config(config)
    except (ValueError, WorkerDied, Interrupted) as exc:  # one line, no traceback
        raise SystemExit(f"error: {exc}") from None


if __name__ == "__main__":
    main()
