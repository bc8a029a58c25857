"""The Transporter's faster CPU pieces agree with plain reference implementations on fixed inputs.

The references below are the straightforward forms the fast kernels replaced (a farthest-point loop reducing over
xyz, ``topk`` nearest neighbours with gathered features, fp32 training, the default memory layout); they live here
only to pin the results.
"""

from __future__ import annotations

import pytest
import torch
from articulated_goal.common.precision import autocast_context, bf16_supported
from articulated_goal.transporter import unet3d
from articulated_goal.transporter.config import get_preset
from articulated_goal.transporter.losses import transporter_loss
from articulated_goal.transporter.model import Transporter
from articulated_goal.transporter.pointnet2 import (
    INTERP_EPS,
    farthest_point_sample,
    gather_points,
    interpolation_weights,
)
from articulated_goal.transporter.volume import local_max_pool, occupied_cells, voxel_index


def reference_fps(xyz: torch.Tensor, count: int) -> torch.Tensor:
    b, n, _ = xyz.shape
    index = xyz.new_zeros(b, count, dtype=torch.long)
    nearest = xyz.new_full((b, n), float("inf"))
    farthest = xyz.new_zeros(b, dtype=torch.long)
    rows = torch.arange(b)
    for i in range(count):
        index[:, i] = farthest
        nearest = torch.minimum(nearest, ((xyz - xyz[rows, farthest].unsqueeze(1)) ** 2).sum(-1))
        farthest = nearest.argmax(-1)
    return index


def reference_interpolation(fine_xyz, coarse_xyz, coarse_feat):
    d2, index = (torch.cdist(fine_xyz, coarse_xyz) ** 2).topk(3, dim=-1, largest=False)
    weight = 1.0 / (d2 + INTERP_EPS)
    weight = weight / weight.sum(-1, keepdim=True)
    return (gather_points(coarse_feat, index) * weight.unsqueeze(-1)).sum(2)


def reference_local_max_pool(features: torch.Tensor, index: torch.Tensor, grid: int) -> torch.Tensor:
    b, n, c = features.shape
    flat = (index + torch.arange(b).unsqueeze(1) * grid**3).reshape(-1)
    pooled = features.new_zeros(b * grid**3, c).index_reduce(
        0, flat, features.reshape(-1, c), "amax", include_self=False
    )
    return pooled[flat].view(b, n, c)


@pytest.fixture
def clouds() -> torch.Tensor:
    torch.manual_seed(0)
    return torch.rand(6, 700, 3) - 0.5


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_farthest_point_sample_matches_reference(clouds, dtype):
    clouds = clouds.to(dtype)
    assert torch.equal(farthest_point_sample(clouds, 96), reference_fps(clouds, 96))


def test_farthest_point_sample_of_a_cloud_with_equal_distances_takes_the_first():
    """A grid has many points equally far from the chosen ones: NumPy's loop breaks the ties as PyTorch's does."""
    axis = torch.linspace(-0.5, 0.5, 9)
    grid = torch.stack(torch.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(1, -1, 3).repeat(2, 1, 1)
    grid[1] = grid[1].flip(0)
    assert torch.equal(farthest_point_sample(grid, 40), reference_fps(grid, 40))


@pytest.mark.filterwarnings("ignore:index_reduce")
def test_local_max_pool_matches_reference_values_and_gradients(clouds):
    index = voxel_index(clouds, 8)
    feat = torch.randn(6, 700, 5, requires_grad=True)
    ref = reference_local_max_pool(feat, index, 8)
    fast = local_max_pool(feat, occupied_cells(index, 8))
    torch.testing.assert_close(fast, ref, rtol=0, atol=0)
    weight = torch.randn_like(ref)
    grads = [torch.autograd.grad((out * weight).sum(), feat)[0] for out in (ref, fast)]
    torch.testing.assert_close(grads[1], grads[0])


def test_interpolation_matches_reference_values_and_gradients(clouds):
    torch.manual_seed(1)
    coarse_xyz = gather_points(clouds, farthest_point_sample(clouds, 64))
    feat = torch.randn(6, 64, 20, requires_grad=True)
    ref = reference_interpolation(clouds, coarse_xyz, feat)
    (grad_ref,) = torch.autograd.grad(ref.square().sum(), feat)
    fast = interpolation_weights(clouds, coarse_xyz) @ feat
    (grad_fast,) = torch.autograd.grad(fast.square().sum(), feat)
    torch.testing.assert_close(fast, ref, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(grad_fast, grad_ref, rtol=1e-4, atol=1e-4)


def test_interpolation_at_a_coarse_point_takes_its_feature(clouds):
    coarse_xyz = clouds[:, :50]
    feat = torch.randn(6, 50, 4)
    out = interpolation_weights(clouds[:, :50], coarse_xyz) @ feat
    torch.testing.assert_close(out, feat, rtol=1e-3, atol=1e-3)  # cdist leaves d² ≈ 1e-7, not 0


def test_channels_last_unet_matches_the_default_layout(monkeypatch):
    """The two layouts' convolutions round differently (float32), which can flip a max-pool's near-tie and route
    some gradient to a neighbouring cell, so the gradients are compared by direction."""
    torch.manual_seed(0)
    unet = unet3d.UNet3D(16, 6, f_maps=16, levels=3, groups=8)
    volume = torch.randn(2, 16, 16, 16, 16, requires_grad=True)
    weight = torch.randn(2, 6, 16, 16, 16)

    def output_and_grads():
        unet.zero_grad()
        out = unet(volume)
        (out * weight).sum().backward()
        grads = torch.cat([volume.grad.flatten()] + [p.grad.flatten() for p in unet.parameters()])
        volume.grad = None
        return out, grads

    assert unet3d.conv_memory_format(volume) == torch.channels_last_3d  # training on the CPU, outside autocast
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert unet3d.conv_memory_format(volume) == torch.contiguous_format
    with torch.no_grad():  # inference rounds as before
        assert unet3d.conv_memory_format(volume) == torch.contiguous_format
    fast_out, fast_grads = output_and_grads()
    monkeypatch.setattr(unet3d, "conv_memory_format", lambda x: torch.contiguous_format)
    ref_out, ref_grads = output_and_grads()
    assert fast_out.is_contiguous()
    torch.testing.assert_close(fast_out, ref_out, rtol=1e-4, atol=1e-4)
    assert torch.nn.functional.cosine_similarity(fast_grads, ref_grads, dim=0) > 0.999


@pytest.mark.skipif(not bf16_supported(), reason="this CPU has no native bf16 (AVX512-BF16/AMX)")
def test_bf16_training_loss_and_gradients_match_fp32():
    cfg = get_preset("cpu")
    torch.manual_seed(0)
    model = Transporter(cfg.model).train()
    b, n, q = 2, cfg.data.num_points, cfg.data.on_queries + cfg.data.off_queries
    clouds = [torch.rand(b, n, 3) - 0.5 for _ in range(3)]
    shift = torch.tensor([0.05, 0.0, 0.0])
    clouds[1][:, : n // 2] += shift
    clouds[2][:, : n // 2] += 2 * shift
    queries = torch.rand(b, q, 3) - 0.5
    labels = (torch.arange(q) < cfg.data.on_queries).float().expand(b, q)

    def loss_and_grad(precision: str):
        model.zero_grad()
        with autocast_context(torch.device("cpu"), precision)[0]:
            out = model(*clouds, queries)
        loss, terms = transporter_loss(out, labels, cfg.train)
        loss.backward()
        return terms, torch.cat([p.grad.flatten() for p in model.parameters() if p.grad is not None])

    terms32, grad32 = loss_and_grad("fp32")
    terms16, grad16 = loss_and_grad("bf16")
    for key in ("occ_t", "occ_s"):
        assert terms16[key] == pytest.approx(terms32[key], rel=1e-2)
    assert torch.nn.functional.cosine_similarity(grad16, grad32, dim=0) > 0.98
