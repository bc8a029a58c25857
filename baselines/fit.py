"""Training of the learned manipulation baselines (inverse, where2act) on random interactions: their batches, their
command line and their train/val split; the loop, checkpoints, log and resume are ``common.training``'s
(docs/design.md §3.7).

Step k's batch is drawn with ``np.random.default_rng([seed, k])``, so a resumed run sees the batches an
uninterrupted one would have; the validation batches are drawn once from their own seeded generator. ``OUT/best.pt``
(weights only) is the file to ship.
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn as nn
from articulated_goal.baselines.interactions import InteractionData, load_interactions
from articulated_goal.baselines.pair_encoder import PairModel
from articulated_goal.common.checkpoint import read_model_checkpoint
from articulated_goal.common.cli import STEPS, add_device_argument, command_parser, positive_int
from articulated_goal.common.distributed import Distributed
from articulated_goal.common.precision import PRECISIONS
from articulated_goal.common.training import Schedule, TrainingJob, previous_run, train
from articulated_goal.envs.categories import check_training_split

logger = logging.getLogger(__name__)

VAL_EVERY_NTH_EPISODE = 20  # episodes e with e % 20 == 0 are held out for validation

Batch = dict[str, torch.Tensor]


@dataclass(frozen=True)
class FitConfig:
    steps: int = 1500
    batch_size: int = 16
    lr: float = 1e-3
    weight_decay: float = 1e-5  # Where2Act's (docs/paper_notes.md §9.2)
    val_every: int = 250
    val_batches: int = 8
    seed: int = 0
    threads: int = 2
    device: str | None = None  # None: the GPU if there is one (common.distributed)
    time_limit: float | None = None  # minutes
    precision: str = "fp32"  # not "auto": the baselines' results were trained in fp32
    keep_every: int | None = None


@dataclass(frozen=True)
class Baseline:
    """What a baseline's training script names: its model class (``baselines.pair_encoder.PairModel``, which names
    its checkpoint format and config dataclass), batches and loss, which interactions are its examples (a boolean
    mask) and how to describe the data in one line."""

    model: type[PairModel]
    make_batch: Callable[..., Batch]  # (data, indices, rng, cfg)
    loss: Callable[[Any, Batch], dict[str, torch.Tensor]]  # (a model of class ``model``, batch)
    examples: Callable[[InteractionData], np.ndarray]
    describe: Callable[[InteractionData], str]


def fit_parser(doc: str, command: str, num_points: int) -> argparse.ArgumentParser:
    """The command line of a baseline's training script ``command`` (data, run folder, FitConfig fields, points per
    cloud)."""
    d = FitConfig()
    p = command_parser(doc, command)
    p.add_argument(
        "--data",
        required=True,
        nargs="+",
        help="interaction folders written by baselines.collect (several: their episodes together, e.g. "
        "the bundled assets' and a PartNet-Mobility tree's train split)",
    )
    p.add_argument("--out", required=True, help="run folder (best.pt, last.pt, log.csv)")
    p.add_argument("--steps", type=STEPS, default=d.steps, help="optimizer steps (default: %(default)s)")
    p.add_argument("--batch-size", type=positive_int, default=d.batch_size, help="default: %(default)s")
    p.add_argument("--lr", type=float, default=d.lr, help="Adam learning rate (default: %(default)s)")
    p.add_argument("--val-every", type=positive_int, default=d.val_every, help="steps between validations and saves")
    p.add_argument(
        "--num-points", type=positive_int, default=num_points, help="points per cloud (default: %(default)s)"
    )
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--threads", type=positive_int, default=d.threads, help="torch CPU threads (default: %(default)s)")
    add_device_argument(p)
    p.add_argument("--resume", action="store_true", help="continue OUT/last.pt")
    p.add_argument("--time-limit", type=float, help="stop cleanly (validate, save) after this many minutes")
    p.add_argument(
        "--precision",
        default=d.precision,
        choices=PRECISIONS,
        help="autocast of the loss, as transporter.train's (default: %(default)s)",
    )
    p.add_argument(
        "--keep-every", type=positive_int, help="also keep the weights every this many steps (OUT/step_<k>.pt)"
    )
    return p


def fit_config(args: argparse.Namespace) -> FitConfig:
    return FitConfig(
        steps=args.steps,
        batch_size=args.batch_size,
        lr=args.lr,
        val_every=args.val_every,
        seed=args.seed,
        threads=args.threads,
        device=args.device,
        time_limit=args.time_limit,
        precision=args.precision,
        keep_every=args.keep_every,
    )


def data_mix(folders: list[str]) -> list[dict]:
    """What each interaction folder holds, for the checkpoint's metadata: its collection config (split, asset root)
    and its episodes per category and instance (docs/design.md §3.7)."""
    mix = []
    for folder in folders:
        config = Path(folder) / "collect_config.json"
        instances: dict[str, int] = {}
        for path in sorted(Path(folder).glob("ep_*.npz")):
            with np.load(path) as d:
                name = f"{d['category']}/{d['instance']}"
            instances[name] = instances.get(name, 0) + 1
        mix.append(
            {
                "folder": folder,
                "config": json.loads(config.read_text()) if config.is_file() else None,
                "episodes": sum(instances.values()),
                "episodes_per_instance": instances,
            }
        )
    return mix


def every_interaction(data: InteractionData) -> np.ndarray:
    """Every interaction as an example (a boolean mask), failures included: the models that learn from them too
    (where2act's critic, umpnet's position head)."""
    return np.ones(len(data), dtype=bool)


def split_by_episode(data: InteractionData, eligible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(train, val) interaction indices among ``eligible`` (a boolean mask), split by episode."""
    val = data.episode % VAL_EVERY_NTH_EPISODE == 0
    return np.flatnonzero(eligible & ~val), np.flatnonzero(eligible & val)


def fit(
    make_model: Callable[[], nn.Module],
    fmt: str,
    model_config: dict,
    make_batch: Callable[[np.ndarray, np.random.Generator], Batch],
    loss_fn: Callable[[Any, Batch], dict[str, torch.Tensor]],
    train_idx: np.ndarray,
    val_idx: np.ndarray,
    cfg: FitConfig,
    out: str | Path,
    resume: bool = False,
    meta: dict | None = None,
) -> Path:
    """Train the model ``make_model()`` builds (after seeding torch, so its initial weights follow ``cfg.seed``);
    returns the path of the best checkpoint. ``resume`` continues ``OUT/last.pt`` if there is one."""
    if len(train_idx) == 0 or len(val_idx) == 0:
        raise ValueError(
            f"need training and validation examples, got {len(train_idx)} and {len(val_idx)} "
            f"(collect more interaction episodes)"
        )
    out = Path(out)
    dist = Distributed(cfg.threads, cfg.device)
    torch.manual_seed(cfg.seed)
    model = make_model()
    payload = previous_run(out, resume, partial(read_model_checkpoint, fmt=fmt), required=False)
    if payload:
        model.load_state_dict(payload["model"])
    val_rng = np.random.default_rng([cfg.seed, 10**9])
    val_sets = [val_rng.choice(val_idx, cfg.batch_size) for _ in range(cfg.val_batches)]
    val_batches = [make_batch(ix, np.random.default_rng([cfg.seed, 10**9, i])) for i, ix in enumerate(val_sets)]

    def batches(start: int) -> Iterator[Batch]:
        for step in itertools.count(start):
            rng = np.random.default_rng([cfg.seed, step])
            yield make_batch(rng.choice(train_idx, cfg.batch_size), rng)

    def loss(net: nn.Module, batch: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        terms = loss_fn(net, batch)
        return terms["loss"], {k: float(v.detach()) for k, v in terms.items()}

    job = TrainingJob(
        model=model,
        fmt=fmt,
        config=model_config,
        batches=batches,
        val_batches=val_batches,
        loss=loss,
        samples_per_step=cfg.batch_size,
        meta={**(meta or {}), "fit": asdict(cfg), "train_examples": len(train_idx), "val_examples": len(val_idx)},
    )
    schedule = Schedule(
        max_steps=cfg.steps,
        lr=cfg.lr,
        weight_decay=cfg.weight_decay,
        val_every=cfg.val_every,
        time_limit=cfg.time_limit,
        precision=cfg.precision,
        keep_every=cfg.keep_every,
    )
    return train(job, schedule, out, dist, payload)


def fit_main(baseline: Baseline, doc: str, command: str, argv: list[str] | None = None) -> None:
    """A baseline's training script, the console script ``command`` (``doc``: its module docstring, the help)."""
    parser = fit_parser(doc, command, baseline.model.Config.num_points)
    args = parser.parse_args(argv)
    mix = data_mix(args.data)
    for folder in mix:  # interactions collected on a test split (folders of before may carry no config to tell)
        try:
            check_training_split((folder["config"] or {}).get("split"), f"{folder['folder']}/collect_config.json")
        except ValueError as exc:
            raise SystemExit(str(exc)) from None
    try:
        data = load_interactions(args.data)
    except (FileNotFoundError, ValueError) as exc:  # no folder, no episodes in it, a damaged file: one line
        parser.error(f"--data: {exc}")
    train_idx, val_idx = split_by_episode(data, baseline.examples(data))
    logger.info(f"{baseline.describe(data)}: {len(train_idx)} train, {len(val_idx)} val examples")
    cfg = baseline.model.Config(num_points=args.num_points)
    best = fit(
        partial(baseline.model, cfg),
        baseline.model.FORMAT,
        asdict(cfg),
        partial(baseline.make_batch, data, cfg=cfg),
        baseline.loss,
        train_idx,
        val_idx,
        fit_config(args),
        args.out,
        args.resume,
        {"data": args.data, "data_mix": mix},
    )
    logger.info(f"best checkpoint: {best}")
