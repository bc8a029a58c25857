"""3D UNet with the layout of wolny/pytorch-3dunet ``UNet3D`` as the authors configure it (docs/paper_notes.md §1.4).

Each conv is GroupNorm (on its input) → Conv3d 3×3×3 without bias → ReLU; two per level. Encoder level l ≥ 1
max-pools by 2 first and its first conv goes to max(out/2, in) channels. Decoder stages upsample (nearest) to the
skip's size, concatenate [skip, x] and apply two convs to the skip's width. A 1×1×1 conv with bias maps to the
output channels, with no activation (raw logits / features).

In fp32 training on the CPU the UNet computes in the ``channels_last_3d`` memory format, where oneDNN's 3-D
convolutions run about 1.5× faster forward and backward than in the default layout and the whole UNet 1.3× (AVX2;
docs/results.md "Speed"); under bf16 autocast (CPUs with AVX512-BF16/AMX) and on GPUs the default layout is the
faster one and stays. The layout changes no value beyond float rounding (``tests/test_fast_kernels.py``); inference
(no gradient) keeps the default layout, so detections and benchmark episodes round as before, and the output is
returned in the default layout.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F


def conv_memory_format(x: torch.Tensor) -> torch.memory_format:
    """The memory format the UNet computes ``x`` in: channels-last for fp32 training on the CPU, else the default."""
    if x.device.type == "cpu" and torch.is_grad_enabled() and not torch.is_autocast_enabled("cpu"):
        return torch.channels_last_3d
    return torch.contiguous_format


def conv_gcr(c_in: int, c_out: int, groups: int) -> nn.Sequential:
    return nn.Sequential(
        nn.GroupNorm(math.gcd(c_in, groups), c_in),
        nn.Conv3d(c_in, c_out, 3, padding=1, bias=False),
        nn.ReLU(inplace=True),
    )


class UNet3D(nn.Module):
    def __init__(self, c_in: int, c_out: int, f_maps: int = 32, levels: int = 4, groups: int = 8):
        super().__init__()
        widths = [f_maps * 2**i for i in range(levels)]
        self.encoders = nn.ModuleList()
        prev = c_in
        for w in widths:
            mid = max(w // 2, prev)
            self.encoders.append(nn.Sequential(conv_gcr(prev, mid, groups), conv_gcr(mid, w, groups)))
            prev = w
        self.decoders = nn.ModuleList()
        for skip in reversed(widths[:-1]):
            self.decoders.append(nn.Sequential(conv_gcr(skip + prev, skip, groups), conv_gcr(skip, skip, groups)))
            prev = skip
        self.final = nn.Conv3d(prev, c_out, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.contiguous(memory_format=conv_memory_format(x))
        skips = []
        for level, encoder in enumerate(self.encoders):
            x = encoder(F.max_pool3d(x, 2) if level else x)
            skips.append(x)
        for decoder, skip in zip(self.decoders, reversed(skips[:-1])):
            x = decoder(torch.cat([skip, F.interpolate(x, size=skip.shape[2:], mode="nearest")], dim=1))
        return self.final(x).contiguous()
