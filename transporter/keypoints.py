"""Saliency volumes -> keypoints, keypoints -> Gaussian heatmaps, and the feature transport of paper Eq. 3."""

from __future__ import annotations

import torch
from articulated_goal.transporter.volume import cell_centres


def expected_keypoints(logits: torch.Tensor) -> torch.Tensor:
    """Spatial softmax over each channel of (B, m, G, G, G), then the expected cell centre -> (B, m, 3) as (x, y, z).

    The expectation is taken on the three marginals, which equals the full 3-D expectation (docs/paper_notes.md §1.6).
    """
    b, m, g = logits.shape[:3]
    prob = torch.softmax(logits.reshape(b, m, -1).float(), dim=-1).view(b, m, g, g, g)
    centres = cell_centres(g, device=logits.device, dtype=prob.dtype)
    x = (prob.sum(dim=(2, 3)) * centres).sum(-1)
    y = (prob.sum(dim=(2, 4)) * centres).sum(-1)
    z = (prob.sum(dim=(3, 4)) * centres).sum(-1)
    return torch.stack([x, y, z], dim=-1)


def gaussian_heatmaps(keypoints: torch.Tensor, grid: int, sigma: float) -> torch.Tensor:
    """exp(-‖g − μ‖² / σ²) on the cell centres, one channel per keypoint: (B, m, 3) -> (B, m, G, G, G).

    As the authors' code, there is no ½ in the exponent: σ is the e⁻¹ radius in grid units
    (docs/paper_notes.md §1.7, B9).
    """
    centres = cell_centres(grid, device=keypoints.device, dtype=keypoints.dtype)
    d2 = (centres.view(1, 1, grid) - keypoints.unsqueeze(-1)) ** 2 / sigma**2  # (B, m, 3, G) per axis
    gx, gy, gz = torch.exp(-d2[:, :, 0]), torch.exp(-d2[:, :, 1]), torch.exp(-d2[:, :, 2])
    return gz[..., :, None, None] * gy[..., None, :, None] * gx[..., None, None, :]


def transport(
    source_heat: torch.Tensor, target_heat: torch.Tensor, source_feat: torch.Tensor, target_feat: torch.Tensor
) -> torch.Tensor:
    """Paper Eq. 3, applied keypoint by keypoint as the released code does (docs/paper_notes.md §1.8).

    out_0 = Φ(o_s); out_k = (1 − H_s,k)(1 − H_t,k)·out_{k−1} + H_t,k·Φ(o_t): erase the source features at both
    keypoint sets and paste the target features around the target keypoints. Heatmaps (B, m, G, G, G) broadcast over
    the feature channels of the (B, C, G, G, G) volumes.
    """
    out = source_feat
    for k in range(source_heat.shape[1]):
        s, t = source_heat[:, k : k + 1], target_heat[:, k : k + 1]
        out = (1 - s) * (1 - t) * out + t * target_feat
    return out
