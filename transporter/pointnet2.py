"""Pure-PyTorch PointNet++ with cross-attention between two clouds: the feature backbone of the keypoint module Ψ.

docs/paper_notes.md §1.5 A–C: two set-abstraction levels (FPS centres, ball query, shared MLP, max over neighbours)
applied to each cloud with shared weights; parameter-free scaled dot-product cross-attention between the two clouds'
coarse features (paper Eq. 1–2, with the partner's features as values, as the released code does); then two
feature-propagation levels (3-NN inverse-squared-distance interpolation) back to every input point.

Farthest-point sampling starts at point 0 instead of a random point (docs/paper_notes.md §6.2 B7): callers feed seeded
random resamples of the clouds, so the start is still a random surface point, but a reproducible one.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn as nn
from articulated_goal.transporter.config import ModelConfig, SetAbstractionConfig

INTERP_EPS = 1e-8  # docs/paper_notes.md §1.5 C: weights ∝ 1/(d² + 1e-8)


def gather_points(points: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """points (B, N, C), index (B, ...) -> (B, ..., C)."""
    b, _, c = points.shape
    flat = index.reshape(b, -1, 1).expand(-1, -1, c)
    return points.gather(1, flat).view(*index.shape, c)


@torch.no_grad()
def farthest_point_sample(xyz: torch.Tensor, count: int) -> torch.Tensor:
    """Indices (B, count) of iteratively farthest points, starting at point 0.

    Coordinates are laid out as (B, 3, N) planes and the squared distance is summed per axis, which keeps every
    operation of the sequential loop contiguous (about 2× faster on the CPU than reducing over a last axis of 3).
    On the CPU the loop runs in NumPy (``_farthest_point_sample_numpy``): its ``count`` iterations of five small
    operations cost the operations' dispatch more than their arithmetic, and NumPy's is a third of PyTorch's.
    """
    if xyz.device.type == "cpu" and xyz.dtype in (torch.float32, torch.float64):
        return torch.from_numpy(_farthest_point_sample_numpy(xyz.detach().numpy(), count))
    b, n, _ = xyz.shape
    planes = xyz.transpose(1, 2).contiguous()
    index = xyz.new_zeros(b, count, dtype=torch.long)
    nearest = xyz.new_full((b, n), float("inf"))
    farthest = xyz.new_zeros(b, 1, dtype=torch.long)
    for i in range(count):
        index[:, i] = farthest[:, 0]
        offset = planes - planes.gather(2, farthest.unsqueeze(1).expand(b, 3, 1))
        offset.mul_(offset)
        torch.minimum(nearest, offset[:, 0] + offset[:, 1] + offset[:, 2], out=nearest)
        farthest = nearest.argmax(-1, keepdim=True)
    return index


def _farthest_point_sample_numpy(xyz: np.ndarray, count: int) -> np.ndarray:
    """``farthest_point_sample``'s loop on an array (B, N, 3): the same operations in the same precision and order
    (squared offsets summed x + y + z, the first of equal maxima), so the same indices."""
    b, n, _ = xyz.shape
    planes = np.ascontiguousarray(xyz.transpose(0, 2, 1))
    index = np.zeros((b, count), dtype=np.int64)
    nearest = np.full((b, n), np.inf, dtype=xyz.dtype)
    farthest = np.zeros(b, dtype=np.int64)
    rows = np.arange(b)
    offset = np.empty_like(planes)
    for i in range(count):
        index[:, i] = farthest
        np.subtract(planes, planes[rows, :, farthest][:, :, None], out=offset)
        offset *= offset
        np.minimum(nearest, offset[:, 0] + offset[:, 1] + offset[:, 2], out=nearest)
        farthest = nearest.argmax(-1)
    return index


@torch.no_grad()
def ball_query(xyz: torch.Tensor, centres: torch.Tensor, radius: float, count: int) -> torch.Tensor:
    """The first ``count`` point indices (in index order) within ``radius`` of each centre; short balls repeat
    their first member (docs/paper_notes.md §1.5 A). xyz (B, N, 3), centres (B, S, 3) -> (B, S, count)."""
    n = xyz.shape[1]
    order = torch.arange(n, device=xyz.device).expand(*centres.shape[:2], n)
    order = torch.where(torch.cdist(centres, xyz) <= radius, order, n)
    index = order.topk(min(count, n), dim=-1, largest=False).values
    index = torch.where(index == n, index[..., :1], index)
    if index.shape[-1] < count:
        index = torch.cat([index, index[..., :1].expand(*index.shape[:2], count - index.shape[-1])], dim=-1)
    return index


class SharedMLP(nn.Module):
    """Per-point Linear (with bias) → BatchNorm → ReLU layers on channels-last features (…, C).

    As the authors' PointNet++ (docs/paper_notes.md §1.5).

    The same parameters as the authors' 1×1 convolutions, as plain matrix products (much faster on the CPU).
    """

    def __init__(self, c_in: int, widths: tuple[int, ...]):
        super().__init__()
        self.linears = nn.ModuleList()
        self.norms = nn.ModuleList()
        for w in widths:
            self.linears.append(nn.Linear(c_in, w))
            self.norms.append(nn.BatchNorm1d(w))
            c_in = w

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape[:-1]
        x = x.reshape(-1, x.shape[-1])
        for linear, norm in zip(self.linears, self.norms):
            x = torch.relu(norm(linear(x)))
        return x.view(*shape, -1)


class SetAbstraction(nn.Module):
    """FPS centres, ball-query neighbourhoods of [xyz − centre, features], shared MLP, max over neighbours."""

    def __init__(self, cfg: SetAbstractionConfig, c_in: int):
        super().__init__()
        self.cfg = cfg
        self.mlp = SharedMLP(c_in + 3, cfg.mlp)

    def forward(self, xyz: torch.Tensor, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """xyz (B, N, 3), features (B, N, C) -> centres (B, S, 3), features (B, S, C')."""
        centres = gather_points(xyz, farthest_point_sample(xyz, self.cfg.centres))
        index = ball_query(xyz, centres, self.cfg.radius, self.cfg.neighbours)
        grouped = torch.cat([gather_points(xyz, index) - centres.unsqueeze(2), gather_points(features, index)], -1)
        return centres, self.mlp(grouped).max(dim=2).values


@torch.no_grad()
def interpolation_weights(fine_xyz: torch.Tensor, coarse_xyz: torch.Tensor, neighbours: int = 3) -> torch.Tensor:
    """Dense (B, N, S) weights of each fine point's ``neighbours`` nearest coarse points, ∝ 1/(d² + ε), rows summing
    to 1 (zero elsewhere), so interpolation is one batched matrix product.

    The nearest points are found by repeated row minima, which is faster on the CPU than ``topk`` for k = 3; a
    dense product and its backward beat gathering (B, N, k, C) neighbour features and scatter-adding their gradient.
    """
    d2 = torch.cdist(fine_xyz, coarse_xyz).square_()
    weights = torch.zeros_like(d2)
    for _ in range(neighbours):
        nearest, index = d2.min(-1, keepdim=True)
        weights.scatter_(-1, index, 1.0 / (nearest + INTERP_EPS))
        d2.scatter_(-1, index, float("inf"))
    return weights / weights.sum(-1, keepdim=True)


class FeaturePropagation(nn.Module):
    """Interpolate coarse features to fine points from their 3 nearest coarse points, concat skip features, MLP."""

    def __init__(self, c_in: int, widths: tuple[int, ...]):
        super().__init__()
        self.mlp = SharedMLP(c_in, widths)

    def forward(
        self,
        fine_xyz: torch.Tensor,
        coarse_xyz: torch.Tensor,
        fine_feat: torch.Tensor | None,
        coarse_feat: torch.Tensor,
    ) -> torch.Tensor:
        weights = interpolation_weights(fine_xyz, coarse_xyz)
        x = weights @ coarse_feat
        if fine_feat is not None:
            x = torch.cat([fine_feat, x], dim=-1)
        return self.mlp(x)


def cross_attention(query: torch.Tensor, other: torch.Tensor) -> torch.Tensor:
    """softmax(f_q f_oᵀ / √C) f_o: each coarse point of one cloud gathers the features of the other (B, S, C)."""
    weights = torch.softmax(query @ other.transpose(1, 2) / math.sqrt(query.shape[-1]), dim=-1)
    return weights @ other


class PointNet2Cross(nn.Module):
    """(P (B, N, 3), Q (B, N', 3)) -> per-point features of P and of Q, each cloud attending to the other.

    ``extra_features`` > 0: each point also carries that many input features (``forward``'s ``features``), which
    join its coordinates at the first level and reach its output through a skip connection into the last level.
    """

    def __init__(self, cfg: ModelConfig, extra_features: int = 0):
        super().__init__()
        self.extra = extra_features
        self.sa1 = SetAbstraction(cfg.sa1, c_in=3 + extra_features)  # a cloud's own coordinates (+ extras)
        self.sa2 = SetAbstraction(cfg.sa2, c_in=cfg.sa1.mlp[-1])
        self.fp2 = FeaturePropagation(cfg.sa1.mlp[-1] + 2 * cfg.sa2.mlp[-1], cfg.fp2)
        self.fp1 = FeaturePropagation(cfg.fp2[-1] + extra_features, cfg.fp1)

    def forward(
        self, p: torch.Tensor, q: torch.Tensor, features: tuple[torch.Tensor, torch.Tensor] | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        if p.shape[1] != q.shape[1]:
            raise ValueError(f"both clouds need the same point count, got {p.shape[1]} and {q.shape[1]}")
        if (features is None) != (self.extra == 0):
            raise ValueError(
                f"this network takes {self.extra} extra features per point; got "
                f"{'none' if features is None else features[0].shape[-1]}"
            )
        xyz = torch.cat([p, q])  # one pass for both clouds: the weights are shared
        extra = torch.cat(features) if features is not None else None
        xyz1, f1 = self.sa1(xyz, xyz if extra is None else torch.cat([xyz, extra], dim=-1))
        xyz2, f2 = self.sa2(xyz1, f1)
        fp, fq = f2.chunk(2)
        f2 = torch.cat([f2, torch.cat([cross_attention(fp, fq), cross_attention(fq, fp)])], dim=-1)
        f1 = self.fp2(xyz1, xyz2, f1, f2)
        return self.fp1(xyz, xyz1, extra, f1).chunk(2)
