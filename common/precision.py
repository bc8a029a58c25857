"""Mixed precision for training (``common.training``): which autocast to use, and the optimizer step that goes with it.

``auto`` picks bf16 wherever the hardware computes it natively — CUDA GPUs with bf16 (else fp16 with loss scaling),
and CPUs with AVX512-BF16/AMX, where oneDNN runs the 3-D convolutions about 2.5× faster than in fp32 — and fp32
elsewhere (emulated bf16 on older CPUs is slower than fp32). The forward pass runs under autocast; master weights,
the optimizer and the losses stay in fp32. ``tests/test_fast_kernels.py`` checks that bf16 losses and gradients
agree with fp32 on fixed inputs.
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext

import torch

PRECISIONS = ("auto", "fp32", "bf16")


def bf16_supported(device: torch.device | str = "cpu") -> bool:
    """Whether ``device`` computes bf16 natively (not emulated)."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    return torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported()


def resolve_precision(device: torch.device, precision: str = "auto") -> str:
    """What ``precision`` means on ``device``: ``fp32``, ``bf16`` or (older CUDA GPUs) ``fp16``."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose one of {', '.join(PRECISIONS)}")
    if precision != "auto":
        return precision
    if bf16_supported(device):
        return "bf16"
    return "fp16" if device.type == "cuda" else "fp32"


def autocast_context(
    device: torch.device, precision: str = "auto"
) -> tuple[AbstractContextManager, torch.amp.GradScaler | None]:
    """The forward pass's autocast context and, for fp16 on CUDA, its gradient scaler."""
    resolved = resolve_precision(device, precision)
    if resolved == "fp32":
        return nullcontext(), None
    if resolved == "bf16":
        return torch.autocast(device.type, dtype=torch.bfloat16), None
    return torch.autocast("cuda", dtype=torch.float16), torch.amp.GradScaler("cuda")


def optimizer_step(loss: torch.Tensor, optimizer: torch.optim.Optimizer, scaler: torch.amp.GradScaler | None) -> None:
    """Backward and update, through the fp16 grad scaler when AMP uses one."""
    optimizer.zero_grad(set_to_none=True)
    if scaler is not None:
        scaler.scale(loss).backward()
        scaler.step(optimizer)
        scaler.update()
    else:
        loss.backward()
        optimizer.step()


def without_autocast(device: torch.device) -> AbstractContextManager:
    """A region of a loss function (which the trainer calls under autocast) that runs as outside autocast, so that
    only the forward pass is autocast and the loss terms are computed as the model's outputs come."""
    return torch.autocast(device.type, enabled=False)
