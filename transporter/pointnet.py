"""Point MLP with local pooling that turns per-point features into a feature volume.

The authors' layout: docs/paper_notes.md §1.3 and §1.5 D.

Block 0 maps the input features to the hidden width; every later block first max-pools the features over each
point's voxel and concatenates that with the point's own features, so a point sees its neighbourhood. The final
features are averaged into the grid (scatter-mean). Used by the geometry encoder Φ and by the keypoint module Ψ.
"""

from __future__ import annotations

import torch
import torch.nn as nn
from articulated_goal.transporter.volume import local_max_pool, occupied_cells, scatter_mean, voxel_index


class ResnetBlockFC(nn.Module):
    """x ↦ shortcut(x) + fc_1(ReLU(fc_0(ReLU(x)))), fc_1 zero-initialized so each block starts as the identity."""

    def __init__(self, size_in: int, size_out: int):
        super().__init__()
        hidden = min(size_in, size_out)
        self.fc_0 = nn.Linear(size_in, hidden)
        self.fc_1 = nn.Linear(hidden, size_out)
        self.shortcut = nn.Linear(size_in, size_out, bias=False) if size_in != size_out else nn.Identity()
        self.act = nn.ReLU()
        nn.init.zeros_(self.fc_1.weight)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.shortcut(x) + self.fc_1(self.act(self.fc_0(self.act(x))))


class LocalPoolPointNet(nn.Module):
    """(points (B, N, 3), features (B, N, c_in)) -> feature volume (B, c_out, G, G, G)."""

    def __init__(self, c_in: int, c_out: int, hidden: int, blocks: int, grid: int):
        super().__init__()
        self.grid = grid
        self.blocks = nn.ModuleList(
            [ResnetBlockFC(c_in, hidden)] + [ResnetBlockFC(2 * hidden, hidden) for _ in range(blocks - 1)]
        )
        self.fc_c = nn.Linear(hidden, c_out)

    def forward(self, points: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        index = voxel_index(points, self.grid)
        cells = occupied_cells(index, self.grid)
        x = self.blocks[0](features)
        for block in self.blocks[1:]:
            x = block(torch.cat([x, local_max_pool(x, cells)], dim=-1))
        return scatter_mean(self.fc_c(x), index, self.grid)
