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

import numpy as np

from articulated_goal.common.executor import DEFAULT_CONNECT_TIMEOUT, DEFAULT_STALL_TIMEOUT, Interrupted, Worker, WorkerDied
from articulated_goal.common.jobs import JsonlLog, check_config, check_executor, config_digest, join_cluster, lock_folder, merge_logs, prepare_folder, read_config, run_tasks, shard_tasks
from articulated_goal.envs.assets.loader import assets_digest, split_categories
from articulated_goal.envs.cameras import DEFAULT_CAMERA_RESOLUTION
from articulated_goal.envs.categories import check_categories
from articulated_goal.common.cli import (
    add_executor_arguments, check_executor_arguments, command_parser, count, old_spelling,
    parse_list, parse_resolution, parse_shard, positive_int)
from articulated_goal.envs.point_source import add_point_source_argument
from articulated_goal.envs.episodes import EpisodeSpec, benchmark_seed
from articulated_goal.envs.observability import reset_observable
from articulated_goal.envs.point_source import POINT_SOURCES
from articulated_goal.envs.umpnet_episodes import replay_episodes, shipped_episodes, umpnet_group
from articulated_goal.eval.metrics.keypoint_diagnostics import EpisodeDiagnostics
from articulated_goal.eval.benchmark.registry import (
    CORRUPTED_NAMES, PLUGIN_NAMES, POLICIES, PolicyEntry, build_policy, check_checkpoint, check_picklable, policy_entry,
    trusting)
from articulated_goal.eval.metrics.summary import EPISODE_RECORD, write_summary

logger = logging.getLogger(__name__)

PROTOCOL_EPISODES = {"quick": 10, "full": 100}  # full: the paper's 100 episodes per category
UMPNET = "umpnet"  # the protocol of UMPNet's official test episodes, and the split its records carry
PROTOCOLS = (*PROTOCOL_EPISODES, UMPNET)
UMPNET_NEEDS_OBJECTS = ("the umpnet protocol replays UMPNet's official episodes on PartNet-Mobility objects: pass "
                        "--asset-root DIR, a PartNet-Mobility tree (https://sapien.ucsd.edu/downloads; README, "
                        "'use real PartNet-Mobility objects')")
SPLITS = ("test_seen", "test_unseen", "test_novel")  # what --split all runs
TUNING_SPLITS = ("val_novel",)  # run only when named: the novel categories to choose and tune on (docs/design.md §3.11)
SPLIT_GROUPS = {"all": SPLITS, "paper": ("test_seen", "test_unseen")}  # paper: the 19 categories the paper has
GUARDED = ("policy", "checkpoint", "seed", "env_kwargs", "assets")  # what a resumed run folder must agree on
LOG = "episodes.jsonl"


def benchmark_splits(split: str, asset_root: str | Path | None) -> dict[str, tuple[str, ...]]:
    """The splits ``split`` names (``all``: the three test splits, ``paper``: test_seen and test_unseen) with their
    categories under ``asset_root``; a group leaves out a split the tree has no instance of. Raises ``ValueError``
    when nothing is left."""
    if split not in (*SPLITS, *TUNING_SPLITS, *SPLIT_GROUPS):
        raise ValueError(f"unknown split {split!r}; valid: {', '.join((*SPLITS, *TUNING_SPLITS, *SPLIT_GROUPS))}")
    names = list(SPLIT_GROUPS.get(split, (split,)))
    found = {s: split_categories(asset_root, s) for s in names}
    kept = {s: cats for s, cats in found.items() if cats}
    if not kept:
        raise ValueError(f"{asset_root}: no instances for split {split!r}")
    return kept


def episode_tasks(splits: dict[str, tuple[str, ...]], categories: list[str] | None,
                  per_category: int) -> list[tuple[str, str, int]]:
    tasks = []
    for split, split_cats in splits.items():
        for cat in split_cats:
            if categories is None or cat in categories:
                tasks += [(split, cat, i) for i in range(per_category)]
    return tasks


def task_key(split: str, category: str, index: int) -> str:
    return f"{split}/{category}/{index}"


def step_record(env, info: dict) -> dict:
    """What ``eval/metrics/failures.py`` needs of one step: whether the gripper held something, whether it held the target
    part, and the signed progress (q − q_start) / (q_goal − q_start) of the target joint (1 = goal, > 1 past it,
    < 0 moved away from it), which the unsigned normalized distance cannot tell apart."""
    progress = env.unwrapped.episode.progress
    span = progress.q_goal - progress.q_start
    return {"attached": bool(info["attached"]), "on_target": bool(info["on_target_link"]),
            "progress": float((progress.q_now - progress.q_start) / span) if span else 0.0}


@dataclass
class EpisodeWorker(Worker):
    """One env and policy per split, built on first use in each process; a call runs one benchmark episode."""

    policy: str
    entry: PolicyEntry  # carried, not looked up by name: a policy registered in the parent exists only there
    checkpoint: str | None
    seed: int
    env_kwargs: dict
    record_dir: str | None = None
    record_episodes: int | None = None  # record the first N episodes of each category (None: all)
    keypoint_diagnostics: bool = False
    replays: dict = field(default_factory=dict)  # task key -> (env split, spec dict): episodes given, not drawn
    envs: dict = field(default_factory=dict, repr=False)

    def setup(self) -> None:
        import torch
        torch.set_num_threads(1)

    def _env_for(self, split: str):
        import gymnasium as gym
        import articulated_goal.envs  # noqa: F401
        if split not in self.envs:
            kwargs = {**self.entry.env_kwargs, **self.env_kwargs}
            if self.record_dir is None:
                env = gym.make("ArticulatedGoal-v0", split=split, **kwargs)
            else:
                from articulated_goal.envs.recording import RecordEpisode
                env = RecordEpisode(gym.make("ArticulatedGoal-v0", split=split, render_mode="rgb_array", **kwargs),
                                    self.record_dir)
            self.envs[split] = (env, build_policy(self.entry, env, self.checkpoint, self.seed))
        return self.envs[split]

    def __call__(self, task: tuple[str, str, int]) -> dict:
        """Run one benchmark episode; returns its JSON record."""
        import torch
        split, category, index = task
        replay = self.replays.get(task_key(*task))
        env, policy = self._env_for(split if replay is None else replay[0])
        seed = benchmark_seed(split, category, index, self.seed)
        t0 = time.perf_counter()
        np.random.seed(seed % 2**32)  # the authors reseed before every episode; here with the episode's own seed
        torch.manual_seed(seed)
        policy.seed(seed)
        recording = self.record_dir is not None and (self.record_episodes is None or index < self.record_episodes)

        def before_reset(draw: int) -> None:
            if self.record_dir is None:
                return
            if draw:
                env.discard()  # a draw whose goal was not observable: no files for it
            if recording:
                env.set_name(f"{split}_{category}_{index}")
            else:
                env.skip_next()

        if replay is not None:  # an official episode, as it is
            before_reset(0)
            spec, dropped = EpisodeSpec.from_dict(replay[1]), 0
            obs, info = env.reset(seed=seed, options={"episode": spec})
        else:  # episodes whose goal the clouds cannot show are dropped, the next draw taken (envs/observability.py)
            obs, info, spec, dropped = reset_observable(env, np.random.default_rng(seed), category, seed, before_reset)
        policy.reset(obs, info)
        diagnostics = EpisodeDiagnostics(env, policy) if self.keypoint_diagnostics else None
        trajectory = [info["normalized_distance"]]
        per_step = []
        attached = on_target = 0
        done = False
        while not done:
            action = policy.act(obs)
            measured = diagnostics.observe(obs) if diagnostics is not None else None  # before the step: its state
            decided = getattr(policy, "last", None) if recording else None  # a keypoint policy's keypoints
            if decided and "keypoints" in decided:
                env.mark_keypoints(decided["keypoints"], decided["goal_keypoints"])
            obs, _, terminated, truncated, info = env.step(action)
            trajectory.append(info["normalized_distance"])
            per_step.append(step_record(env, info))
            if diagnostics is not None:
                per_step[-1]["keypoint_diagnostics"] = measured
            attached += info["attached"]
            on_target += info["on_target_link"]
            done = terminated or truncated
        record = {"key": task_key(*task), "split": split, "category": category, "index": index,
                "instance": info["instance"], "joint_type": info["joint_type"], "policy": self.policy,
                "success": bool(info["success"]), "success_paper": bool(info["success_paper"]),
                "normalized_distance": info["normalized_distance"],
                "normalized_distance_paper": info["normalized_distance_paper"],
                "d0": info["d0"], "distance": info["distance"], "steps": info["step"],
                "max_steps": info["max_steps"], "attached_steps": attached, "on_target_steps": on_target,
                "trajectory": trajectory, "per_step": per_step, "wall_s": time.perf_counter() - t0,
                "spec": spec.to_dict(), "unobservable_draws": dropped}
        if replay is not None:
            record["group"] = umpnet_group(category)  # UMPNet's split decides the train / test columns
        if diagnostics is not None:
            record["keypoint_diagnostics"] = diagnostics.summary()
        return record


def run_benchmark(policy: str, *, split: str = "all", categories: list[str] | None = None,
                  episodes_per_category: int | None = None, protocol: str = "quick", seed: int = 0,
                  workers: int = 1, out: str | Path | None = None, checkpoint: str | None = None,
                  shard: tuple[int, int] | None = None, camera_resolution: tuple[int, int] | None = None,
                  asset_root: str | None = None, video: int = 0, record: str | Path | None = None,
                  record_episodes: int | None = None, trust_checkpoint: bool = False,
                  keypoint_diagnostics: bool = False, executor: str = "local", address: str | None = None,
                  stall_timeout: float = DEFAULT_STALL_TIMEOUT,
                  connect_timeout: float = DEFAULT_CONNECT_TIMEOUT, point_source: str = "render") -> list[dict]:
    """Run ``policy`` (a name of ``eval.benchmark.registry``, built-in or registered) on the benchmark episodes; returns the
    summary rows (per category, then the train/test/all means) that ``OUT/summary.md`` tabulates.

    ``split``: ``test_seen``, ``test_unseen``, ``test_novel``, ``val_novel``, ``all`` (the three test splits) or
    ``paper`` (test_seen and test_unseen); ``episodes_per_category`` overrides ``protocol`` (quick = 10, full =
    100; umpnet replays UMPNet's official episodes on the objects of ``asset_root``, docs/design.md §3.12); ``out`` defaults to ``results/benchmark/<policy>`` and resumes an interrupted run of
    the same configuration; ``asset_root`` is the env's (a PartNet-Mobility folder, None for the bundled assets);
    ``record`` is a folder for the ``envs.recording`` files (episode arrays and GIF) of every episode, or of the
    first ``record_episodes`` of each category; ``video=N`` is ``record=OUT/videos, record_episodes=N``;
    ``trust_checkpoint`` lets an SB3 checkpoint's pickled objects be read (they can run code; without it the weights
    are read as data alone, ``baselines/sb3_agent/agent.py``);
    ``keypoint_diagnostics`` records the errors of a keypoint policy's keypoints against the ground truth per step
    and per episode (``eval/metrics/keypoint_diagnostics.py``; a policy without a decision to measure raises ``ValueError``
    in its first episode); ``executor="ray"`` runs the episodes on ``workers`` actors of the Ray cluster at
    ``address`` (None: one of this machine alone, started for the run; ``common/ray_executor.py``), with the same
    records; ``stall_timeout`` and ``connect_timeout`` bound the waits (``common.jobs.run_tasks``); ``point_source`` is the env's (``mesh``:
    clouds from the meshes' samples, recorded in the folder's env settings like ``camera_resolution``). Bad arguments,
    and a checkpoint the policy cannot use, raise ``ValueError`` before anything is written; a folder that another
    run holds or is using, ``SystemExit``.
    """
    entry = policy_entry(policy)
    if trust_checkpoint:
        entry = trusting(entry, policy)
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; valid: {', '.join(PROTOCOLS)}")
    if protocol == UMPNET and asset_root is None:
        raise ValueError(UMPNET_NEEDS_OBJECTS)
    asset_root = None if asset_root is None else str(Path(asset_root).expanduser().resolve())
    split_cats = benchmark_splits(split, asset_root)
    splits = list(split_cats)
    if categories is not None:
        valid = tuple(sorted({r["category"] for r in shipped_episodes()})) if protocol == UMPNET else \
            tuple(c for cats in split_cats.values() for c in cats)
        check_categories(categories, valid, "the umpnet protocol" if protocol == UMPNET else f"split {split}")
    per_cat = PROTOCOL_EPISODES.get(protocol, 1) if episodes_per_category is None else episodes_per_category
    if per_cat < 1 or workers < 1:
        raise ValueError(f"episodes_per_category and workers must be positive, got {per_cat} and {workers}")
    check_executor(executor, address)
    if point_source not in POINT_SOURCES:
        raise ValueError(f"unknown point_source {point_source!r}; valid: {', '.join(POINT_SOURCES)}")
    if workers > 1 or executor == "ray":
        check_picklable(policy)
    suffix = "-umpnet" if protocol == UMPNET else ""
    out = Path(out or f"results/benchmark/{policy.replace(':', '-')}{suffix}")  # a plugin's MODULE:FACTORY
    record, record_episodes = recording_request(out, video, record, record_episodes)
    env_kwargs = {"camera_resolution": list(camera_resolution)} if camera_resolution else {}
    if point_source != "render":  # the default stays out of the config: folders of earlier runs resume unchanged
        env_kwargs["point_source"] = point_source
    loaded = check_checkpoint(entry, policy, checkpoint)  # before the folder is touched or an env built
    settings = getattr(loaded, "settings", None)  # a Transporter's: what its checkpoint tells
    rendered = tuple(camera_resolution or DEFAULT_CAMERA_RESOLUTION)
    if settings is not None and settings.resolution not in (None, rendered):
        logger.info(f"note: {loaded.path}: {settings.describe()}; this run renders at {rendered[0]}x{rendered[1]} "
                    f"(--resolution sets it)")
    replays: dict = {}
    coverage = None  # the umpnet protocol's: recorded in config.json
    if protocol == UMPNET:
        fits, refused, held = replay_episodes(asset_root, categories)
        replays = {task_key(UMPNET, spec.category, r["index"]): (env_split, spec.to_dict())
                   for env_split, spec, r in fits}
        tasks = shard_tasks([(UMPNET, spec.category, r["index"]) for _, spec, r in fits], shard)
        splits, per_cat = sorted({env_split for env_split, _, _ in fits}), None
        coverage = {"run": len(fits), "official": sum(t for _, t in held.values()),
                    "held": {c: h for c, (h, _) in held.items() if h},
                    "refused": {task_key(UMPNET, r["category"], r["index"]): why for r, why in refused}}
        logger.info(umpnet_coverage(fits, refused, held))
    else:
        tasks = shard_tasks(episode_tasks(split_cats, categories, per_cat), shard)
    config = {"policy": policy, "checkpoint": checkpoint, "splits": splits, "categories": categories,
              "episodes_per_category": per_cat, "seed": seed, "shard": shard, "env_kwargs": env_kwargs,
              "asset_root": asset_root, "assets": assets_digest(asset_root, splits),
              "keypoint_diagnostics": bool(keypoint_diagnostics), "protocol": protocol}
    if coverage is not None:
        config["umpnet_coverage"] = coverage
    join_cluster(executor, address, connect_timeout)  # a cluster that does not answer: nothing written
    prepare_folder(out, config, GUARDED, shard=shard, log=LOG, schema=EPISODE_RECORD)
    log = JsonlLog(out / LOG, config_digest(config, GUARDED), EPISODE_RECORD)  # each record pins the configuration
    done = log.keys()
    todo = [t for t in tasks if task_key(*t) not in done]
    where = " on Ray" if executor == "ray" else ""
    what = "UMPNet's official episodes" if protocol == UMPNET else f"{per_cat} per category, {', '.join(splits)}"
    logger.info(f"{policy}: {len(tasks)} episodes ({what}), "
                f"{len(tasks) - len(todo)} already done, {len(todo)} to run, {workers} worker(s){where} -> {out}")
    # absolute paths: a Ray worker need not share this process's working directory
    worker = EpisodeWorker(policy, entry, checkpoint, seed, {**env_kwargs, "asset_root": asset_root},
                           None if record is None else str(Path(record).resolve()), record_episodes,
                           keypoint_diagnostics, replays)
    t0 = time.perf_counter()
    with log:
        for result in run_tasks(worker, todo, workers, "ep",
                                lambda r: {"success": r["success"], "category": r["category"]}, executor, address,
                                stall_timeout, connect_timeout):
            log.append(result)
    elapsed = time.perf_counter() - t0
    if todo:
        logger.info(f"ran {len(todo)} episodes in {elapsed:.0f} s ({60 * len(todo) / elapsed:.1f} episodes/min)")
    asked = {task_key(*t) for t in tasks}
    others = len(log.keys() - asked)
    if others:
        logger.info(f"{out} also holds {others} episodes outside this command's request; the summary leaves them out")
    rows = write_summary(out, f"{policy} ({what if protocol == UMPNET else ', '.join(splits)})", asked)
    logger.info((out / "summary.md").read_text())
    return rows


def umpnet_coverage(fits: list, refused: list, held: dict[str, tuple[int, int]]) -> str:
    """One line: how many of UMPNet's official episodes run here, per category, and how many are skipped and why."""
    total = sum(t for _, t in held.values())
    runs = Counter(spec.category for _, spec, _ in fits)
    reasons = Counter(record["category"] for record, _ in refused)
    absent = total - sum(h for h, _ in held.values())
    return (f"umpnet protocol: {len(fits)} of {total} official episodes run here ("
            + ", ".join(f"{c} {n}/{held[c][1]}" for c, n in runs.most_common())
            + f"); skipped: {absent} whose object the tree lacks, {len(refused)} whose object differs from UMPNet's "
            + "copy (" + ", ".join(f"{c} {n}" for c, n in sorted(reasons.items())) + ")")


def recording_request(out: Path, video: int, record: str | Path | None,
                      record_episodes: int | None) -> tuple[Path | None, int | None]:
    """(folder, first N episodes per category or None for all) to record, from ``run_benchmark``'s ``video``,
    ``record`` and ``record_episodes``; ``ValueError`` for a request that contradicts itself."""
    if video < 0 or (record_episodes is not None and record_episodes < 1):
        raise ValueError(f"--video must be >= 0 and --record-episodes >= 1, got {video} and {record_episodes}")
    if video and (record is not None or record_episodes is not None):
        raise ValueError("--video N stands for --record OUT/videos --record-episodes N: give one or the other")
    if video:
        return out / "videos", video
    if record_episodes is not None and record is None:
        raise ValueError("--record-episodes needs --record DIR (or use --video N)")
    return None if record is None else Path(record), record_episodes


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
            return (f"the folders list different episodes ({key}: "
                    + "; ".join(f"{f} {c.get(key)!r}" for f, c in configs.items()) + ")")
    shards = {f: c.get("shard") for f, c in configs.items()}
    counts = {s[1] for s in shards.values() if s is not None}
    if len(counts) > 1:
        return "the folders are shards of different counts (" + ", ".join(
            f"{f} {'unsharded' if s is None else f'{s[0]}/{s[1]}'}" for f, s in shards.items()) + ")"
    expected = [task_key(*t) for t in expected_tasks(next(iter(configs.values())))]
    missing = [k for k in expected if k not in {r["key"] for r in records}]
    if not missing:
        return None
    parts = [f"they hold {len(expected) - len(missing)} of the {len(expected)} episodes their config promises"]
    if counts and None not in shards.values():
        n = counts.pop()
        absent = sorted(set(range(n)) - {s[0] for s in shards.values()})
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
            raise ValueError(f"an incomplete or inconsistent shard set: {problem} (pass --allow-partial to merge "
                             f"what is there)")
        partial.extend([problem] if problem else [])

    try:
        ordered = merge_logs([Path(f) / LOG for f in folders], dest / LOG,
                             lambda r: (r["split"], r["category"], r["index"]), EPISODE_RECORD, whole_run)
    except (ValueError, FileNotFoundError) as exc:
        raise SystemExit(f"cannot merge into {dest}: {exc}") from None
    if partial:
        config["partial_merge"] = partial[0]
    prepare_folder(dest, config, GUARDED, log=LOG, schema=EPISODE_RECORD)
    note = f"A partial merge (--allow-partial): {partial[0]}." if partial else None
    write_summary(dest, f"{first['policy']} (merged)", note=note)
    logger.info(f"merged {len(ordered)} episodes from {len(folders)} folders -> {dest}")
    logger.info((dest / "summary.md").read_text())


def build_parser() -> argparse.ArgumentParser:
    p = command_parser(__doc__, "articulated-goal-benchmark")
    p.add_argument("--policy", help=f"policy to evaluate: {', '.join(POLICIES)}; ground truth with controlled "
                                    f"errors: {CORRUPTED_NAMES}, e.g. oracle-kp@sigma=0.02 (see below); a policy "
                                    f"of your own: {PLUGIN_NAMES}")
    p.add_argument("--checkpoint", help="model checkpoint for learned policies (default: the shipped one)")
    p.add_argument("--trust-checkpoint", action="store_true",
                   help="read the pickled objects of an SB3 checkpoint (they can run code: only for a file you "
                        "trust); without it the weights are read as data and a checkpoint that needs more is refused")
    p.add_argument("--split", default="all", choices=[*SPLITS, *TUNING_SPLITS, *SPLIT_GROUPS],
                   help="episode split (default: %(default)s = the three test splits; paper: test_seen and "
                        "test_unseen, the paper's 19 categories; val_novel: the novel categories to tune on)")
    p.add_argument("--categories", type=parse_list, help="comma-separated categories (default: all)")
    p.add_argument("--episodes-per-category", type=count(high=10**4), help="episodes per category (overrides --protocol)")
    p.add_argument("--protocol", default="quick", choices=PROTOCOLS,
                   help="quick = 10 episodes per category, full = the paper's 100, umpnet = UMPNet's 2,200 official "
                        "test episodes on the objects of --asset-root (default: %(default)s)")
    p.add_argument("--workers", type=positive_int, default=1, help="parallel worker processes (default: %(default)s)")
    add_executor_arguments(p)
    p.add_argument("--shard", type=parse_shard, help="run only shard i of n (i/n), for job arrays")
    p.add_argument("--seed", type=int, default=0, help="benchmark seed: selects the episode set (default: 0)")
    p.add_argument("--resolution", dest="camera_resolution", metavar="WxH", type=parse_resolution,
                   help="override the env's camera resolution, WxH")
    old_spelling(p, "--resolution", "--camera-resolution")
    add_point_source_argument(p)
    p.add_argument("--video", type=count(low=0), default=0, metavar="N",
                   help="record the first N episodes of each category to OUT/videos: short for --record OUT/videos "
                        "--record-episodes N (default: none)")
    p.add_argument("--asset-root", help="PartNet-Mobility tree for the env, as its asset_root: raw or UMPNet layout; "
                                        "--split all takes the test splits it has instances of (default: the "
                                        "bundled assets)")
    p.add_argument("--record", metavar="DIR",
                   help="save every episode (observations, actions, rewards, infos, and a GIF with the goal, the "
                        "suction point and drag, and the final state) to DIR (envs/recording.py)")
    p.add_argument("--record-episodes", type=positive_int, metavar="N",
                   help="with --record: only the first N episodes of each category (default: all)")
    p.add_argument("--keypoint-diagnostics", action="store_true",
                   help="record per step the error of the keypoints a keypoint policy acted on against the ground "
                        "truth (ACKD, ADD, chosen keypoint, suction displacement), and episode means")
    p.add_argument("--out", help="results folder (default: results/benchmark/<policy>)")
    p.add_argument("--merge", nargs="+", metavar="DIR", help="merge these shard folders into --out and exit; "
                                                              "refused unless they hold every episode of the run")
    p.add_argument("--allow-partial", action="store_true",
                   help="with --merge: merge the episodes the folders hold even when shards or episodes are missing "
                        "(the summary says which)")
    p.add_argument("--compare", nargs="+", metavar="DIR", help="write a comparison table of these runs and exit")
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
    check_executor_arguments(parser, args)
    try:
        policy_entry(args.policy)
    except ValueError as exc:
        parser.error(str(exc))
    try:
        split_cats = benchmark_splits(args.split, args.asset_root)
        if args.categories is not None:
            check_categories(args.categories, tuple(c for cats in split_cats.values() for c in cats),
                             f"split {args.split}")
    except (ValueError, FileNotFoundError) as exc:
        parser.error(str(exc))
    try:
        run_benchmark(args.policy, split=args.split, categories=args.categories,
                      episodes_per_category=args.episodes_per_category, protocol=args.protocol, seed=args.seed,
                      workers=args.workers, out=args.out, checkpoint=args.checkpoint, shard=args.shard,
                      camera_resolution=args.camera_resolution, asset_root=args.asset_root, video=args.video,
                      record=args.record, record_episodes=args.record_episodes, trust_checkpoint=args.trust_checkpoint,
                      keypoint_diagnostics=args.keypoint_diagnostics, executor=args.executor,
                      address=args.address, stall_timeout=args.stall_timeout, connect_timeout=args.connect_timeout,
                      point_source=args.point_source)
    except (ValueError, WorkerDied, Interrupted) as exc:  # one line, no traceback
        raise SystemExit(f"error: {exc}") from None


if __name__ == "__main__":
    main()
