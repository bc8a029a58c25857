"""The 3D Implicit Transporter network: geometry encoder Φ, keypoint module Ψ, transport and decoder Ω (paper §3.1).

Inputs are clouds in normalized object coordinates (shared bounding box, longest side [-0.5, 0.5], docs/paper_notes.md
§1.2); keypoints come out in grid units [-1, 1], (x, y, z). Training runs on frame triplets (docs/paper_notes.md §1.1):
keypoints for the pairs (1, 2) and (2, 3), frame 2 reconstructed from frame 1's features with frame 2's features
transported in.
"""

from __future__ import annotations

import torch
import torch.nn as nn
from articulated_goal.transporter.config import ModelConfig
from articulated_goal.transporter.decoder import OccupancyDecoder
from articulated_goal.transporter.keypoints import expected_keypoints, gaussian_heatmaps, transport
from articulated_goal.transporter.pointnet import LocalPoolPointNet
from articulated_goal.transporter.pointnet2 import PointNet2Cross
from articulated_goal.transporter.unet3d import UNet3D


class GeometryEncoder(nn.Module):
    """Φ: xyz embedding, local-pool PointNet into the grid, 3D UNet -> (B, C, G, G, G) features.

    The authors' encoder: docs/paper_notes.md §1.3.
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.fc_pos = nn.Linear(3, 2 * cfg.hidden_dim)
        self.points = LocalPoolPointNet(2 * cfg.hidden_dim, cfg.feat_dim, cfg.hidden_dim, cfg.point_blocks, cfg.grid)
        self.unet = UNet3D(cfg.feat_dim, cfg.feat_dim, cfg.unet_f_maps, cfg.unet_levels, cfg.unet_groups)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        return self.unet(self.points(points, self.fc_pos(points)))


class KeypointModule(nn.Module):
    """Ψ: cross-attended PointNet++ features of both clouds -> local-pool PointNet -> UNet -> m saliency volumes."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.backbone = PointNet2Cross(cfg)
        self.points = LocalPoolPointNet(cfg.fp1[-1], cfg.feat_dim, cfg.hidden_dim, cfg.point_blocks, cfg.grid)
        self.unet = UNet3D(cfg.feat_dim, cfg.num_keypoints, cfg.unet_f_maps, cfg.unet_levels, cfg.unet_groups)

    def forward(self, p: torch.Tensor, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Keypoints (B, m, 3) of P and of Q, i-th rows corresponding."""
        fp, fq = self.backbone(p, q)
        logits = self.unet(self.points(torch.cat([p, q]), torch.cat([fp, fq])))
        kp_p, kp_q = expected_keypoints(logits).chunk(2)
        return kp_p, kp_q


class Transporter(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.geometry = GeometryEncoder(cfg)
        self.keypoint = KeypointModule(cfg)
        self.decoder = OccupancyDecoder(cfg.feat_dim, cfg.hidden_dim, cfg.decoder_blocks)

    def keypoints(self, p: torch.Tensor, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Inference: corresponding keypoints of two normalized clouds (B, N, 3) -> 2 × (B, m, 3) grid units."""
        return self.keypoint(p, q)

    def forward(
        self, pc1: torch.Tensor, pc2: torch.Tensor, pc3: torch.Tensor, queries: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Training pass on a triplet; ``queries`` (B, M, 3) are frame 2's occupancy queries.

        Both keypoint passes run as one batch. Gradient paths are the authors' (docs/paper_notes.md §1.10): frame 1's
        features and heatmaps are constants in the transport, so Φ learns from frame 2 and k_1 only from the pose loss.
        """
        b = pc1.shape[0]
        kp_a, kp_b = self.keypoint(torch.cat([pc1, pc2]), torch.cat([pc2, pc3]))
        kp1, kp2b = kp_a[:b], kp_a[b:]
        kp2, kp3 = kp_b[:b], kp_b[b:]
        with torch.no_grad():
            f1 = self.geometry(pc1)
        f2 = self.geometry(pc2)
        grid, sigma = self.cfg.grid, self.cfg.sigma
        moved = transport(gaussian_heatmaps(kp1.detach(), grid, sigma), gaussian_heatmaps(kp2, grid, sigma), f1, f2)
        return {
            "kp1": kp1,
            "kp2": kp2,
            "kp2b": kp2b,
            "kp3": kp3,
            "occ_t": self.decoder(queries, moved),
            "occ_s": self.decoder(queries, f2),
        }
