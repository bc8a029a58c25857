"""Points ↔ voxel grid, with one cell-centred convention for binning, sampling, heatmaps and keypoints.

Points live in normalized object coordinates: the longest side of the shared bounding box spans [-0.5, 0.5]
(docs/paper_notes.md §1.2). Volumes are (B, C, D=z, H=y, W=x), as ``grid_sample`` expects. Cell i of G covers
[i/G, (i+1)/G) of the unit cube and its centre is at -1 + (2i + 1)/G in grid units [-1, 1]. Binning, trilinear
sampling (``align_corners=False``), heatmaps and the keypoint expectation all use these centres; the authors mixed
cell-centred binning with corner-aligned sampling, off by up to half a voxel (docs/paper_notes.md §1.2, §6.2 B8).
Scatter operations are pure PyTorch (no torch_scatter), as docs/paper_notes.md §1.11 describes.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import torch
import torch.nn.functional as F


def voxel_index(points: torch.Tensor, grid: int) -> torch.Tensor:
    """Flat index x + G·y + G²·z of the cell holding each point (B, N, 3) -> (B, N); outside points clamp to faces."""
    cell = ((points + 0.5) * grid).floor().long().clamp_(0, grid - 1)
    return cell[..., 0] + grid * cell[..., 1] + grid * grid * cell[..., 2]


def scatter_mean(features: torch.Tensor, index: torch.Tensor, grid: int) -> torch.Tensor:
    """Average point features (B, N, C) into their cells -> volume (B, C, G, G, G); empty cells are 0."""
    b, _, c = features.shape
    idx = index.unsqueeze(1).expand(b, c, -1)
    total = features.new_zeros(b, c, grid**3).scatter_add_(2, idx, features.transpose(1, 2))
    count = features.new_zeros(b, 1, grid**3).scatter_add_(
        2, index.unsqueeze(1), features.new_ones(b, 1, index.shape[1])
    )
    return (total / count.clamp_(min=1)).view(b, c, grid, grid, grid)


class OccupiedCells(NamedTuple):
    """Each point's rank among the occupied cells of a batch (B·N,), and how many cells are occupied."""

    rank: torch.Tensor
    count: int  # type: ignore[assignment]  # the field's name shadows tuple.count, which nothing here calls


def occupied_cells(index: torch.Tensor, grid: int) -> OccupiedCells:
    """The occupied cells of a batch of cell indices (B, N), for :func:`local_max_pool`.

    Computed once per point set and shared by its pooling layers: pooling into the occupied cells only (a few
    thousand) instead of all B·G³ cells is about twice as fast, forward and backward.
    """
    flat = index + torch.arange(index.shape[0], device=index.device).unsqueeze(1) * grid**3
    cells, rank = torch.unique(flat.reshape(-1), return_inverse=True)
    return OccupiedCells(rank, len(cells))


def local_max_pool(features: torch.Tensor, cells: OccupiedCells) -> torch.Tensor:
    """Max of the point features (B, N, C) over each point's cell (``occupied_cells``), gathered back to the points.

    Row-wise ``index_reduce`` over (cells, C) is several times faster on the CPU than a channel-wise scatter.
    """
    b, n, c = features.shape
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="index_reduce", category=UserWarning)  # "in beta" notice
        pooled = features.new_zeros(cells.count, c).index_reduce(
            0, cells.rank, features.reshape(-1, c), "amax", include_self=False
        )
    return pooled[cells.rank].view(b, n, c)


def sample_volume(volume: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Trilinear features of ``volume`` (B, C, G, G, G) at normalized points (B, M, 3) -> (B, M, C)."""
    coords = (2.0 * points).view(points.shape[0], 1, 1, -1, 3)  # [-0.5, 0.5] -> grid units, (x, y, z)
    out = F.grid_sample(volume, coords, mode="bilinear", padding_mode="border", align_corners=False)
    return out.view(volume.shape[0], volume.shape[1], -1).transpose(1, 2)


def cell_centres(grid: int, device=None, dtype=None) -> torch.Tensor:
    """Cell-centre coordinates along one axis, in grid units: -1 + (2i + 1)/G."""
    return (torch.arange(grid, device=device, dtype=dtype) * 2 + 1) / grid - 1
