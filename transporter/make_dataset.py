"""Generate perception sequences (docs/design.md §3.4): one object, one joint swept through its range, fused clouds
per state.

    articulated-goal-make-dataset --split train --out data/perception/train
    articulated-goal-make-dataset --split test_seen --out data/perception/test_seen --shard 0/4
    articulated-goal-make-dataset --split train --out data/perception/train_mesh --point-source mesh
    articulated-goal-make-dataset --split train --out data/perception/train --workers 32 --executor ray \
        --address HOST:6379                                                       # on a Ray cluster

For each instance and sequence k: a random yaw U(±45°), UMPNet's initial-value rule for every movable joint
(``envs.episodes.sample_initial_qpos``), then one movable joint, drawn uniformly (the authors always took the first:
docs/paper_notes.md §3.1), is set to lower + f·range for T fractions f evenly spaced in [0.1, 1.0] (the authors used
31 states 0.10…1.00). Each state is rendered by the env's three cameras (``envs.cameras``), fused, and sampled to N
points; ``--point-source mesh`` takes the env's mesh samples the cameras see instead (``envs/mesh_points.py``, as
``ArticulatedGoal-v0(point_source="mesh")`` observes: a fast approximation, docs/design.md §3.14). Everything is
deterministic in (seed, split, category, instance, k), so shards and reruns give the same files. The workers
(processes, or Ray actors elsewhere: docs/ray.md) send the sequences back and this process writes each file
atomically; a rerun skips the files that exist and read back whole (others are regenerated); ``--shard i/n`` takes
every n-th task.
Format: ``transporter.sequences``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
import zlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from articulated_goal.common.cli import (
    add_camera_resolution_argument,
    add_executor_arguments,
    command_parser,
    count,
    old_spelling,
    parse_job_arguments,
    parse_shard,
    positive_int,
)
from articulated_goal.common.executor import Interrupted, Worker, WorkerDied
from articulated_goal.common.jobs import finished_file, prepare_folder, run_tasks, shard_tasks
from articulated_goal.envs.assets.loader import AssetInstance, list_instances
from articulated_goal.envs.cameras import DepthCameraRig, sample_points
from articulated_goal.envs.categories import SPLITS
from articulated_goal.envs.episodes import sample_initial_qpos, sample_yaw
from articulated_goal.envs.mesh_points import MeshPointSource
from articulated_goal.envs.point_source import add_point_source_argument
from articulated_goal.envs.scene import ArticulatedScene
from articulated_goal.envs.task import capture_cloud
from articulated_goal.transporter.sequences import load_sequence, save_sequence, sequence_path

logger = logging.getLogger(__name__)

DEFAULT_FRAMES = 11  # 0.1..1.0 in steps of 0.09 of the range: the authors' 31 states cost too much on 2 cores
DEFAULT_POINTS = 4096
DEFAULT_CAMERA_RESOLUTION = (640, 480)  # the env's default (envs.articulated_goal_env)
SWEEP_FRACTIONS = (0.1, 1.0)  # authors: np.arange(0.1, 1.0, 0.03) -> 0.10..1.00 (docs/paper_notes.md §3.1)
# Enough test sequences for 100 evaluation pairs per category from 6 (seen) or 8 (unseen) instances with distinct
# objects and poses; training gets two sweeps per instance (different joint, yaw and other joints).
DEFAULT_SEQUENCES_PER_INSTANCE = {
    "train": 2,
    "val": 2,
    "test_seen": 4,
    "test_unseen": 3,
    "val_novel": 3,
    "test_novel": 3,
}  # novel splits: 8 instances each, as test_unseen


@dataclass(frozen=True)
class Task:
    """One sequence to generate."""

    instance: AssetInstance
    k: int

    def path(self, out: Path) -> Path:
        return sequence_path(out, self.instance.category, self.instance.instance, self.k)


def sequence_seed(seed: int, split: str, category: str, instance: str, k: int) -> int:
    """The RNG seed of one sequence: fixed by its identity, independent of sharding and order."""
    return zlib.crc32(f"{seed}/{split}/{category}/{instance}/{int(k)}".encode())


def sweep_fractions(frames: int) -> np.ndarray:
    if frames < 2:
        raise ValueError(f"a sequence needs at least 2 frames, got {frames}")
    return np.linspace(*SWEEP_FRACTIONS, frames)


def make_tasks(
    split: str, categories: list[str] | None, sequences_per_instance: int, asset_root: str | None = None
) -> list[Task]:
    if sequences_per_instance < 1:
        raise ValueError(f"--sequences-per-instance must be positive, got {sequences_per_instance}")
    instances = list_instances(asset_root, split, categories)
    return [Task(inst, k) for inst in instances for k in range(sequences_per_instance)]


class SequenceRenderer:
    """A scene and camera rig (or the mesh source) reused across sequences (building them is the expensive part)."""

    def __init__(self, camera_resolution: tuple[int, int], point_source: str = "render") -> None:
        self.world = ArticulatedScene(lights=False)  # position/segmentation images need no light or floor
        self.mesh_points = MeshPointSource(camera_resolution) if point_source == "mesh" else None
        self.rig = DepthCameraRig(self.world.scene, camera_resolution) if self.mesh_points is None else None

    def render(self, instance: AssetInstance, rng: np.random.Generator, frames: int, points: int) -> dict:
        """One sequence of ``instance`` (see the module docstring), as the dict ``save_sequence`` writes."""
        yaw = sample_yaw(rng)
        obj = self.world.load(instance, yaw)
        qpos = sample_initial_qpos(rng, obj.limits, obj.movable_joints)
        joint = int(obj.movable_joints[rng.integers(len(obj.movable_joints))])
        lo, hi = obj.limits[joint]
        moving_link = obj.link_of_joint[joint]
        part_of_link = np.asarray(obj.part_of_link, dtype=np.int64)
        fractions = sweep_fractions(frames)
        clouds, labels, qs, poses = [], [], [], []
        for f in fractions:
            qpos[joint] = lo + f * (hi - lo)
            self.world.set_qpos(qpos)
            cloud = capture_cloud(obj, self.rig, self.mesh_points)
            if len(cloud.points) == 0:
                raise RuntimeError(
                    f"{instance.urdf}: the cameras see no point of the object at yaw {yaw:.3f}, "
                    f"joint {joint} at {f:.2f} of its range"
                )
            idx = sample_points(cloud, points, rng)
            clouds.append(cloud.points[idx])
            labels.append(part_of_link[cloud.link_index[idx]])
            qs.append(self.world.qpos())
            poses.append(obj.links[moving_link].entity_pose.to_transformation_matrix())
        return {
            "points": np.stack(clouds),
            "link_index": np.stack(labels),
            "qpos": np.stack(qs),
            "moving_link_pose": np.stack(poses),
            "fractions": fractions,
            "joint_index": joint,
            "moving_link": moving_link,
            "joint_type": obj.joint_types[joint],
            "category": instance.category,
            "instance": instance.instance,
            "yaw": yaw,
        }


# ------------------------------------------------------------------------------------------------ workers
@lru_cache(maxsize=2)
def _renderer(camera_resolution: tuple[int, int], point_source: str = "render") -> SequenceRenderer:
    """One renderer per process, resolution and point source: a new scene's first pictures cost seconds (pipeline
    set-up)."""
    return SequenceRenderer(camera_resolution, point_source)


@dataclass
class SequenceWorker(Worker):
    """Renders tasks of one run with the process's renderer (the driver writes the files)."""

    split: str
    seed: int
    frames: int
    points: int
    camera_resolution: tuple[int, int]
    point_source: str = "render"

    def setup(self) -> None:
        self.renderer = _renderer(self.camera_resolution, self.point_source)

    def __call__(self, task: Task) -> tuple[Task, dict]:
        rng = np.random.default_rng(
            sequence_seed(self.seed, self.split, task.instance.category, task.instance.instance, task.k)
        )
        return task, self.renderer.render(task.instance, rng, self.frames, self.points)


# ------------------------------------------------------------------------------------------------ driver
def generate(args: argparse.Namespace) -> None:
    out = Path(args.out)
    per_instance = (
        DEFAULT_SEQUENCES_PER_INSTANCE[args.split]
        if args.sequences_per_instance is None
        else args.sequences_per_instance
    )
    tasks = make_tasks(args.split, args.categories, per_instance, args.asset_root)
    config = {
        "split": args.split,
        "categories": args.categories,
        "asset_root": args.asset_root,
        "sequences_per_instance": per_instance,
        "frames": args.frames,
        "points": args.points,
        "camera_resolution": list(args.camera_resolution),
        "seed": args.seed,
    }
    if args.point_source != "render":  # the default stays out of the config: folders of earlier runs resume unchanged
        config["point_source"] = args.point_source
    prepare_folder(out, config, shard=args.shard)
    tasks = shard_tasks(tasks, args.shard)
    todo = [t for t in tasks if not finished_file(t.path(out), load_sequence)]
    logger.info(
        f"{args.split}: {len(tasks)} sequences ({per_instance} per instance, {args.frames} frames, "
        f"{args.points} points), {len(tasks) - len(todo)} already done, {len(todo)} to generate -> {out}"
    )
    worker = SequenceWorker(
        args.split, args.seed, args.frames, args.points, tuple(args.camera_resolution), args.point_source
    )
    t0 = time.perf_counter()
    for task, seq in run_tasks(
        worker,
        todo,
        args.workers,
        "seq",
        executor=args.executor,
        address=args.address,
        stall_timeout=args.stall_timeout,
        connect_timeout=args.connect_timeout,
    ):
        save_sequence(task.path(out), seq)
    elapsed = time.perf_counter() - t0
    size = sum(t.path(out).stat().st_size for t in tasks if t.path(out).exists())
    logger.info(
        f"generated {len(todo)} sequences in {elapsed:.0f} s"
        + (f" ({elapsed / len(todo):.1f} s each)" if todo else "")
        + f"; {len(tasks)} sequences of this run take {size / 2**20:.1f} MiB on disk"
    )


def build_parser() -> argparse.ArgumentParser:
    p = command_parser(__doc__, "articulated-goal-make-dataset")
    p.add_argument("--split", required=True, choices=SPLITS, help="instance split to render")
    p.add_argument("--out", required=True, help="output folder (files go to OUT/<Category>/<instance>_<k>.npz)")
    p.add_argument("--categories", type=lambda s: s.split(","), help="comma-separated categories (default: all)")
    p.add_argument("--asset-root", help="PartNet-Mobility folder (default: the bundled procedural assets)")
    p.add_argument(
        "--sequences-per-instance",
        type=positive_int,
        help=f"sequences per instance (default per split: {DEFAULT_SEQUENCES_PER_INSTANCE})",
    )
    p.add_argument(
        "--frames-per-sequence",
        dest="frames",
        metavar="N",
        type=count(low=2),
        default=DEFAULT_FRAMES,
        help="states per sequence (default: %(default)s)",
    )
    old_spelling(p, "--frames-per-sequence", "--frames")
    p.add_argument(
        "--num-points",
        dest="points",
        metavar="N",
        type=positive_int,
        default=DEFAULT_POINTS,
        help="points per frame (default: %(default)s)",
    )
    old_spelling(p, "--num-points", "--points")
    add_camera_resolution_argument(
        p, "camera resolution WxH (default: 640x480, the env's)", default=DEFAULT_CAMERA_RESOLUTION
    )
    add_point_source_argument(p)
    p.add_argument("--shard", type=parse_shard, help="generate only shard i of n (i/n), for job arrays")
    p.add_argument("--seed", type=int, default=0, help="data seed (default: %(default)s)")
    p.add_argument("--workers", type=positive_int, default=1, help="parallel worker processes (default: %(default)s)")
    add_executor_arguments(p)
    return p


def main(argv: list[str] | None = None) -> None:
    args = parse_job_arguments(build_parser(), argv)
    try:
        generate(args)
    except (ValueError, FileNotFoundError, WorkerDied, Interrupted) as exc:  # bad categories or asset root, a lost
        # worker, a signal: one line
        sys.exit(f"make_dataset: {exc}")


if __name__ == "__main__":
    main()
