"""Train the 3D Implicit Transporter on perception sequences (docs/design.md §3.4), self-supervised.

    python -m transporter.train --config cpu --data data/perception/train --val-data data/perception/val \\
        --out runs/transporter_cpu
    python -m transporter.train --config cpu ... --out runs/transporter_cpu --resume      # after an interruption
    torchrun --nproc_per_node 4 -m transporter.train --config paper ... --out runs/paper   # DDP, 4 GPUs

Adam with one ×0.1 step decay at 60% of the steps (the authors' epoch 30 of 50, docs/paper_notes.md §6.1) or, with
``--time-limit``, at 60% of the time limit if that comes first, so a run cut by time still ends at the low rate (the
step of the drop is saved, and a resumed run keeps it). ``--data`` and ``--val-data`` take several sequence folders
(e.g. procedural and real PartNet-Mobility ones); each folder's ``config.json`` must name the ``train`` (resp.
``val``) split, and the checkpoint's metadata records the mix (folders, splits, asset roots, sequences per category).
Every
``val_every`` steps the loss on a fixed, seeded subset of the disjoint val split is measured (§6.2 B4); ``OUT/best.pt``
keeps the weights with the lowest val loss and ``OUT/last.pt`` the full training state, which ``--resume`` continues
exactly (the sample stream restarts at the next sample); Ctrl-C or SIGTERM saves ``last.pt`` before stopping.
``OUT/log.csv`` holds every logged loss (and TensorBoard event files go to ``OUT/tb`` when tensorboard is installed). On
CUDA the forward pass runs under autocast (bf16 where supported, else fp16 with loss scaling); under ``torchrun`` each
process drives one GPU with DDP and SyncBatchNorm.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import signal
import sys
import time
from dataclasses import replace
from datetime import datetime, timezone
from pathlib import Path

import torch
import torch.distributed as dist
from torch.utils.data import DataLoader
from tqdm import tqdm

from common.checkpoint import CheckpointError, git_commit
from transporter.checkpoint import build_model, read_checkpoint, save_checkpoint
from transporter.config import PRESETS, TransporterConfig, get_preset
from transporter.dataset import SampleStream, TripletDataset
from transporter.sequences import list_sequences
from transporter.losses import transporter_loss
from transporter.model import Transporter
from common.precision import PRECISIONS, autocast_context, optimizer_step

LOG_FIELDS = ("step", "split", "lr", "loss", "occ_t", "occ_s", "corr", "axis", "occ_t_acc", "samples_per_s",
              "wall_s")


class Run:
    """Process group, device and logging of one training run (single process or one rank of torchrun)."""

    def __init__(self, threads: int):
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        local = int(os.environ.get("LOCAL_RANK", "0"))
        if torch.cuda.is_available():
            self.device = torch.device("cuda", local)
            torch.cuda.set_device(self.device)
        else:
            self.device = torch.device("cpu")
            torch.set_num_threads(threads)
        if self.world > 1:
            dist.init_process_group("nccl" if self.device.type == "cuda" else "gloo")
        self.main = self.rank == 0

    def all_mean(self, values: dict[str, float], weight: float) -> dict[str, float]:
        """Weighted mean of per-rank values over all ranks."""
        if self.world == 1:
            return values
        keys = sorted(values)
        t = torch.tensor([values[k] * weight for k in keys] + [weight], device=self.device, dtype=torch.float64)
        dist.all_reduce(t)
        return {k: float(t[i] / t[-1]) for i, k in enumerate(keys)}

    def any(self, flag: bool) -> bool:
        """Whether ``flag`` holds on any rank."""
        if self.world == 1:
            return flag
        t = torch.tensor([float(flag)], device=self.device)
        dist.all_reduce(t, op=dist.ReduceOp.MAX)
        return bool(t.item())

    def close(self) -> None:
        if self.world > 1:
            dist.destroy_process_group()


def lr_factor(step: int, drop_step: int | None, cfg: TransporterConfig) -> float:
    """The step decay: ×``lr_drop`` from ``drop_step`` (the first step past ``lr_drop_at`` of the steps or time)."""
    return cfg.train.lr_drop if drop_step is not None and step >= drop_step else 1.0


def describe_data(roots: list[str], split: str) -> list[dict]:
    """Each sequence folder's split, asset root and sequences per category; refuses a folder of another split."""
    mix = []
    for root in roots:
        config_path = Path(root) / "config.json"
        if not config_path.is_file():
            raise SystemExit(f"{root}: no config.json (not a folder written by transporter.make_dataset)")
        made = json.loads(config_path.read_text())
        if made.get("split") != split:
            raise SystemExit(f"{root} holds {made.get('split')!r} sequences; this argument takes {split!r} ones "
                             f"(never train or validate on test instances)")
        counts = {c: len(list_sequences(root, [c])) for c in sorted(d.name for d in Path(root).iterdir() if d.is_dir())}
        mix.append({"folder": str(root), "split": split, "asset_root": made.get("asset_root"),
                    "sequences": sum(counts.values()), "sequences_per_category": counts})
    return mix


def to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


@torch.no_grad()
def validate(model: torch.nn.Module, loader: DataLoader, cfg: TransporterConfig, run: Run,
             precision: str) -> dict[str, float]:
    """Mean loss terms over this rank's share of the fixed val samples, averaged over ranks."""
    model.eval()
    totals: dict[str, float] = {}
    count = 0
    amp, _ = autocast_context(run.device, precision)
    for batch in loader:
        batch = to_device(batch, run.device)
        with amp:
            out = model(batch["pc1"], batch["pc2"], batch["pc3"], batch["queries"])
        _, terms = transporter_loss(out, batch["labels"], cfg.train)
        n = len(batch["labels"])
        for k, v in terms.items():
            totals[k] = totals.get(k, 0.0) + v * n
        count += n
    model.train()
    return run.all_mean({k: v / max(count, 1) for k, v in totals.items()}, count)


class CsvLog:
    def __init__(self, path: Path):
        new = not path.exists()
        self.file = open(path, "a", newline="")
        self.writer = csv.DictWriter(self.file, LOG_FIELDS, extrasaction="ignore")
        if new:
            self.writer.writeheader()
        try:
            from torch.utils.tensorboard import SummaryWriter
            self.tb = SummaryWriter(str(path.parent / "tb"))
        except ImportError:  # tensorboard is optional
            self.tb = None

    def write(self, row: dict) -> None:
        self.writer.writerow(row)
        self.file.flush()
        if self.tb is not None:
            for k in LOG_FIELDS[3:]:
                if k in row:
                    self.tb.add_scalar(f"{row['split']}/{k}", row[k], row["step"])

    def close(self) -> None:
        self.file.close()
        if self.tb is not None:
            self.tb.close()


def resolve_config(args: argparse.Namespace, out: Path) -> tuple[TransporterConfig, dict | None]:
    """The run's config (a preset with CLI overrides, or the stored one on --resume) and the resume payload."""
    last = out / "last.pt"
    if not args.resume:
        if last.exists():
            raise SystemExit(f"{out} already holds a run ({last}); pass --resume to continue it or use another --out")
        cfg = get_preset(args.config)
        train = cfg.train
        if args.max_steps:
            train = replace(train, max_steps=args.max_steps)
        if args.batch_size:
            train = replace(train, batch_size=args.batch_size)
        return replace(cfg, train=train), None
    if not last.exists():
        raise SystemExit(f"--resume: {last} does not exist (nothing to resume)")
    try:
        payload = read_checkpoint(last)
    except CheckpointError as exc:
        raise SystemExit(f"--resume: {exc}") from exc
    if "train_state" not in payload:
        raise SystemExit(f"--resume: {last} holds weights only, no training state")
    cfg = payload["config"]
    if cfg.name != args.config:
        raise SystemExit(f"--resume: {last} was trained with config {cfg.name!r}, not {args.config!r}")
    if args.batch_size and args.batch_size != cfg.train.batch_size:
        raise SystemExit(f"--resume: the run uses batch size {cfg.train.batch_size}; it cannot change on resume")
    if args.max_steps:
        cfg = replace(cfg, train=replace(cfg.train, max_steps=args.max_steps))
    return cfg, payload


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def train(args: argparse.Namespace) -> Path:
    signal.signal(signal.SIGTERM, _interrupt)  # schedulers pre-empt with SIGTERM: save last.pt, then stop
    out = Path(args.out)
    run = Run(args.threads)
    cfg, payload = resolve_config(args, out)
    tc = cfg.train
    torch.manual_seed(tc.seed)
    if run.main:
        out.mkdir(parents=True, exist_ok=True)

    data_mix = {"train": describe_data(args.data, "train"), "val": describe_data(args.val_data, "val")}
    train_set = TripletDataset(args.data, cfg.data, tc.seed)
    val_set = TripletDataset(args.val_data, cfg.data, tc.seed, val_size=tc.val_samples)
    model = build_model(payload, out / "last.pt") if payload else Transporter(cfg.model)
    model.to(run.device).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    step, best_val, wall_before, drop_step = 0, math.inf, 0.0, None
    if payload:
        state = payload["train_state"]
        optimizer.load_state_dict(state["optimizer"])
        step, best_val, wall_before = state["step"], state["best_val"], state["wall_s"]
        drop_step = state.get("lr_drop_step")  # absent in checkpoints from before the time-aware drop
    net: torch.nn.Module = model
    if run.world > 1:
        if run.device.type == "cuda":
            net = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)
        net = torch.nn.parallel.DistributedDataParallel(
            net, device_ids=[run.device.index] if run.device.type == "cuda" else None)
    amp, scaler = autocast_context(run.device, args.precision)

    loader_kw = dict(batch_size=tc.batch_size, num_workers=args.workers, pin_memory=run.device.type == "cuda",
                     persistent_workers=args.workers > 0)
    stream = SampleStream(start=step * tc.batch_size * run.world, rank=run.rank, world=run.world)
    train_loader = DataLoader(train_set, sampler=stream, **loader_kw)
    val_loader = DataLoader(val_set, sampler=range(run.rank, len(val_set), run.world),
                            **{**loader_kw, "persistent_workers": False})
    meta_base = {"config_name": cfg.name, "data": [str(d) for d in args.data],
                 "val_data": [str(d) for d in args.val_data], "data_mix": data_mix,
                 "train_sequences": len(train_set.paths), "val_sequences": len(val_set.paths),
                 "val_samples": len(val_set), "git_commit": git_commit(), "torch": str(torch.__version__),
                 "world_size": run.world, "device": run.device.type}

    def save(name: str, val_terms: dict | None, with_state: bool) -> None:
        meta = {**meta_base, "step": step, "wall_s": wall_before + time.perf_counter() - t0,
                "saved": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                "metrics": {"val": val_terms, "best_val_loss": best_val}}
        state = ({"optimizer": optimizer.state_dict(), "step": step, "best_val": best_val,
                  "wall_s": meta["wall_s"], "lr_drop_step": drop_step} if with_state else None)
        save_checkpoint(out / name, model, cfg, meta, state)

    log = CsvLog(out / "log.csv") if run.main else None
    bar = tqdm(total=tc.max_steps, initial=step, unit="step", disable=not run.main, dynamic_ncols=True)
    t0 = time.perf_counter()
    window: dict[str, float] = {}
    window_n, window_t = 0, time.perf_counter()
    val_terms, val_step, stop = None, -1, "max steps"

    def drop_due() -> bool:
        due = step >= tc.lr_drop_at * tc.max_steps or bool(
            args.time_limit and (time.perf_counter() - t0) / 60 >= tc.lr_drop_at * args.time_limit)
        return run.any(due)  # every rank drops at the same step

    def check_and_save() -> None:
        nonlocal val_terms, val_step, best_val
        val_terms, val_step = validate(net, val_loader, cfg, run, args.precision), step
        if run.main:
            log.write({"step": step, "split": "val", "lr": tc.lr * lr_factor(step, drop_step, cfg), **val_terms,
                       "wall_s": wall_before + time.perf_counter() - t0})
            if val_terms["loss"] < best_val:
                best_val = val_terms["loss"]
                save("best.pt", val_terms, with_state=False)
            save("last.pt", val_terms, with_state=True)
            bar.write(f"step {step}: val loss {val_terms['loss']:.4f} (occ_t {val_terms['occ_t']:.4f}, "
                      f"corr {val_terms['corr']:.4f}), best {best_val:.4f}")

    try:
        for batch in train_loader:
            if step >= tc.max_steps:
                break
            if args.time_limit and (time.perf_counter() - t0) / 60 >= args.time_limit:
                stop = "time limit"
                break
            if drop_step is None and drop_due():
                drop_step = step
                bar.write(f"step {step}: learning rate x{tc.lr_drop}")
            lr = tc.lr * lr_factor(step, drop_step, cfg)
            for group in optimizer.param_groups:
                group["lr"] = lr
            batch = to_device(batch, run.device)
            with amp:
                outputs = net(batch["pc1"], batch["pc2"], batch["pc3"], batch["queries"])
            loss, terms = transporter_loss(outputs, batch["labels"], tc)
            if not math.isfinite(terms["loss"]):
                raise FloatingPointError(f"non-finite loss at step {step}: {terms}")
            optimizer_step(loss, optimizer, scaler)
            step += 1
            bar.update(1)
            for k, v in terms.items():
                window[k] = window.get(k, 0.0) + v
            window_n += 1
            if step % args.log_every == 0:
                now = time.perf_counter()
                mean = {k: v / window_n for k, v in window.items()}
                rate = window_n * tc.batch_size * run.world / (now - window_t)
                if log:
                    log.write({"step": step, "split": "train", "lr": lr, **mean, "samples_per_s": rate,
                               "wall_s": wall_before + now - t0})
                bar.set_postfix(loss=f"{mean['loss']:.4f}", occ_t=f"{mean['occ_t']:.4f}", sps=f"{rate:.1f}")
                window, window_n, window_t = {}, 0, now
            if step % tc.val_every == 0:
                check_and_save()
        if val_step != step:
            check_and_save()
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM
        stop = "interrupted"
        if run.main:  # keep what was trained; --resume continues from here
            save("last.pt", val_terms, with_state=True)
    finally:
        bar.close()
        if log:
            log.close()
    if run.main:
        wall = wall_before + time.perf_counter() - t0
        print(f"stopped ({stop}) at step {step} after {wall / 60:.1f} min; best val loss {best_val:.4f} -> "
              f"{out / 'best.pt'}")
    run.close()
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m transporter.train", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--config", required=True, choices=sorted(PRESETS), help="network/training preset")
    p.add_argument("--data", required=True, nargs="+",
                   help="training sequence folders of the train split (e.g. data/perception/train)")
    p.add_argument("--val-data", required=True, nargs="+",
                   help="validation sequence folders of the val split, disjoint instances (data/perception/val)")
    p.add_argument("--out", required=True, help="run folder: best.pt, last.pt, log.csv")
    p.add_argument("--max-steps", type=int, help="optimizer steps (default: the preset's)")
    p.add_argument("--batch-size", type=int, help="samples per step and process (default: the preset's)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last.pt")
    p.add_argument("--time-limit", type=float, help="stop cleanly (validate, save) after this many minutes")
    p.add_argument("--workers", type=int, default=0, help="data-loader worker processes (default: %(default)s)")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default: %(default)s)")
    p.add_argument("--precision", default="auto", choices=PRECISIONS,
                   help="autocast: auto = bf16 where the GPU or CPU computes it natively, else fp32 (fp16 on older "
                        "GPUs); default: %(default)s")
    p.add_argument("--log-every", type=int, default=10, help="steps between log rows (default: %(default)s)")
    return p


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    train(args)


if __name__ == "__main__":
    sys.exit(main())
