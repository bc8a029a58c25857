"""Train the 3D Implicit Transporter on perception sequences (docs/design.md §3.4), self-supervised.

    articulated-goal-train-transporter --preset cpu --data data/perception/train --val-data data/perception/val \\
        --out runs/transporter_cpu
    articulated-goal-train-transporter --preset cpu ... --out runs/transporter_cpu --resume      # after an interruption
    articulated-goal-train-transporter --preset cpu ... --out runs/cpu3 --init-from runs/transporter_cpu/best.pt  # anew
    torchrun --nproc_per_node 4 -m articulated_goal.transporter.train --preset paper ... --out runs/paper  # 4 GPUs

Adam with one ×0.1 step decay at 60% of the steps (the authors' epoch 30 of 50, docs/paper_notes.md §6.1) or, with
``--time-limit``, at 60% of the time limit if that comes first. ``--data`` and ``--val-data`` take several sequence
folders (e.g. procedural and real PartNet-Mobility ones); each folder's ``config.json`` must name the ``train``
(resp. ``val``) split, and the checkpoint's metadata records the mix (folders, splits, asset roots, sequences per
category). Every ``val_every`` steps the loss on a fixed, seeded subset of the disjoint val split is measured
(docs/paper_notes.md §6.2 B4). The loop, ``OUT/best.pt`` / ``OUT/last.pt`` / ``OUT/step_<k>.pt``, exact resume
(the sample stream restarts at the next sample), ``OUT/log.csv``, autocast (``--precision``) and save on Ctrl-C or
SIGTERM are ``common.training``'s (docs/design.md §3.7); under ``torchrun`` each process drives one GPU with DDP and
SyncBatchNorm. ``--init-from`` starts a new run (fresh optimizer and schedule) from the weights of an earlier one of
the same model, e.g. the shipped checkpoint, which has no optimizer state to resume; the new run's metadata keeps
the earlier one's steps, wall time and data mix under ``init_from``, and every checkpoint the ``cumulative_step``.
``--holdout-data`` leaves three train categories out for model selection (``envs.categories.HOLDOUT_CATEGORIES``);
``--triplets`` and the augmentation options change how samples are drawn (recorded under ``recipe``); see
docs/results.md, "Generalization to unseen categories".
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch
from articulated_goal.common.checkpoint import CheckpointError
from articulated_goal.common.cli import (
    STEPS,
    CommandParser,
    add_device_argument,
    command_parser,
    count,
    old_spelling,
    positive_int,
)
from articulated_goal.common.distributed import Distributed
from articulated_goal.common.precision import PRECISIONS, without_autocast
from articulated_goal.common.training import LossFn, Schedule, TrainingJob, previous_run
from articulated_goal.common.training import train as run_training
from articulated_goal.envs.categories import HOLDOUT_CATEGORIES
from articulated_goal.transporter.augment import Augmentation
from articulated_goal.transporter.checkpoint import FORMAT, build_model, read_checkpoint
from articulated_goal.transporter.config import PRESETS, TrainConfig, TransporterConfig, get_preset
from articulated_goal.transporter.dataset import TRIPLET_RULES, SampleStream, TripletDataset
from articulated_goal.transporter.losses import transporter_loss
from articulated_goal.transporter.model import Transporter
from articulated_goal.transporter.sequences import list_sequences
from torch.utils.data import DataLoader


def describe_data(roots: list[str], split: str, categories: tuple[str, ...] | None = None) -> list[dict]:
    """Each sequence folder's split, asset root and sequences per category (only ``categories`` if given);
    refuses a folder of another split."""
    mix = []
    for root in roots:
        config_path = Path(root) / "config.json"
        if not config_path.is_file():
            raise SystemExit(f"{root}: no config.json (not a folder written by transporter.make_dataset)")
        made = json.loads(config_path.read_text())
        if made.get("split") != split:
            raise SystemExit(
                f"{root} holds {made.get('split')!r} sequences; this argument takes {split!r} ones "
                f"(never train or validate on test instances)"
            )
        counts = {
            c: len(list_sequences(root, [c]))
            for c in sorted(d.name for d in Path(root).iterdir() if d.is_dir())
            if categories is None or c in categories
        }
        mix.append(
            {
                "folder": str(root),
                "split": split,
                "asset_root": made.get("asset_root"),
                "resolution": made.get("camera_resolution"),
                "sequences": sum(counts.values()),
                "sequences_per_category": counts,
            }
        )
    return mix


def training_resolution(mix: list[dict]) -> list[int] | None:
    """The camera resolution of the training sequences, what every tool reads off the checkpoint
    (``transporter.checkpoint.checkpoint_settings``); None when the folders differ or one did not record it."""
    found = {tuple(m["resolution"]) if m["resolution"] else None for m in mix}
    only = found.pop() if len(found) == 1 else None
    return list(only) if only is not None else None


def resolve_config(args: argparse.Namespace, out: Path) -> tuple[TransporterConfig, dict | None]:
    """The run's config (a preset with CLI overrides, or the stored one on --resume) and the resume payload."""
    if args.lr is not None and not args.lr > 0:
        raise SystemExit(f"--lr must be positive, got {args.lr}")
    payload = previous_run(out, args.resume, read_checkpoint)
    if payload is None:
        cfg = get_preset(args.config)
        train = cfg.train
        if args.max_steps:
            train = replace(train, max_steps=args.max_steps)
        if args.batch_size:
            train = replace(train, batch_size=args.batch_size)
        if args.lr:
            train = replace(train, lr=args.lr)
        return replace(cfg, train=train), None
    cfg = payload["config"]
    if cfg.name != args.config:
        raise SystemExit(f"--resume: {out / 'last.pt'} was trained with config {cfg.name!r}, not {args.config!r}")
    if args.batch_size and args.batch_size != cfg.train.batch_size:
        raise SystemExit(f"--resume: the run uses batch size {cfg.train.batch_size}; it cannot change on resume")
    if args.lr and args.lr != cfg.train.lr:
        raise SystemExit(f"--resume: the run uses learning rate {cfg.train.lr}; it cannot change on resume")
    if args.max_steps:
        cfg = replace(cfg, train=replace(cfg.train, max_steps=args.max_steps))
    return cfg, payload


def initial_weights(path: str, cfg: TransporterConfig) -> tuple[Transporter, dict]:
    """The model of an earlier run's checkpoint ``path`` to start a new run from, and what the new run records of
    it (``init_from``: its steps, wall time, data mix and commit, and in ``cumulative_step`` / ``cumulative_wall_s``
    those of every run before the new one); refuses a file of another model than ``cfg``'s."""
    try:
        payload = read_checkpoint(path)
    except CheckpointError as exc:
        raise SystemExit(f"--init-from: {exc}") from exc
    if payload["config"].model != cfg.model:
        raise SystemExit(
            f"--init-from: {path} holds a {payload['config'].name!r} model, which differs from the "
            f"{cfg.name!r} preset's; start from a checkpoint of the same model"
        )
    meta = payload["meta"]
    earlier = meta.get("init_from") or {}  # that run may itself have started from another one
    record = {
        "path": str(path),
        "config_name": payload["config"].name,
        "step": meta.get("step"),
        "wall_s": meta.get("wall_s"),
        "data_mix": meta.get("data_mix"),
        "git_commit": meta.get("git_commit"),
        "cumulative_step": meta.get("step", 0) + earlier.get("cumulative_step", 0),
        "cumulative_wall_s": meta.get("wall_s", 0.0) + earlier.get("cumulative_wall_s", 0.0),
    }
    return build_model(payload, path), record


# the shipped checkpoints' recipe
PLAIN_RECIPE: dict[str, Any] = {"triplets": "gap", "augmentation": Augmentation().to_dict(), "holdout_categories": []}


def data_recipe(args: argparse.Namespace, payload: dict | None) -> dict:
    """How the run draws its samples: triplet rule, augmentation and held-out categories (``HOLDOUT_CATEGORIES``
    when ``--holdout-data`` is given). A resumed run keeps its own and refuses a different one."""
    try:
        aug = Augmentation(
            tilt=math.radians(args.tilt),
            scale=args.scale,
            dropout=args.dropout,
            depth_noise=args.depth_noise,
            view_dropout=args.view_dropout,
            sparse=args.sparse,
        )
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    recipe = {
        "triplets": args.triplets,
        "augmentation": aug.to_dict(),
        "holdout_categories": list(HOLDOUT_CATEGORIES) if args.holdout_data else [],
    }
    stored = payload["meta"].get("recipe") if payload else None
    if payload is not None:
        stored = stored or PLAIN_RECIPE  # a run from before the recipe options drew its samples this way
        if stored != recipe:
            raise SystemExit(
                f"--resume: the run was trained with {stored}; pass the same triplet rule, "
                f"augmentation and --holdout-data (got {recipe})"
            )
    return recipe


def seen_categories(folders: list[str]) -> tuple[str, ...]:
    """The categories of the sequence ``folders`` less ``HOLDOUT_CATEGORIES``: what a run with held-out categories
    trains and validates on."""
    found = {d.name for root in folders for d in Path(root).iterdir() if d.is_dir()}
    return tuple(sorted(found - set(HOLDOUT_CATEGORIES)))


def triplet_sets(
    cfg: TransporterConfig, data: list[str], val_data: list[str], seen: tuple[str, ...] | None, recipe: dict
) -> tuple[TripletDataset, TripletDataset]:
    """The training triplets, drawn by ``recipe``'s rule and augmentation, and the fixed, seeded val subset."""
    tc = cfg.train
    train_set = TripletDataset(
        data,
        cfg.data,
        tc.seed,
        categories=seen,
        aug=Augmentation.from_dict(recipe["augmentation"]),
        triplet_rule=recipe["triplets"],
    )
    val_set = TripletDataset(val_data, cfg.data, tc.seed, val_size=tc.val_samples, categories=seen)
    return train_set, val_set


def triplet_loss(tc: TrainConfig) -> LossFn:
    """The Transporter's loss on a batch of triplets; only the forward pass is autocast (common/precision.py)."""

    def loss(net: torch.nn.Module, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        outputs = net(batch["pc1"], batch["pc2"], batch["pc3"], batch["queries"])
        with without_autocast(batch["labels"].device):
            return transporter_loss(outputs, batch["labels"], tc)

    return loss


def run_meta(
    cfg: TransporterConfig,
    data: list[str],
    val_data: list[str],
    holdout_data: list[str] | None,
    data_mix: dict,
    recipe: dict,
    train_set: TripletDataset,
    val_set: TripletDataset,
) -> dict:
    """What every checkpoint of the run records of its data: folders, mix, recipe, resolution and sizes."""
    return {
        "config_name": cfg.name,
        "resolution": training_resolution(data_mix["train"]),
        "data": [str(d) for d in data],
        "val_data": [str(d) for d in val_data],
        "holdout_data": [str(d) for d in holdout_data or []],
        "data_mix": data_mix,
        "recipe": recipe,
        "train_sequences": len(train_set.paths),
        "val_sequences": len(val_set.paths),
        "val_samples": len(val_set),
    }


def transporter_job(
    cfg: TransporterConfig,
    model: Transporter,
    data: list[str],
    val_data: list[str],
    dist: Distributed,
    workers: int,
    recipe: dict | None = None,
    holdout_data: list[str] | None = None,
) -> TrainingJob:
    """The Transporter's batches (triplets of sequence frames, docs/design.md §3.4) and loss for ``common.training``;
    each rank takes every ``world``-th sample of one global stream, so a resumed run continues it exactly. With
    ``holdout_data`` (val-split folders), the categories of ``HOLDOUT_CATEGORIES`` are left out of training and
    validation, and their sequences in ``holdout_data`` give a ``holdout`` loss beside the val loss (the
    leave-categories-out model selection, docs/results.md, "Generalization to unseen categories")."""
    tc = cfg.train
    recipe = recipe or PLAIN_RECIPE
    seen = seen_categories([*data, *val_data]) if holdout_data else None
    data_mix = {"train": describe_data(data, "train", seen), "val": describe_data(val_data, "val", seen), **recipe}
    train_set, val_set = triplet_sets(cfg, data, val_data, seen, recipe)
    loader_kw: dict[str, Any] = dict(
        batch_size=tc.batch_size, num_workers=workers, pin_memory=dist.device.type == "cuda"
    )
    extra_val: dict[str, Iterable[dict[str, torch.Tensor]]] = {}
    if holdout_data:
        data_mix["holdout"] = describe_data(holdout_data, "val", HOLDOUT_CATEGORIES)
        held = TripletDataset(holdout_data, cfg.data, tc.seed, val_size=tc.val_samples, categories=HOLDOUT_CATEGORIES)
        extra_val["holdout"] = DataLoader(held, sampler=range(dist.rank, len(held), dist.world), **loader_kw)

    def batches(step: int) -> DataLoader:
        stream = SampleStream(start=step * tc.batch_size * dist.world, rank=dist.rank, world=dist.world)
        return DataLoader(train_set, sampler=stream, persistent_workers=workers > 0, **loader_kw)

    meta = run_meta(cfg, data, val_data, holdout_data, data_mix, recipe, train_set, val_set)
    return TrainingJob(
        model=model,
        fmt=FORMAT,
        config=cfg.to_dict(),
        batches=batches,
        val_batches=DataLoader(val_set, sampler=range(dist.rank, len(val_set), dist.world), **loader_kw),
        loss=triplet_loss(tc),
        samples_per_step=tc.batch_size * dist.world,
        meta=meta,
        shown=("occ_t", "corr"),
        extra_val=extra_val,
    )


def train(args: argparse.Namespace) -> Path:
    """Run the command line ``args`` (see :func:`build_parser`); returns the run folder."""
    out = Path(args.out)
    dist = Distributed(args.threads, args.device)
    cfg, payload = resolve_config(args, out)
    tc = cfg.train
    torch.manual_seed(tc.seed)
    init_from = payload["meta"].get("init_from") if payload else None
    if payload:
        if args.init_from:
            raise SystemExit("--init-from starts a new run; --resume continues one (it keeps its own start)")
        model = build_model(payload, out / "last.pt")
    elif args.init_from:
        model, init_from = initial_weights(args.init_from, cfg)
    else:
        model = Transporter(cfg.model)
    job = transporter_job(
        cfg, model, args.data, args.val_data, dist, args.workers, data_recipe(args, payload), args.holdout_data
    )
    if init_from:
        job.meta["init_from"] = init_from
        job.steps_before = init_from.get("cumulative_step", 0)
    schedule = Schedule(
        max_steps=tc.max_steps,
        lr=tc.lr,
        weight_decay=tc.weight_decay,
        val_every=tc.val_every,
        lr_drop=tc.lr_drop,
        lr_drop_at=tc.lr_drop_at,
        time_limit=args.time_limit,
        precision=args.precision,
        log_every=args.log_every,
        keep_every=args.keep_every,
    )
    run_training(job, schedule, out, dist, payload)
    return out


def _add_data_arguments(p: CommandParser) -> None:
    """The preset and the sequence folders, and how training triplets are drawn from them."""
    p.add_argument("--preset", dest="config", required=True, choices=sorted(PRESETS), help="network/training preset")
    old_spelling(p, "--preset", "--config")
    p.add_argument(
        "--data",
        required=True,
        nargs="+",
        help="training sequence folders of the train split (e.g. data/perception/train)",
    )
    p.add_argument(
        "--val-data",
        required=True,
        nargs="+",
        help="validation sequence folders of the val split, disjoint instances (data/perception/val)",
    )
    p.add_argument(
        "--holdout-data",
        nargs="+",
        metavar="DIR",
        help="val-split sequence folders: leave the categories "
        + ", ".join(HOLDOUT_CATEGORIES)
        + " out of --data and --val-data and report their loss on these folders (split 'holdout')",
    )
    p.add_argument(
        "--triplets",
        choices=TRIPLET_RULES,
        default="gap",
        help="training triplets: gap (consecutive joint changes in the preset's gap range), benchmark "
        "(ends at a benchmark episode's goal and start, envs.episodes) or both (default: %(default)s)",
    )


def _add_augmentation_arguments(p: CommandParser) -> None:
    """The augmentation of training samples (transporter.augment)."""
    aug = p.add_argument_group("augmentation (training samples only; transporter.augment)")
    aug.add_argument("--tilt", type=float, default=0.0, help="max tilt after the yaw, degrees (default: 0)")
    aug.add_argument("--scale", type=float, default=0.0, help="per-axis scale U(1 ± SCALE) (default: 0)")
    aug.add_argument(
        "--dropout", type=float, default=0.0, help="probability per frame of a hole of 20%% of the points (default: 0)"
    )
    aug.add_argument("--depth-noise", type=float, default=0.0, help="noise along the camera rays, m (default: 0)")
    aug.add_argument(
        "--view-dropout",
        type=float,
        default=0.0,
        help="probability per sample of losing the points nearest to one camera (default: 0)",
    )
    aug.add_argument(
        "--sparse",
        type=float,
        default=1.0,
        help="keep U(SPARSE, 1) of each frame's points before resampling (default: 1)",
    )


def _add_run_arguments(p: CommandParser) -> None:
    """The run folder, its length and learning rate, and where it starts from."""
    p.add_argument("--out", required=True, help="run folder: best.pt, last.pt, log.csv")
    p.add_argument("--steps", dest="max_steps", metavar="N", type=STEPS, help="optimizer steps (default: the preset's)")
    old_spelling(p, "--steps", "--max-steps")
    p.add_argument("--batch-size", type=positive_int, help="samples per step and process (default: the preset's)")
    p.add_argument(
        "--lr",
        type=float,
        help="Adam learning rate before the drop (default: the preset's; e.g. the preset's final 1e-4 "
        "for a short fine-tune with --init-from)",
    )
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last.pt")
    p.add_argument(
        "--init-from",
        metavar="CKPT",
        help="start a new run from the weights of CKPT (same model; fresh optimizer and schedule)",
    )


def _add_compute_arguments(p: CommandParser) -> None:
    """Time limit, loader processes, threads, device, precision and how often to log and keep weights."""
    p.add_argument("--time-limit", type=float, help="stop cleanly (validate, save) after this many minutes")
    p.add_argument(
        "--loader-workers",
        dest="workers",
        metavar="N",
        type=count(low=0),
        default=0,
        help="data-loader worker processes (default: %(default)s)",
    )
    old_spelling(p, "--loader-workers", "--workers")
    p.add_argument("--threads", type=positive_int, default=2, help="torch CPU threads (default: %(default)s)")
    add_device_argument(p)
    p.add_argument(
        "--precision",
        default="auto",
        choices=PRECISIONS,
        help="autocast: auto = bf16 where the GPU or CPU computes it natively, else fp32 (fp16 on older "
        "GPUs); default: %(default)s",
    )
    p.add_argument("--log-every", type=positive_int, default=10, help="steps between log rows (default: %(default)s)")
    p.add_argument(
        "--keep-every", type=positive_int, help="also keep the weights every this many steps (OUT/step_<k>.pt)"
    )


def build_parser() -> argparse.ArgumentParser:
    p = command_parser(__doc__, "articulated-goal-train-transporter")
    _add_data_arguments(p)
    _add_augmentation_arguments(p)
    _add_run_arguments(p)
    _add_compute_arguments(p)
    return p


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    train(args)


if __name__ == "__main__":
    main()
