"""Random suction interactions in ``ArticulatedGoal-v0``: the training data of the learned baselines.

    articulated-goal-collect --split train --out data/interactions --episodes 2000 --workers 2
    articulated-goal-collect --split train --out data/interactions --episodes 2000 --shard 3/8   # one array job
    articulated-goal-collect --split train --asset-root DIR --out data/interactions_real --episodes 200
    articulated-goal-collect --split train --out data/interactions --episodes 2000 --workers 32 --executor ray \
        --address HOST:6379                                                       # on a Ray cluster

Each collected episode resets the env on a protocol episode of the split (docs/paper_notes.md §8.2) and takes
``--interactions-per-episode`` random interactions: a suction point drawn on the observed cloud (with probability
``MOVABLE_POINT_PROB`` among the points of movable parts, as Where2Act samples "a random movable pixel",
docs/paper_notes.md §9.1, else anywhere), a drag direction drawn from the 64 Fibonacci directions (UMPNet's candidates)
and a drag length uniform in ``LENGTH_RANGE``. A file per episode, ``OUT/ep_<index>.npz``, holds the clouds before and
after every step, the goal cloud, the action, whether the gripper held the target part, the reward toward the episode's
goal and every joint value, so learners can relabel goals in hindsight (the state reached becomes the goal). The workers
(processes, or Ray actors elsewhere: docs/ray.md) send the episodes back and this process writes each file atomically;
existing ones are read back and skipped (a truncated or garbled one is collected again), so an interrupted run resumes.
``--asset-root`` is the env's (a PartNet-Mobility tree); the folder's config records it with a digest of the split's
instances, so a rerun on other assets is refused.
"""

from __future__ import annotations

import argparse
import logging
import os
import time
import zipfile
import zlib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from articulated_goal.baselines.directions import NUM_DIRECTIONS, fibonacci_sphere
from articulated_goal.common.cli import (
    add_camera_resolution_argument,
    add_executor_arguments,
    command_parser,
    old_spelling,
    parse_job_arguments,
    parse_shard,
    positive_int,
)
from articulated_goal.common.executor import (
    DEFAULT_CONNECT_TIMEOUT,
    DEFAULT_STALL_TIMEOUT,
    Interrupted,
    Worker,
    WorkerDied,
)
from articulated_goal.common.jobs import (
    check_executor,
    finished_file,
    join_cluster,
    prepare_folder,
    run_tasks,
    shard_tasks,
)
from articulated_goal.envs.assets.loader import assets_digest
from articulated_goal.envs.categories import SPLITS, check_training_split
from articulated_goal.envs.point_source import add_point_source_argument

logger = logging.getLogger(__name__)

MOVABLE_POINT_PROB = 0.8
LENGTH_RANGE = (0.05, 0.3)  # m; up to the env's drag limit
DEFAULT_RESOLUTION = (320, 240)  # 4x cheaper than the benchmark's 640x480; clouds are resampled to N points anyway
DEFAULT_NUM_POINTS = 2048
FORMAT_VERSION = 1
EPISODE_KEYS = (
    "clouds",
    "segmentation",
    "goal_cloud",
    "goal_segmentation",
    "qpos",
    "goal_qpos",
    "limits",
    "target_joint",
    "target_part",
    "joint_type",
    "action",
    "point_index",
    "direction_index",
    "length",
    "attached",
    "on_target",
    "reward",
    "normalized_distance",
    "category",
    "instance",
    "spec",
    "version",
)


def episode_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def random_action(obs: dict, rng: np.random.Generator, directions: np.ndarray) -> tuple[np.ndarray, int, int, float]:
    """(action, point index, direction index, length) of one random interaction."""
    cloud, seg = obs["pointcloud"], obs["segmentation"]
    movable = np.flatnonzero(seg >= 0)
    if len(movable) and rng.random() < MOVABLE_POINT_PROB:
        k = int(movable[rng.integers(len(movable))])
    else:
        k = int(rng.integers(len(cloud)))
    d = int(rng.integers(len(directions)))
    length = float(rng.uniform(*LENGTH_RANGE))
    return np.concatenate([cloud[k], directions[d] * length]).astype(np.float32), k, d, length


def collect_episode(env, index: int, seed: int, steps: int) -> dict[str, np.ndarray]:
    """Run one random-interaction episode; returns the arrays of its file."""
    s = episode_seed(seed, index)
    rng = np.random.default_rng(s)
    directions = fibonacci_sphere(NUM_DIRECTIONS)
    obs, info = env.reset(seed=s)
    base = env.unwrapped
    dof = base.object.articulation.dof
    # one entry per state: before, after each step
    states: dict[str, list] = {"clouds": [], "segs": [], "qpos": [], "nd": []}
    taken: dict[str, list] = {
        "action": [],
        "point": [],
        "dir": [],
        "length": [],
        "attached": [],
        "on_target": [],
        "reward": [],
    }

    def record_state(obs: dict, info: dict) -> None:
        states["clouds"].append(obs["pointcloud"])
        states["segs"].append(obs["segmentation"])
        states["qpos"].append(obs["qpos"][:dof])
        states["nd"].append(info["normalized_distance"])

    record_state(obs, info)
    for _ in range(steps):
        action, k, d, length = random_action(obs, rng, directions)
        obs, reward, terminated, truncated, info = env.step(action)
        record_state(obs, info)
        for key, value in zip(taken, (action, k, d, length, info["attached"], info["on_target_link"], reward)):
            taken[key].append(value)
        if terminated or truncated:
            break
    spec = base.episode.spec
    return {
        "clouds": np.stack(states["clouds"]).astype(np.float32),
        "segmentation": np.stack(states["segs"]).astype(np.int16),
        "goal_cloud": obs["goal_pointcloud"].astype(np.float32),
        "goal_segmentation": obs["goal_segmentation"].astype(np.int16),
        "qpos": np.stack(states["qpos"]).astype(np.float32),
        "goal_qpos": obs["goal_qpos"][:dof].astype(np.float32),
        "limits": base.object.limits.astype(np.float32),
        "target_joint": np.int64(spec.target_joint),
        "target_part": np.int64(base.target_link),
        "joint_type": np.array(base.joint_type),
        "action": np.asarray(taken["action"], np.float32).reshape(-1, 6),
        "point_index": np.asarray(taken["point"], np.int64),
        "direction_index": np.asarray(taken["dir"], np.int64),
        "length": np.asarray(taken["length"], np.float32),
        "attached": np.asarray(taken["attached"], bool),
        "on_target": np.asarray(taken["on_target"], bool),
        "reward": np.asarray(taken["reward"], np.float32),
        "normalized_distance": np.asarray(states["nd"], np.float32),
        "category": np.array(spec.category),
        "instance": np.array(spec.instance),
        "spec": np.array(spec.to_json()),
        "version": np.int64(FORMAT_VERSION),
    }


def episode_path(out: Path, index: int) -> Path:
    return out / f"ep_{index:06d}.npz"


def read_episode(path: Path) -> dict[str, np.ndarray]:
    """Every array of an episode file, read in full; ``ValueError`` for a truncated, garbled or foreign file."""
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as exc:
        raise ValueError(f"{path}: unreadable interaction file ({type(exc).__name__}: {exc})") from exc
    missing = [k for k in EPISODE_KEYS if k not in arrays]
    if missing:
        raise ValueError(f"{path}: not an interaction file, missing keys {missing}")
    if int(arrays["version"]) != FORMAT_VERSION:
        raise ValueError(f"{path}: interaction file format {int(arrays['version'])}, this code reads {FORMAT_VERSION}")
    return arrays


def save_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
    np.savez_compressed(tmp, **arrays)  # type: ignore[arg-type]  # numpy's stub: a key might be allow_pickle
    os.replace(tmp, path)


@dataclass
class CollectWorker(Worker):
    """A privileged env per process; a call collects one episode (the driver writes its file)."""

    split: str
    num_points: int
    resolution: tuple[int, int]
    seed: int
    steps: int
    asset_root: str | None = None
    point_source: str = "render"

    def setup(self) -> None:
        import articulated_goal.envs  # noqa: F401
        import gymnasium as gym
        import torch

        torch.set_num_threads(1)
        self.env = gym.make(
            "ArticulatedGoal-v0",
            split=self.split,
            asset_root=self.asset_root,
            num_points=self.num_points,
            camera_resolution=self.resolution,
            privileged=True,
            point_source=self.point_source,
        )

    def __call__(self, index: int) -> tuple[int, dict[str, np.ndarray]]:
        """Collect episode ``index``; returns it with the arrays of its file."""
        return index, collect_episode(self.env, index, self.seed, self.steps)


def collection_config(
    split: str,
    steps: int,
    seed: int,
    num_points: int,
    resolution: tuple[int, int],
    asset_root: str | None,
    point_source: str,
) -> dict:
    """What the folder's ``collect_config.json`` records, so a rerun with other settings or assets is refused."""
    config = {
        "split": split,
        "steps": steps,
        "seed": seed,
        "num_points": num_points,
        "resolution": list(resolution),
        "version": FORMAT_VERSION,
    }
    if point_source != "render":  # collections of before, all rendered, keep their config
        config["point_source"] = point_source
    if asset_root is not None:  # bundled collections of before keep their config
        config.update(asset_root=asset_root, assets=assets_digest(asset_root, [split]))
    return config


def write_episodes(out: Path, episodes: Iterable[tuple[int, dict[str, np.ndarray]]], count: int) -> None:
    """Write each of the ``count`` episodes' files as it arrives (``run_tasks`` collects them lazily), then log the
    time taken and how many of their interactions held the target part."""
    t0 = time.perf_counter()
    held = 0
    for index, arrays in episodes:
        save_atomic(episode_path(out, index), arrays)
        held += int(arrays["on_target"].sum())
    if count:
        logger.info(f"{count} episodes in {time.perf_counter() - t0:.0f} s; {held} interactions held the target part")


def collect(
    out: str | Path,
    split: str = "train",
    episodes: int = 100,
    steps: int = 4,
    seed: int = 0,
    num_points: int = DEFAULT_NUM_POINTS,
    resolution: tuple[int, int] = DEFAULT_RESOLUTION,
    shard: tuple[int, int] | None = None,
    workers: int = 1,
    asset_root: str | Path | None = None,
    executor: str = "local",
    address: str | None = None,
    stall_timeout: float = DEFAULT_STALL_TIMEOUT,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT,
    point_source: str = "render",
) -> Path:
    """Collect episodes ``0..episodes-1`` (or one shard of them) into ``out``; skips the files already there.
    ``asset_root`` is the env's (None: the bundled assets); ``executor``, ``address``: where the ``workers`` run,
    ``stall_timeout``, ``connect_timeout``: how long it waits (``common.jobs.run_tasks``); ``point_source`` the env's
    (pinned by the folder's config). A test split is refused
    (``ValueError``): the interactions train the learned baselines, as ``transporter.train`` refuses test
    sequences."""
    check_training_split(split, "--split")
    check_executor(executor, address)
    out = Path(out)
    asset_root = None if asset_root is None else str(Path(asset_root).expanduser().resolve())
    config = collection_config(split, steps, seed, num_points, resolution, asset_root, point_source)
    guarded = sorted(set(config) - {"asset_root"} | {"assets"})  # the digest, not the path the tree is at
    join_cluster(executor, address, connect_timeout)  # a cluster that does not answer: nothing written
    prepare_folder(out, config, guarded, name="collect_config.json", shard=shard)
    indices = shard_tasks(range(episodes), shard)
    todo = [i for i in indices if not finished_file(episode_path(out, i), read_episode)]
    logger.info(f"collecting {len(todo)} episodes ({len(indices) - len(todo)} already in {out})")
    width, height = resolution
    worker = CollectWorker(split, num_points, (width, height), seed, steps, asset_root, point_source)
    write_episodes(
        out,
        run_tasks(
            worker,
            todo,
            workers,
            "ep",
            executor=executor,
            address=address,
            stall_timeout=stall_timeout,
            connect_timeout=connect_timeout,
        ),
        len(todo),
    )
    return out


def build_parser() -> argparse.ArgumentParser:
    p = command_parser(__doc__, "articulated-goal-collect")
    p.add_argument(
        "--split",
        default="train",
        choices=SPLITS,
        help="env split to interact with; test splits are refused (default: %(default)s)",
    )
    p.add_argument("--out", required=True, help="output folder (one .npz per episode)")
    p.add_argument("--episodes", type=positive_int, required=True, help="number of episodes (indices 0..N-1)")
    p.add_argument(
        "--interactions-per-episode",
        dest="steps",
        metavar="N",
        type=positive_int,
        default=4,
        help="random interactions per episode (default: %(default)s)",
    )
    old_spelling(p, "--interactions-per-episode", "--steps")
    p.add_argument("--seed", type=int, default=0, help="base seed (default: %(default)s)")
    p.add_argument(
        "--num-points", type=positive_int, default=DEFAULT_NUM_POINTS, help="points per cloud (default: %(default)s)"
    )
    add_camera_resolution_argument(p, "camera WxH (default: 320x240)", default=DEFAULT_RESOLUTION)
    p.add_argument("--shard", type=parse_shard, help="collect only episodes i, i+n, ... (i/n), for job arrays")
    p.add_argument("--workers", type=positive_int, default=1, help="parallel worker processes (default: %(default)s)")
    add_executor_arguments(p)
    add_point_source_argument(p)
    p.add_argument(
        "--asset-root",
        help="PartNet-Mobility tree for the env, as its asset_root (default: the bundled "
        "assets); train only on train-category instances",
    )
    return p


def main(argv: list[str] | None = None) -> None:
    args = parse_job_arguments(build_parser(), argv)
    try:
        collect(
            args.out,
            args.split,
            args.episodes,
            args.steps,
            args.seed,
            args.num_points,
            args.camera_resolution,
            args.shard,
            args.workers,
            args.asset_root,
            args.executor,
            args.address,
            args.stall_timeout,
            args.connect_timeout,
            args.point_source,
        )
    except (ValueError, WorkerDied, Interrupted) as exc:  # a test split, bad categories or asset root, a killed worker
        raise SystemExit(f"collect: {exc}") from None


if __name__ == "__main__":
    main()
