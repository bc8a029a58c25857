"""Training loss L = L_occ_t + L_occ_s + λ1·L_corr + λ2·L_axis (paper Eq. 8; docs/paper_notes.md §2, bugs §6.2).

- Occupancy: BCE-with-logits of the transported and of the target's own reconstruction, averaged over the queries
  (the authors' BCE on probabilities + 1e-5 with the weight applied twice is replaced, bug B5).
- L_corr: Kabsch fit of all keypoints from frame a to frame b, then the L1 residual summed over keypoints and xyz and
  averaged over the batch, for the pairs (1, 2) and (2, 3) (the released code's form, for which λ1 = 0.01 is tuned;
  the paper writes a squared norm).
- L_axis: 1 − |μ₁₂·μ₂₃| = min(1 − s, 1 + s) between the two fitted rotation axes, only for samples whose both
  rotations are clear of 0 and π, where the axis is noise (bug B6; prismatic motions have R ≈ I).
The Kabsch fit and the rotation axes come from ``common.geometry`` (``kabsch_torch``: ``torch.linalg.svd`` on the
tensors' device, with a backward that stays finite on coincident, collinear or identity keypoint sets).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from articulated_goal.common.geometry import kabsch_torch as kabsch
from articulated_goal.common.geometry import rotation_axis_angle_torch as rotation_axis_angle
from articulated_goal.transporter.config import TrainConfig


def correspondence_loss(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Σ_{k,xyz} |b − (R a + t)| averaged over the batch, and the fitted rotations (B, 3, 3)."""
    rot, t = kabsch(a, b)
    fitted = a @ rot.transpose(-1, -2) + t.unsqueeze(-2)
    return (b - fitted).abs().sum(dim=(-1, -2)).mean(), rot


def axis_loss(rot_ab: torch.Tensor, rot_bc: torch.Tensor, min_angle: float) -> torch.Tensor:
    """Mean of 1 − |μ_ab·μ_bc| over samples with both angles in [min_angle, π − min_angle] (0 if there are none)."""
    axis_ab, angle_ab = rotation_axis_angle(rot_ab)
    axis_bc, angle_bc = rotation_axis_angle(rot_bc)
    valid = (
        (angle_ab > min_angle)
        & (angle_ab < math.pi - min_angle)
        & (angle_bc > min_angle)
        & (angle_bc < math.pi - min_angle)
    ).to(rot_ab.dtype)
    per_sample = 1 - (axis_ab * axis_bc).sum(-1).abs()
    return (per_sample * valid).sum() / valid.sum().clamp(min=1)


def transporter_loss(
    out: dict[str, torch.Tensor], labels: torch.Tensor, cfg: TrainConfig
) -> tuple[torch.Tensor, dict[str, float]]:
    """Total loss and its float terms, from the model's training outputs and frame 2's occupancy labels (B, M)."""
    occ_t = F.binary_cross_entropy_with_logits(out["occ_t"].float(), labels)
    occ_s = F.binary_cross_entropy_with_logits(out["occ_s"].float(), labels)
    corr_12, rot_12 = correspondence_loss(out["kp1"].float(), out["kp2"].float())
    corr_23, rot_23 = correspondence_loss(out["kp2b"].float(), out["kp3"].float())
    corr = (corr_12 + corr_23) / 2
    axis = axis_loss(rot_12, rot_23, cfg.min_axis_angle)
    total = cfg.occ_t_weight * occ_t + cfg.occ_s_weight * occ_s + cfg.corr_weight * corr + cfg.axis_weight * axis
    with torch.no_grad():
        acc = ((out["occ_t"] > 0) == (labels > 0.5)).float().mean()
    terms = {
        "loss": total.item(),
        "occ_t": occ_t.item(),
        "occ_s": occ_s.item(),
        "corr": corr.item(),
        "axis": axis.item(),
        "occ_t_acc": acc.item(),
    }
    return total, terms
