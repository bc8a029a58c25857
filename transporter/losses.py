"""Training loss L = L_occ_t + L_occ_s + λ1·L_corr + λ2·L_axis (paper Eq. 8 and supplement; notes §2).

- Occupancy: BCE-with-logits of the transported and of the target's own reconstruction, averaged over the queries
  (the authors' BCE on probabilities + 1e-5 with the weight applied twice is replaced, bug B5).
- L_corr: Kabsch fit of all keypoints from frame a to frame b, then the L1 residual summed over keypoints and xyz and
  averaged over the batch, for the pairs (1, 2) and (2, 3) (the released code's form, for which λ1 = 0.01 is tuned;
  the paper writes a squared norm).
- L_axis: 1 − |μ₁₂·μ₂₃| = min(1 − s, 1 + s) between the two fitted rotation axes, only for samples whose both
  rotations are clear of 0 and π, where the axis is noise (bug B6; prismatic motions have R ≈ I).
The Kabsch SVD runs with ``torch.linalg.svd`` on the tensors' device, with a backward that stays finite on coincident,
collinear or identity keypoint sets (see :class:`_PolarRotation`).
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from transporter.config import TrainConfig

POLAR_EPS = 1e-6  # regularizes 1/(σ_i + σ_j) in the rotation's derivative; only matters for degenerate sets


class _PolarRotation(torch.autograd.Function):
    """Proper rotation R maximizing tr(Rᵀ C) for a (…, 3, 3) correlation C = Σ b aᵀ (the Kabsch rotation).

    Forward: C = U S Vᵀ, R = U diag(1, 1, d) Vᵀ with d = sign det(U Vᵀ). Backward: C = R P with P = V diag(σ) Vᵀ,
    σ = (s1, s2, d·s3); for dR = RΩ (Ω skew) the first-order condition gives Ω̃_ij = X̃_ij / (σ_i + σ_j) in the V basis,
    hence ∂L/∂C = R V (W − Wᵀ) Vᵀ with W = K ∘ (Vᵀ Rᵀ ∂L/∂R V). Unlike the generic SVD backward, whose 1/(s_i² − s_j²)
    is infinite whenever two singular values coincide (any symmetric or identity-like set), this only degenerates
    when σ_i + σ_j → 0, i.e. a truly rank-deficient set, and K is regularized there.
    """

    @staticmethod
    def forward(ctx, corr: torch.Tensor) -> torch.Tensor:
        u, s, vh = torch.linalg.svd(corr)
        v = vh.transpose(-1, -2)
        d = torch.where(torch.linalg.det(u @ vh) < 0, -1.0, 1.0).to(corr.dtype)
        sign = torch.stack([torch.ones_like(d), torch.ones_like(d), d], dim=-1)
        rot = (u * sign.unsqueeze(-2)) @ vh
        ctx.save_for_backward(rot, v, s * sign)
        return rot

    @staticmethod
    def backward(ctx, grad_rot: torch.Tensor) -> torch.Tensor:
        rot, v, sigma = ctx.saved_tensors
        pair = sigma.unsqueeze(-1) + sigma.unsqueeze(-2)
        k = pair / (pair ** 2 + POLAR_EPS)
        w = k * (v.transpose(-1, -2) @ rot.transpose(-1, -2) @ grad_rot @ v)
        return rot @ v @ (w - w.transpose(-1, -2)) @ v.transpose(-1, -2)


def kabsch(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Least-squares rigid motion b ≈ R a + t for corresponding points (…, m, 3) -> R (…, 3, 3), t (…, 3).

    Computed in float64 for a well-conditioned SVD; coincident points give R = I and finite gradients.
    """
    a64, b64 = a.double(), b.double()
    ca, cb = a64.mean(-2, keepdim=True), b64.mean(-2, keepdim=True)
    corr = (b64 - cb).transpose(-1, -2) @ (a64 - ca)
    rot = _PolarRotation.apply(corr)
    t = cb.squeeze(-2) - (rot @ ca.transpose(-1, -2)).squeeze(-1)
    return rot.to(a.dtype), t.to(a.dtype)


def rotation_axis_angle(rot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit axis (…, 3) and angle (…) of rotations (…, 3, 3), from the skew part 2 sin θ · μ and the trace.

    The axis is well-defined for θ away from 0 and π; callers mask those (the angle is always valid).
    """
    skew = torch.stack([rot[..., 2, 1] - rot[..., 1, 2], rot[..., 0, 2] - rot[..., 2, 0],
                        rot[..., 1, 0] - rot[..., 0, 1]], dim=-1)
    sin2 = torch.sqrt((skew ** 2).sum(-1) + 1e-12)  # 2 sin θ, never exactly 0 (finite gradients)
    cos2 = rot.diagonal(dim1=-2, dim2=-1).sum(-1) - 1  # 2 cos θ
    return skew / sin2.unsqueeze(-1), torch.atan2(sin2, cos2)


def correspondence_loss(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Σ_{k,xyz} |b − (R a + t)| averaged over the batch, and the fitted rotations (B, 3, 3)."""
    rot, t = kabsch(a, b)
    fitted = a @ rot.transpose(-1, -2) + t.unsqueeze(-2)
    return (b - fitted).abs().sum(dim=(-1, -2)).mean(), rot


def axis_loss(rot_ab: torch.Tensor, rot_bc: torch.Tensor, min_angle: float) -> torch.Tensor:
    """Mean of 1 − |μ_ab·μ_bc| over samples with both angles in [min_angle, π − min_angle] (0 if there are none)."""
    axis_ab, angle_ab = rotation_axis_angle(rot_ab)
    axis_bc, angle_bc = rotation_axis_angle(rot_bc)
    valid = ((angle_ab > min_angle) & (angle_ab < math.pi - min_angle)
             & (angle_bc > min_angle) & (angle_bc < math.pi - min_angle)).to(rot_ab.dtype)
    per_sample = 1 - (axis_ab * axis_bc).sum(-1).abs()
    return (per_sample * valid).sum() / valid.sum().clamp(min=1)


def transporter_loss(out: dict[str, torch.Tensor], labels: torch.Tensor,
                     cfg: TrainConfig) -> tuple[torch.Tensor, dict[str, float]]:
    """Total loss and its float terms, from the model's training outputs and frame 2's occupancy labels (B, M)."""
    occ_t = F.binary_cross_entropy_with_logits(out["occ_t"].float(), labels)
    occ_s = F.binary_cross_entropy_with_logits(out["occ_s"].float(), labels)
    corr_12, rot_12 = correspondence_loss(out["kp1"].float(), out["kp2"].float())
    corr_23, rot_23 = correspondence_loss(out["kp2b"].float(), out["kp3"].float())
    corr = (corr_12 + corr_23) / 2
    axis = axis_loss(rot_12, rot_23, cfg.min_axis_angle)
    total = (cfg.occ_t_weight * occ_t + cfg.occ_s_weight * occ_s + cfg.corr_weight * corr
             + cfg.axis_weight * axis)
    with torch.no_grad():
        acc = ((out["occ_t"] > 0) == (labels > 0.5)).float().mean()
    terms = {"loss": total.item(), "occ_t": occ_t.item(), "occ_s": occ_s.item(), "corr": corr.item(),
             "axis": axis.item(), "occ_t_acc": acc.item()}
    return total, terms
