"""The training loop of every learned model of the suite (docs/design.md §3.7): the Transporter and the learned
manipulation baselines bring a :class:`TrainingJob` (network, checkpoint identity, batches, loss) and
:func:`train` does the rest.

- Adam, with an optional ×``lr_drop`` step decay once past ``lr_drop_at`` of the steps or, with a time limit, of
  the time limit if that comes first, so a run cut by time still ends at the low rate; the step of the drop is
  saved, and a resumed run keeps it.
- Every ``val_every`` steps (and at the end) the loss on the job's fixed validation batches: ``OUT/best.pt`` keeps
  the weights with the lowest one (no optimizer state: the file to ship), ``OUT/last.pt`` the full training state,
  which a resumed run continues exactly, since the job's batches restart at the next step. ``keep_every`` also keeps
  ``OUT/step_<k>.pt`` (weights only) every k steps, to evaluate the training curve per snapshot later.
- ``OUT/log.csv`` (``common.train_log``), a progress bar, a time limit, a non-finite loss stops the run, and Ctrl-C
  or SIGTERM (a scheduler's pre-emption) saves ``last.pt`` before stopping.
- The loss runs under autocast (``common.precision``); under ``torchrun``, one rank per GPU (``common.distributed``).

Checkpoints use ``common.checkpoint``'s layout; their ``train_state`` is {optimizer, step, best_val, wall_s,
lr_drop_step}. Files from before this module load too: the Transporter's lack ``lr_drop_step`` in the oldest ones,
and the baselines' kept ``wall_s`` in the metadata only.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import torch
from articulated_goal.common.checkpoint import CheckpointError, git_commit, save_model_checkpoint
from articulated_goal.common.distributed import Distributed
from articulated_goal.common.precision import autocast_context, optimizer_step, resolve_precision
from articulated_goal.common.progress import progress
from articulated_goal.common.train_log import TrainLog

logger = logging.getLogger(__name__)

Batch = dict[str, torch.Tensor]
LossFn = Callable[[torch.nn.Module, Batch], tuple[torch.Tensor, dict[str, float]]]


@dataclass
class TrainingJob:
    """What one model brings to :func:`train`.

    ``model``: built after seeding torch (and, to resume, holding the weights of ``last.pt``); ``fmt`` and
    ``config``: its checkpoint format tag and config dict; ``batches(step)``: the training batches from ``step`` on
    (a resumed run must get those an uninterrupted one would have); ``val_batches``: the fixed validation batches,
    iterated at each validation; ``loss(net, batch)``: the loss to minimize and its float terms (one of them
    ``"loss"``), called under autocast with the module to call (the model, or DDP around it);
    ``samples_per_step``: samples in one step over all ranks, for the log's rate; ``meta``: stored in every
    checkpoint; ``shown``: terms printed besides the loss; ``extra_val``: further fixed validation sets by name
    (e.g. held-out categories), measured and logged (split = the name) with every validation, never used to pick
    ``best.pt``; ``steps_before``: the steps of earlier runs this one started from, so checkpoints record
    ``cumulative_step``.
    """

    model: torch.nn.Module
    fmt: str
    config: dict
    batches: Callable[[int], Iterable[Batch]]
    val_batches: Iterable[Batch]
    loss: LossFn
    samples_per_step: int
    meta: dict = field(default_factory=dict)
    shown: tuple[str, ...] = ()
    extra_val: dict[str, Iterable[Batch]] = field(default_factory=dict)
    steps_before: int = 0  # optimizer steps of the runs this one started from (checkpoints record the sum)


@dataclass(frozen=True)
class Schedule:
    """How long and how fast to train, how often to validate, log and keep snapshots (minutes for time)."""

    max_steps: int
    lr: float
    weight_decay: float
    val_every: int
    lr_drop: float | None = None
    lr_drop_at: float = 0.6
    time_limit: float | None = None
    precision: str = "fp32"
    log_every: int = 10
    keep_every: int | None = None


def previous_run(out: Path, resume: bool, read: Callable[[Path], dict], required: bool = True) -> dict | None:
    """The payload of ``OUT/last.pt`` to continue, or None for a fresh run. Refuses (``SystemExit``) to start over a
    run without ``resume``, to resume a weights-only or unusable file, and, if ``required``, to resume nothing."""
    last = out / "last.pt"
    if not resume:
        if last.exists():
            raise SystemExit(f"{out} already holds a run ({last}); pass --resume to continue it or use another --out")
        return None
    if not last.exists():
        if required:
            raise SystemExit(f"--resume: {last} does not exist (nothing to resume)")
        return None
    try:
        payload = read(last)
    except CheckpointError as exc:
        raise SystemExit(f"--resume: {exc}") from exc
    if "train_state" not in payload:
        raise SystemExit(f"--resume: {last} holds weights only, no training state")
    return payload


def train(job: TrainingJob, schedule: Schedule, out: str | Path, dist: Distributed, resume: dict | None = None) -> Path:
    """Train ``job`` into the run folder ``out`` (continuing the ``last.pt`` payload ``resume``, from
    :func:`previous_run`); returns the path of ``best.pt``."""
    return _Training(job, schedule, Path(out), dist, resume).train()


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


class _Training:
    """The state of one call of :func:`train`."""

    def __init__(self, job: TrainingJob, schedule: Schedule, out: Path, dist: Distributed, resume: dict | None):
        self.job, self.schedule, self.out, self.dist = job, schedule, out, dist
        self.model = job.model.to(dist.device).train()
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=schedule.lr, weight_decay=schedule.weight_decay)
        self.step, self.best_val, self.wall_before, self.drop_step = 0, math.inf, 0.0, None
        if resume:
            state = resume["train_state"]
            self.optimizer.load_state_dict(state["optimizer"])
            self.step, self.best_val = state["step"], state["best_val"]
            self.wall_before = state.get("wall_s", resume["meta"].get("wall_s", 0.0))  # the baselines' old files
            self.drop_step = state.get("lr_drop_step")  # absent in files from before the time-aware drop
        self.net = dist.wrap(self.model)
        self.amp, self.scaler = autocast_context(dist.device, schedule.precision)
        self.meta = {
            **job.meta,
            "git_commit": git_commit(),
            "torch": str(torch.__version__),
            "world_size": dist.world,
            "device": dist.device.type,
            "precision": resolve_precision(dist.device, schedule.precision),
        }
        self.val_terms: dict[str, float] | None = None
        self.extra_terms: dict[str, dict[str, float]] = {}
        self.val_step: int | None = None
        self.t0 = time.perf_counter()
        if dist.main:
            out.mkdir(parents=True, exist_ok=True)
            if resume:
                logger.info(f"resuming {out / 'last.pt'} at step {self.step}")
        self.log = TrainLog(out / "log.csv", append=resume is not None) if dist.main else None
        self.bar = progress(
            total=schedule.max_steps, initial=self.step, unit="step", disable=not dist.main, dynamic_ncols=True
        )

    def train(self) -> Path:
        s = self.schedule
        in_main_thread = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGTERM, _interrupt) if in_main_thread else None
        window: dict[str, float] = {}
        window_n, window_t, stop = 0, time.perf_counter(), "max steps"
        try:
            for batch in self.job.batches(self.step):
                if self.step >= s.max_steps:
                    break
                if s.time_limit and self.minutes() >= s.time_limit:
                    stop = "time limit"
                    break
                if s.lr_drop is not None and self.drop_step is None and self.drop_due():
                    self.drop_step = self.step
                    self.bar.write(f"step {self.step}: learning rate x{s.lr_drop}")
                lr = self.lr()
                for group in self.optimizer.param_groups:
                    group["lr"] = lr
                terms = self.train_step(self.dist.to_device(batch))
                self.step += 1
                self.bar.update(1)
                for k, v in terms.items():
                    window[k] = window.get(k, 0.0) + v
                window_n += 1
                if self.step % s.log_every == 0:
                    now = time.perf_counter()
                    self.log_train(
                        lr,
                        {k: v / window_n for k, v in window.items()},
                        window_n * self.job.samples_per_step / (now - window_t),
                    )
                    window, window_n, window_t = {}, 0, now
                if self.step % s.val_every == 0:
                    self.validate_and_save()
                if s.keep_every and self.step % s.keep_every == 0 and self.dist.main:
                    self.save(f"step_{self.step}.pt", with_state=False)
            if self.val_step != self.step:
                self.validate_and_save()
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM
            stop = "interrupted"
            if self.dist.main:  # keep what was trained; a resumed run continues from here
                self.save("last.pt", with_state=True)
        finally:
            if in_main_thread:
                signal.signal(signal.SIGTERM, previous)
            self.bar.close()
            if self.log:
                self.log.close()
        if self.dist.main:
            logger.info(
                f"stopped ({stop}) at step {self.step} after {self.wall() / 60:.1f} min; best val loss "
                f"{self.best_val:.4f} -> {self.out / 'best.pt'}"
            )
        self.dist.close()
        return self.out / "best.pt"

    def minutes(self) -> float:
        """Minutes of this call (a time limit counts from the start of each call)."""
        return (time.perf_counter() - self.t0) / 60

    def wall(self) -> float:
        """Seconds of training over all calls of the run."""
        return self.wall_before + time.perf_counter() - self.t0

    def drop_due(self) -> bool:
        s = self.schedule
        due = self.step >= s.lr_drop_at * s.max_steps or bool(
            s.time_limit and self.minutes() >= s.lr_drop_at * s.time_limit
        )
        return self.dist.any(due)  # every rank drops at the same step

    def lr(self) -> float:
        if self.drop_step is None or self.step < self.drop_step:
            return self.schedule.lr
        assert self.schedule.lr_drop is not None  # drop_step is set only where the schedule has a drop
        return self.schedule.lr * self.schedule.lr_drop

    def train_step(self, batch: Batch) -> dict[str, float]:
        with self.amp:
            loss, terms = self.job.loss(self.net, batch)
        if not math.isfinite(terms["loss"]):
            raise FloatingPointError(f"non-finite loss at step {self.step}: {terms}")
        optimizer_step(loss, self.optimizer, self.scaler)
        return terms

    def log_train(self, lr: float, mean: dict[str, float], rate: float) -> None:
        if self.log:
            self.log.write(
                {"step": self.step, "split": "train", "lr": lr, **mean, "samples_per_s": rate, "wall_s": self.wall()}
            )
        shown = {k: f"{mean[k]:.4f}" for k in ("loss", *self.job.shown)}
        self.bar.set_postfix(**shown, sps=f"{rate:.1f}")

    @torch.no_grad()
    def validate(self, batches: Iterable[Batch]) -> dict[str, float]:
        """Mean loss terms over this rank's ``batches``, weighted by their samples, averaged over ranks."""
        self.model.eval()
        totals: dict[str, float] = {}
        count = 0
        for batch in batches:
            batch = self.dist.to_device(batch)
            with self.amp:
                _, terms = self.job.loss(self.net, batch)
            n = len(next(iter(batch.values())))  # samples: the first dimension of the batch's tensors
            for k, v in terms.items():
                totals[k] = totals.get(k, 0.0) + v * n
            count += n
        self.model.train()
        return self.dist.all_mean({k: v / max(count, 1) for k, v in totals.items()}, count)

    def validate_and_save(self) -> None:
        self.val_terms, self.val_step = self.validate(self.job.val_batches), self.step
        self.extra_terms = {name: self.validate(batches) for name, batches in self.job.extra_val.items()}
        if not self.dist.main:
            return
        assert self.log is not None  # the main rank's (dist.main)
        self.log.write({"step": self.step, "split": "val", "lr": self.lr(), **self.val_terms, "wall_s": self.wall()})
        for name, terms in self.extra_terms.items():
            self.log.write({"step": self.step, "split": name, "lr": self.lr(), **terms, "wall_s": self.wall()})
        if self.val_terms["loss"] < self.best_val:
            self.best_val = self.val_terms["loss"]
            self.save("best.pt", with_state=False)
        self.save("last.pt", with_state=True)
        shown = ", ".join(f"{k} {self.val_terms[k]:.4f}" for k in self.job.shown)
        extra = "".join(f", {name} loss {terms['loss']:.4f}" for name, terms in self.extra_terms.items())
        self.bar.write(
            f"step {self.step}: val loss {self.val_terms['loss']:.4f}"
            + (f" ({shown})" if shown else "")
            + f", best {self.best_val:.4f}{extra}"
        )

    def save(self, name: str, with_state: bool) -> None:
        meta = {
            **self.meta,
            "step": self.step,
            "cumulative_step": self.job.steps_before + self.step,
            "wall_s": self.wall(),
            "saved": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "metrics": {
                "val": self.val_terms,
                "val_step": self.val_step,
                "best_val_loss": self.best_val,
                **self.extra_terms,
            },
        }
        state = (
            {
                "optimizer": self.optimizer.state_dict(),
                "step": self.step,
                "best_val": self.best_val,
                "wall_s": meta["wall_s"],
                "lr_drop_step": self.drop_step,
            }
            if with_state
            else None
        )
        save_model_checkpoint(self.out / name, self.job.fmt, self.model, self.job.config, meta, state)
