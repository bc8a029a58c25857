"""Implicit occupancy decoder Ω: surface-occupancy logit of query points from a feature volume.

The authors' decoder is docs/paper_notes.md §1.9.

The query's own coordinates are embedded by a linear layer (q_e, paper Eq. 4); at each of the blocks the
trilinearly sampled volume feature is added before a residual MLP block. Logits are returned, and the loss applies
BCE-with-logits (the authors' probabilities + 1e-5 are replaced, docs/paper_notes.md §6.2 B5).
"""

from __future__ import annotations

import torch
import torch.nn as nn
from articulated_goal.transporter.pointnet import ResnetBlockFC
from articulated_goal.transporter.volume import sample_volume


class OccupancyDecoder(nn.Module):
    def __init__(self, c_feat: int, hidden: int, blocks: int):
        super().__init__()
        self.fc_p = nn.Linear(3, hidden)
        self.fc_c = nn.ModuleList([nn.Linear(c_feat, hidden) for _ in range(blocks)])
        self.blocks = nn.ModuleList([ResnetBlockFC(hidden, hidden) for _ in range(blocks)])
        self.fc_out = nn.Linear(hidden, 1)
        self.act = nn.ReLU()

    def forward(self, queries: torch.Tensor, volume: torch.Tensor) -> torch.Tensor:
        """queries (B, M, 3) normalized, volume (B, C, G, G, G) -> logits (B, M)."""
        feat = sample_volume(volume, queries)
        h = self.fc_p(queries)
        for fc_c, block in zip(self.fc_c, self.blocks):
            h = block(h + fc_c(feat))
        return self.fc_out(self.act(h)).squeeze(-1)
