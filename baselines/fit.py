"""The training loop shared by the learned manipulation baselines (inverse, where2act): Adam, a fixed validation
set, best/last checkpoints, a CSV log, exact resume.

Batches are drawn with ``np.random.default_rng([seed, step])``, so a resumed run sees the batches an uninterrupted
one would have. ``OUT/best.pt`` holds the weights with the lowest validation loss (the file to ship, no
optimizer state), ``OUT/last.pt`` the full training state (written every ``val_every`` steps and on interruption).
"""
from __future__ import annotations

import argparse
import csv
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn as nn
from tqdm import tqdm

from baselines.interactions import InteractionData
from common.checkpoint import git_commit, read_model_checkpoint, save_model_checkpoint

VAL_EVERY_NTH_EPISODE = 20  # episodes e with e % 20 == 0 are held out for validation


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


def fit_parser(doc: str, num_points: int) -> argparse.ArgumentParser:
    """The command line of a baseline's training script (data, run folder, FitConfig fields, points per cloud)."""
    d = FitConfig()
    p = argparse.ArgumentParser(description=doc.split("\n\n")[0], epilog=doc,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True, help="interaction folder written by baselines.collect")
    p.add_argument("--out", required=True, help="run folder (best.pt, last.pt, log.csv)")
    p.add_argument("--steps", type=int, default=d.steps, help="optimizer steps (default: %(default)s)")
    p.add_argument("--batch-size", type=int, default=d.batch_size, help="default: %(default)s")
    p.add_argument("--lr", type=float, default=d.lr, help="Adam learning rate (default: %(default)s)")
    p.add_argument("--val-every", type=int, default=d.val_every, help="steps between validations and saves")
    p.add_argument("--num-points", type=int, default=num_points, help="points per cloud (default: %(default)s)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--threads", type=int, default=d.threads, help="torch CPU threads (default: %(default)s)")
    p.add_argument("--resume", action="store_true", help="continue OUT/last.pt")
    return p


def fit_config(args: argparse.Namespace) -> FitConfig:
    return FitConfig(steps=args.steps, batch_size=args.batch_size, lr=args.lr, val_every=args.val_every,
                     seed=args.seed, threads=args.threads)


def split_by_episode(data: InteractionData, eligible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(train, val) interaction indices among ``eligible`` (a boolean mask), split by episode."""
    val = data.episode % VAL_EVERY_NTH_EPISODE == 0
    return np.flatnonzero(eligible & ~val), np.flatnonzero(eligible & val)


Batch = dict[str, torch.Tensor]


def fit(make_model: Callable[[], nn.Module], fmt: str, model_config: dict,
        make_batch: Callable[[np.ndarray, np.random.Generator], Batch],
        loss_fn: Callable[[nn.Module, Batch], dict[str, torch.Tensor]], train_idx: np.ndarray, val_idx: np.ndarray,
        cfg: FitConfig, out: str | Path, resume: bool = False, meta: dict | None = None) -> Path:
    """Train the model ``make_model()`` builds (after seeding torch, so its initial weights follow ``cfg.seed``);
    returns the path of the best checkpoint."""
    if len(train_idx) == 0 or len(val_idx) == 0:
        raise ValueError(f"need training and validation examples, got {len(train_idx)} and {len(val_idx)} "
                         f"(collect more interaction episodes)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    model = make_model()
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    start, best, wall_before = 0, float("inf"), 0.0
    if resume and (out / "last.pt").exists():
        payload = read_model_checkpoint(out / "last.pt", fmt)
        model.load_state_dict(payload["model"])
        state = payload["train_state"]
        optimizer.load_state_dict(state["optimizer"])
        start, best, wall_before = state["step"], state["best_val"], payload["meta"]["wall_s"]
        print(f"resuming {out / 'last.pt'} at step {start}")
    elif (out / "last.pt").exists():
        raise SystemExit(f"{out} already holds a run; pass --resume to continue it or use another --out")
    val_rng = np.random.default_rng([cfg.seed, 10**9])
    val_sets = [val_rng.choice(val_idx, cfg.batch_size) for _ in range(cfg.val_batches)]
    val_batches = [make_batch(ix, np.random.default_rng([cfg.seed, 10**9, i])) for i, ix in enumerate(val_sets)]
    meta = {**(meta or {}), "fit": asdict(cfg), "train_examples": int(len(train_idx)),
            "val_examples": int(len(val_idx)), "commit": git_commit()}
    log_path = out / "log.csv"
    new_log = not log_path.exists() or start == 0
    log = open(log_path, "w" if new_log else "a", newline="")
    writer = None
    t0 = time.perf_counter()
    step = start

    def save(path: Path, val: float, with_state: bool = True) -> None:
        wall = wall_before + time.perf_counter() - t0
        state = {"optimizer": optimizer.state_dict(), "step": step, "best_val": best} if with_state else None
        save_model_checkpoint(path, fmt, model, model_config, {**meta, "step": step, "wall_s": round(wall, 1),
                                                               "val_loss": val}, state)

    try:
        bar = tqdm(range(start, cfg.steps), initial=start, total=cfg.steps, unit="step")
        for step in bar:
            model.train()
            rng = np.random.default_rng([cfg.seed, step])
            terms = loss_fn(model, make_batch(rng.choice(train_idx, cfg.batch_size), rng))
            optimizer.zero_grad(set_to_none=True)
            terms["loss"].backward()
            optimizer.step()
            step += 1
            row = {"step": step, "split": "train", **{k: float(v.detach()) for k, v in terms.items()}}
            if step % cfg.val_every == 0 or step == cfg.steps:
                val = evaluate(model, loss_fn, val_batches)
                if val["loss"] < best:
                    best = val["loss"]
                    save(out / "best.pt", best, with_state=False)  # weights only: the file to ship
                save(out / "last.pt", val["loss"])
                if writer is None:
                    writer = csv.DictWriter(log, fieldnames=["step", "split", *terms, "wall_s"])
                    if new_log:
                        writer.writeheader()
                writer.writerow({"step": step, "split": "val", **val,
                                 "wall_s": round(wall_before + time.perf_counter() - t0, 1)})
                log.flush()
                bar.set_postfix(val=f"{val['loss']:.3f}", best=f"{best:.3f}")
            elif step % 10 == 0:
                bar.set_postfix(loss=f"{row['loss']:.3f}")
    except KeyboardInterrupt:
        save(out / "last.pt", float("nan"))
        raise
    finally:
        log.close()
    return out / "best.pt"


@torch.no_grad()
def evaluate(model: nn.Module, loss_fn, batches: list[Batch]) -> dict[str, float]:
    model.eval()
    totals: dict[str, float] = {}
    for batch in batches:
        for k, v in loss_fn(model, batch).items():
            totals[k] = totals.get(k, 0.0) + float(v) / len(batches)
    return totals
