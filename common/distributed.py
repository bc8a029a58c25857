"""The processes of one training run: a single process, or one rank of ``torchrun`` driving one GPU with DDP.

``torchrun`` sets ``WORLD_SIZE``, ``RANK`` and ``LOCAL_RANK``; without them this is the one process of the run. Rank 0
(``main``) writes the checkpoints and the log; the per-rank values that decide something (a validation loss, whether
the learning rate drops) are reduced over the ranks so that every rank decides the same.
"""

from __future__ import annotations

import os

import torch
import torch.distributed as dist


class Distributed:
    """Process group, device and cross-rank reductions of one training run (single process or one rank)."""

    def __init__(self, threads: int, device: str | None = None):
        """``device``: ``cpu``, ``cuda`` (this rank's GPU), ``cuda:N`` or None (this rank's GPU if there is one)."""
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        local = int(os.environ.get("LOCAL_RANK", "0"))
        if device is None:
            device = "cuda" if torch.cuda.is_available() else "cpu"
        if device.startswith("cuda"):
            self.device = torch.device("cuda", local) if device == "cuda" else torch.device(device)
            torch.cuda.set_device(self.device)
        else:
            self.device = torch.device("cpu")
            torch.set_num_threads(threads)
        if self.world > 1:
            dist.init_process_group("nccl" if self.device.type == "cuda" else "gloo")
        self.main = self.rank == 0

    def wrap(self, model: torch.nn.Module) -> torch.nn.Module:
        """The module the training steps call: ``model`` itself, or under torchrun DDP (with SyncBatchNorm on GPUs)
        around it, sharing its parameters."""
        if self.world == 1:
            return model
        if self.device.type == "cuda":
            model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)
        return torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[self.device.index] if self.device.type == "cuda" else None
        )

    def to_device(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: v.to(self.device, non_blocking=True) for k, v in batch.items()}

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
