"""The 3D Implicit Transporter: layer conventions, transport and keypoints on hand-made volumes, the Kabsch loss on
degenerate sets, gradients, a tiny overfit, checkpoints, the training CLI and the world-frame detector.

Everything runs on the ``tiny`` preset and synthetic sequences (a box with a hinged door), so no rendered data is
needed.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from articulated_goal.common.checkpoint import CheckpointError
from articulated_goal.common.geometry import kabsch_torch as kabsch
from articulated_goal.common.geometry import rotation_axis_angle_torch as rotation_axis_angle
from articulated_goal.common.resources import shipped_checkpoint
from articulated_goal.transporter import TransporterDetector
from articulated_goal.transporter import train as train_cli
from articulated_goal.transporter.checkpoint import load_model, read_checkpoint, save_checkpoint
from articulated_goal.transporter.config import PRESETS, TransporterConfig, get_preset
from articulated_goal.transporter.dataset import SampleStream, TripletDataset, make_sample, ordered_triplets
from articulated_goal.transporter.keypoints import expected_keypoints, gaussian_heatmaps, transport
from articulated_goal.transporter.losses import axis_loss, correspondence_loss, transporter_loss
from articulated_goal.transporter.model import Transporter
from articulated_goal.transporter.normalize import resample_indices
from articulated_goal.transporter.pointnet2 import ball_query, farthest_point_sample
from articulated_goal.transporter.sequences import save_sequence, sequence_path
from articulated_goal.transporter.volume import cell_centres, sample_volume, scatter_mean, voxel_index
from torch.utils.data import default_collate

TINY = get_preset("tiny")
PAPER_PARAMETERS = 8_965_991  # docs/paper_notes.md §1.5 / §7: the released model, [measured]


def door_sequence(rng: np.random.Generator, frames: int = 11, points: int = 512) -> dict:
    """A 1 × 0.6 × 0.8 m box (static) with a 1 × 0.8 m door hinged at a front edge, swept 0.1–1.0 of 90°."""
    fractions = np.linspace(0.1, 1.0, frames).astype(np.float32)
    n_base = points // 2
    lo, hi = np.array([-0.5, -0.3, 0.0]), np.array([0.5, 0.3, 0.8])
    base = rng.uniform(lo, hi, (n_base, 3))
    face = rng.integers(0, 3, n_base)
    base[np.arange(n_base), face] = np.where(rng.random(n_base) < 0.5, lo[face], hi[face])
    door = np.stack(
        [rng.uniform(0, 1, points - n_base), np.zeros(points - n_base), rng.uniform(0, 0.8, points - n_base)], 1
    )
    clouds, poses = [], []
    for f in fractions:
        a = f * math.pi / 2
        pose = np.eye(4)
        pose[:3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
        pose[:3, 3] = [-0.5, -0.32, 0.0]
        clouds.append(np.concatenate([base, door @ pose[:3, :3].T + pose[:3, 3]]))
        poses.append(pose)
    labels = np.r_[-np.ones(n_base), np.ones(points - n_base)].astype(np.int16)
    return {
        "points": np.stack(clouds),
        "link_index": np.tile(labels, (frames, 1)),
        "qpos": (fractions * math.pi / 2)[:, None],
        "moving_link_pose": np.stack(poses),
        "fractions": fractions,
        "joint_index": 0,
        "moving_link": 1,
        "joint_type": "revolute",
        "category": "Synthetic",
        "instance": "0",
        "yaw": 0.0,
    }


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """One intra-op thread: these small ops gain nothing from more, and a busy machine makes two much slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def data_roots(tmp_path_factory):
    roots = {}
    for split, count, seed in (("train", 3, 0), ("val", 2, 1)):
        root = tmp_path_factory.mktemp(split)
        rng = np.random.default_rng(seed)
        for k in range(count):
            save_sequence(sequence_path(root, "Synthetic", str(seed), k), door_sequence(rng))
        (root / "config.json").write_text(json.dumps({"split": split, "asset_root": None}))  # as make_dataset
        roots[split] = root
    return roots


def tiny_batch(size: int = 2, seed: int = 0) -> dict[str, torch.Tensor]:
    seq = door_sequence(np.random.default_rng(seed))
    triplets = ordered_triplets(seq["fractions"], TINY.data.gap_range)
    return default_collate(
        [make_sample(seq["points"], triplets, TINY.data, np.random.default_rng(seed + i)) for i in range(size)]
    )


# ------------------------------------------------------------------------------------------------ presets
def test_paper_preset_has_the_authors_parameter_count():
    model = Transporter(PRESETS["paper"].model)
    count = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    assert count(model) == PAPER_PARAMETERS
    assert (count(model.geometry), count(model.keypoint), count(model.keypoint.backbone), count(model.decoder)) == (
        4_150_656,
        4_799_334,
        649_792,
        16_001,
    )


def test_config_round_trip_and_incompatible_dicts():
    for cfg in PRESETS.values():
        assert TransporterConfig.from_dict(cfg.to_dict()) == cfg
    d = TINY.to_dict()
    d["model"]["new_knob"] = 1
    with pytest.raises(ValueError, match="unknown keys"):
        TransporterConfig.from_dict(d)
    with pytest.raises(ValueError, match="unknown config"):
        get_preset("huge")


# ------------------------------------------------------------------------------------------------ conventions
def test_one_voxel_convention_for_binning_sampling_and_keypoints():
    g = 8
    centres = cell_centres(g)
    i, j, k = 5, 2, 7  # x, y, z cell
    point = torch.tensor([[[centres[i] / 2, centres[j] / 2, centres[k] / 2]]])  # normalized [-0.5, 0.5]
    assert voxel_index(point, g).item() == i + g * j + g * g * k
    volume = torch.zeros(1, 1, g, g, g)
    volume[0, 0, k, j, i] = 3.0
    assert sample_volume(volume, point).item() == pytest.approx(3.0)  # the cell centre samples exactly its cell
    grid = scatter_mean(torch.tensor([[[1.0], [3.0]]]), torch.tensor([[4, 4]]), g)
    assert grid[0, 0].flatten()[4].item() == 2.0 and grid.sum().item() == 2.0


def test_softmax_expectation_of_a_peaked_volume_lands_on_the_peak():
    g = 16
    logits = torch.zeros(2, 3, g, g, g)
    cells = [(3, 12, 7), (0, 0, 15), (9, 9, 9)]  # (x, y, z)
    for c, (x, y, z) in enumerate(cells):
        logits[:, c, z, y, x] = 60.0
    kp = expected_keypoints(logits)
    centres = cell_centres(g)
    expect = torch.tensor([[centres[x], centres[y], centres[z]] for x, y, z in cells])
    assert kp.shape == (2, 3, 3)
    torch.testing.assert_close(kp, expect.expand(2, 3, 3), atol=1e-5, rtol=0)
    flat = expected_keypoints(torch.zeros(1, 1, g, g, g))
    torch.testing.assert_close(flat, torch.zeros(1, 1, 3), atol=1e-6, rtol=0)  # uniform -> the centre


def test_gaussian_heatmap_peak_and_radius():
    g, sigma = 32, 0.3
    centres = cell_centres(g)
    kp = torch.tensor([[[centres[10], centres[20], centres[5]]]])
    heat = gaussian_heatmaps(kp, g, sigma)
    assert heat.shape == (1, 1, g, g, g) and heat[0, 0, 5, 20, 10].item() == pytest.approx(1.0)
    d = (centres[10 + 4] - centres[10]).item()
    assert heat[0, 0, 5, 20, 14].item() == pytest.approx(math.exp(-(d**2) / sigma**2), rel=1e-5)


def test_transport_equation_on_hand_made_volumes():
    """Two keypoints, unrolled by hand: out = F1·Π(1−s)(1−t) + Σ_k t_k·Π_{j>k}(1−s_j)(1−t_j)·F2."""
    torch.manual_seed(0)
    f1, f2 = torch.randn(1, 2, 4, 4, 4), torch.randn(1, 2, 4, 4, 4)
    s, t = torch.rand(1, 2, 4, 4, 4), torch.rand(1, 2, 4, 4, 4)
    keep = lambda k: (1 - s[:, k : k + 1]) * (1 - t[:, k : k + 1])  # noqa: E731
    expected = f1 * keep(0) * keep(1) + t[:, :1] * keep(1) * f2 + t[:, 1:2] * f2
    torch.testing.assert_close(transport(s, t, f1, f2), expected)
    zero, one = torch.zeros(1, 1, 4, 4, 4), torch.ones(1, 1, 4, 4, 4)
    torch.testing.assert_close(transport(zero, zero, f1, f2), f1)  # no keypoint mass: the source is kept
    torch.testing.assert_close(transport(zero, one, f1, f2), f2.expand_as(f1))  # full target mass: the target


def test_fps_and_ball_query():
    torch.manual_seed(0)
    xyz = torch.rand(2, 200, 3)
    idx = farthest_point_sample(xyz, 20)
    assert idx[:, 0].tolist() == [0, 0] and all(len(set(row.tolist())) == 20 for row in idx)
    assert torch.equal(idx, farthest_point_sample(xyz, 20))  # deterministic
    centres = xyz[:, :5]
    nb = ball_query(xyz, centres, 0.2, 8)
    assert nb.shape == (2, 5, 8)
    d = (xyz.gather(1, nb.view(2, -1, 1).expand(-1, -1, 3)).view(2, 5, 8, 3) - centres.unsqueeze(2)).norm(dim=-1)
    assert (d <= 0.2 + 1e-6).all()


# ------------------------------------------------------------------------------------------------ losses
def test_kabsch_recovers_a_rigid_motion():
    torch.manual_seed(0)
    a = torch.randn(4, 6, 3, dtype=torch.float64)
    axis = torch.nn.functional.normalize(torch.randn(4, 3, dtype=torch.float64), dim=-1)
    angle = torch.tensor([0.3, 1.0, 2.0, 3.0], dtype=torch.float64)
    k = torch.zeros(4, 3, 3, dtype=torch.float64)
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - k.transpose(1, 2)
    rot = torch.linalg.matrix_exp(k * angle.view(4, 1, 1))
    b = a @ rot.transpose(1, 2) + torch.randn(4, 1, 3, dtype=torch.float64)
    r, t = kabsch(a, b)
    torch.testing.assert_close(r, rot)
    got_axis, got_angle = rotation_axis_angle(r)
    torch.testing.assert_close(got_angle, angle)
    torch.testing.assert_close(got_axis[:3], axis[:3])  # θ = 3.0 is near π: the axis is masked there
    assert torch.autograd.gradcheck(
        lambda x, y: kabsch(x, y), (a[:2].clone().requires_grad_(), b[:2].clone().requires_grad_())
    )


@pytest.mark.parametrize("case", ["coincident", "identity", "collinear", "planar_symmetric", "tiny_noise"])
def test_pose_losses_stay_finite_on_degenerate_keypoints(case):
    torch.manual_seed(1)
    base = {
        "coincident": torch.full((2, 6, 3), 0.2),
        "identity": torch.randn(2, 6, 3),
        "collinear": torch.linspace(-1, 1, 6).view(1, 6, 1) * torch.tensor([0.3, -0.2, 0.1]).expand(2, 6, 3),
        "planar_symmetric": torch.tensor([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 0], [0, 0, 0]]).expand(
            2, 6, 3
        ),
        "tiny_noise": torch.full((2, 6, 3), 0.1),
    }[case].clone()
    a = base.clone().requires_grad_()
    b = (base + (1e-7 * torch.randn_like(base) if case == "tiny_noise" else 0)).clone().requires_grad_()
    corr, rot = correspondence_loss(a, b)
    loss = corr + axis_loss(rot, rot, 0.05)
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(a.grad).all() and torch.isfinite(b.grad).all()
    assert corr.item() < 1e-5


def test_axis_loss_ignores_sign_and_skips_negligible_rotations():
    def rz(angle, axis=2):
        c, s = math.cos(angle), math.sin(angle)
        m = torch.eye(3)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
        return m.unsqueeze(0)

    assert axis_loss(rz(0.5), rz(-0.7), 0.05).item() == pytest.approx(0.0, abs=1e-6)  # parallel, opposite sign
    assert axis_loss(rz(0.5), rz(0.5, axis=0), 0.05).item() == pytest.approx(1.0, abs=1e-6)  # perpendicular
    assert axis_loss(rz(0.01), rz(0.5, axis=0), 0.05).item() == 0.0  # negligible rotation: no axis term


# ------------------------------------------------------------------------------------------------ model
def test_shapes_and_dtypes_end_to_end():
    torch.manual_seed(0)
    model = Transporter(TINY.model)
    batch = tiny_batch()
    n, q, m = TINY.data.num_points, TINY.data.on_queries + TINY.data.off_queries, TINY.model.num_keypoints
    assert batch["pc1"].shape == (2, n, 3) and batch["queries"].shape == (2, q, 3) and batch["labels"].shape == (2, q)
    out = model(batch["pc1"], batch["pc2"], batch["pc3"], batch["queries"])
    for key in ("kp1", "kp2", "kp2b", "kp3"):
        assert out[key].shape == (2, m, 3) and out[key].dtype == torch.float32
        assert out[key].abs().max() <= 1
    assert out["occ_t"].shape == out["occ_s"].shape == (2, q) and out["occ_t"].dtype == torch.float32
    loss, terms = transporter_loss(out, batch["labels"], TINY.train)
    assert loss.ndim == 0 and set(terms) == {"loss", "occ_t", "occ_s", "corr", "axis", "occ_t_acc"}
    assert terms["occ_t"] == pytest.approx(math.log(2), abs=0.2)  # untrained: chance-level BCE


def test_gradient_reaches_every_trainable_parameter():
    torch.manual_seed(0)
    model = Transporter(TINY.model)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    batch = tiny_batch()
    for _ in range(3):  # fc_1 layers start at zero, so the first step cannot reach the fc_0 before them
        out = model(batch["pc1"], batch["pc2"], batch["pc3"], batch["queries"])
        loss, _ = transporter_loss(out, batch["labels"], TINY.train)
        opt.zero_grad()
        loss.backward()
        opt.step()
    dead = [name for name, p in model.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not dead


def test_overfitting_one_tiny_batch_drives_the_occupancy_loss_down():
    torch.manual_seed(0)
    model = Transporter(TINY.model)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    batch = tiny_batch()
    history = []
    for _ in range(200):
        out = model(batch["pc1"], batch["pc2"], batch["pc3"], batch["queries"])
        loss, terms = transporter_loss(out, batch["labels"], TINY.train)
        opt.zero_grad()
        loss.backward()
        opt.step()
        history.append(terms["occ_t"] + terms["occ_s"])
    assert np.mean(history[-10:]) < 0.6 * history[0]


# ------------------------------------------------------------------------------------------------ data
def test_dataset_triplets_normalization_and_determinism(data_roots):
    fractions = np.linspace(0.1, 1.0, 11)
    triplets = ordered_triplets(fractions, (0.15, 0.45))
    assert len(triplets) and (np.diff(triplets, axis=1) >= 2).all() and (np.diff(triplets, axis=1) <= 5).all()
    train = TripletDataset(data_roots["train"], TINY.data, seed=0)
    val = TripletDataset(data_roots["val"], TINY.data, seed=0, val_size=4)
    assert len(train) == 3 * 11 and len(val) == 4
    a, b = train[5], train[5]
    assert all(torch.equal(a[k], b[k]) for k in a)  # a sample is a function of its number
    assert not torch.equal(train[5]["pc1"], train[5 + len(train)]["pc1"])  # a new epoch redraws
    clouds = torch.cat([a["pc1"], a["pc2"], a["pc3"]])
    span = clouds.max(0).values - clouds.min(0).values
    assert span.max().item() == pytest.approx(1.0, abs=1e-5) and clouds.abs().max() <= 0.5 + 1e-5  # B1: all frames
    assert a["labels"].sum().item() == TINY.data.on_queries
    with pytest.raises(IndexError):
        val[4]
    assert list(zip(range(3), SampleStream(start=6, rank=1, world=2))) == [(0, 7), (1, 9), (2, 11)]


# ------------------------------------------------------------------------------------------------ checkpoints
def test_checkpoint_round_trip_and_clear_errors(tmp_path):
    torch.manual_seed(0)
    model = Transporter(TINY.model).eval()
    path = tmp_path / "tiny.pt"
    save_checkpoint(path, model, TINY, {"data": "synthetic", "step": 7})
    loaded, cfg, meta = load_model(path)
    assert cfg == TINY and meta == {"data": "synthetic", "step": 7}
    batch = tiny_batch()
    with torch.no_grad():
        for x, y in zip(model.keypoints(batch["pc1"], batch["pc2"]), loaded.keypoints(batch["pc1"], batch["pc2"])):
            torch.testing.assert_close(x, y, rtol=0, atol=0)

    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint at all")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[:1000])
    torch.save(model.state_dict(), tmp_path / "bare.pt")
    payload = read_checkpoint(path)
    payload["config"] = TINY.to_dict()
    payload["model"] = Transporter(get_preset("cpu").model).state_dict()  # another preset's weights
    torch.save(payload, tmp_path / "mismatch.pt")
    payload["config"] = {**TINY.to_dict(), "extra": 1}
    torch.save(payload, tmp_path / "badconfig.pt")
    expected = {
        "garbage.pt": "not a readable",
        "truncated.pt": "not a readable",
        "bare.pt": "not a",
        "mismatch.pt": "do not match",
        "badconfig.pt": "incompatible config",
        "absent.pt": "no such",
    }
    for name, message in expected.items():
        with pytest.raises(CheckpointError, match=message):
            load_model(tmp_path / name)


# ------------------------------------------------------------------------------------------------ detector
def test_detect_is_world_frame_and_equivariant_to_translation_and_scale(tmp_path):
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "tiny.pt", Transporter(TINY.model), TINY, {})
    detector = TransporterDetector.from_checkpoint(tmp_path / "tiny.pt", device="cpu")
    seq = door_sequence(np.random.default_rng(3), points=700)
    pc_a, pc_b = seq["points"][1], seq["points"][8][:650]
    kp_a, kp_b = detector.detect(pc_a, pc_b)
    assert kp_a.shape == kp_b.shape == (TINY.model.num_keypoints, 3) and kp_a.dtype == np.float64
    lo, hi = np.minimum(pc_a.min(0), pc_b.min(0)), np.maximum(pc_a.max(0), pc_b.max(0))
    assert (kp_a >= lo - 1e-6).all() and (kp_a <= hi + 1e-6).all()  # world frame, inside the objects' box
    again = detector.detect(pc_a, pc_b)
    assert np.array_equal(again[0], kp_a) and np.array_equal(again[1], kp_b)  # deterministic
    scale, shift = 2.5, np.array([3.0, -1.0, 0.7])
    moved = detector.detect(pc_a * scale + shift, pc_b * scale + shift)
    np.testing.assert_allclose(moved[0], kp_a * scale + shift, atol=1e-4)
    np.testing.assert_allclose(moved[1], kp_b * scale + shift, atol=1e-4)
    part_a, part_b = seq["link_index"][1] == 1, seq["link_index"][8][:650] == 1
    on_part = np.concatenate(detector.detect(pc_a, pc_b, part_a, part_b))
    part = np.concatenate([pc_a[part_a], pc_b[part_b]])  # only the parts are seen: keypoints lie in their box
    assert (on_part >= part.min(0) - 1e-6).all() and (on_part <= part.max(0) + 1e-6).all()
    with pytest.raises(ValueError, match="pc_b"):
        detector.detect(pc_a, pc_b[:, :2])


def test_yaw_views_turn_each_views_keypoints_back_to_the_same_world_points(tmp_path):
    # A stand-in network that puts every keypoint on the first input point of each cloud: whatever the views, the
    # turned-back keypoints are that point in the world, so the average is too.
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "tiny.pt", Transporter(TINY.model), TINY, {})
    seq = door_sequence(np.random.default_rng(4), points=600)
    pc_a, pc_b = seq["points"][2] + [0.4, -0.2, 0.1], seq["points"][9]
    m = TINY.model.num_keypoints
    found = {}
    for views in [(0.0,), (-45.0, 0.0, 45.0), (30.0, 170.0)]:
        detector = TransporterDetector.from_checkpoint(tmp_path / "tiny.pt", device="cpu", yaw_views=views)
        detector.model.keypoints = lambda p, q: (2 * p[:, :1].repeat(1, m, 1), 2 * q[:, :1].repeat(1, m, 1))
        found[views] = detector.detect(pc_a, pc_b)
    rng = np.random.default_rng(0)  # the detector's resampling seed: its first picked point of each cloud
    first_a = pc_a[resample_indices(len(pc_a), TINY.data.num_points, rng)][0]
    first_b = pc_b[resample_indices(len(pc_b), TINY.data.num_points, rng)][0]
    for kp_a, kp_b in found.values():
        np.testing.assert_allclose(kp_a, np.tile(first_a, (m, 1)), atol=1e-5)
        np.testing.assert_allclose(kp_b, np.tile(first_b, (m, 1)), atol=1e-5)


def test_yaw_views_average_the_single_view_detections(tmp_path):
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "tiny.pt", Transporter(TINY.model), TINY, {})
    seq = door_sequence(np.random.default_rng(5), points=600)
    pc_a, pc_b = seq["points"][0], seq["points"][7]
    views = (-45.0, 0.0, 45.0)
    joint = TransporterDetector.from_checkpoint(tmp_path / "tiny.pt", device="cpu", yaw_views=views)
    singles = [
        TransporterDetector.from_checkpoint(tmp_path / "tiny.pt", device="cpu", yaw_views=(v,)).detect(pc_a, pc_b)
        for v in views
    ]
    kp_a, kp_b = joint.detect(pc_a, pc_b)
    np.testing.assert_allclose(kp_a, np.mean([s[0] for s in singles], axis=0), atol=1e-5)
    np.testing.assert_allclose(kp_b, np.mean([s[1] for s in singles], axis=0), atol=1e-5)
    assert not np.allclose(singles[0][0], singles[2][0], atol=1e-3)  # the views do differ
    for bad in [(), (float("nan"),), tuple(range(17))]:
        with pytest.raises(ValueError, match="yaw views"):
            TransporterDetector.from_checkpoint(tmp_path / "tiny.pt", device="cpu", yaw_views=bad)


# ------------------------------------------------------------------------------------------------ training CLI
def test_train_cli_saves_logs_and_resumes(data_roots, tmp_path):
    out = tmp_path / "run"
    base = [
        "--config",
        "tiny",
        "--data",
        str(data_roots["train"]),
        "--val-data",
        str(data_roots["val"]),
        "--out",
        str(out),
        "--threads",
        "1",
        "--log-every",
        "2",
    ]
    train_cli.main([*base, "--max-steps", "4"])
    assert {p.name for p in out.iterdir()} >= {"best.pt", "last.pt", "log.csv"}
    with pytest.raises(SystemExit, match="--resume"):
        train_cli.main([*base, "--max-steps", "4"])
    train_cli.main([*base, "--max-steps", "6", "--resume"])
    last = read_checkpoint(out / "last.pt")
    assert last["train_state"]["step"] == 6 and last["meta"]["step"] == 6
    assert last["meta"]["data"] == [str(data_roots["train"])] and last["meta"]["metrics"]["val"]["loss"] > 0
    mix = last["meta"]["data_mix"]
    assert mix["train"][0]["sequences_per_category"] == {"Synthetic": 3} and mix["val"][0]["split"] == "val"
    assert last["train_state"]["lr_drop_step"] == 3  # 60% of the first run's 4 steps; kept on resume
    assert "train_state" not in read_checkpoint(out / "best.pt")
    rows = (out / "log.csv").read_text().splitlines()
    assert rows[0].startswith("step,split,lr,loss") and sum(",val," in r for r in rows) == 2
    with pytest.raises(SystemExit, match="holds 'train' sequences; this argument takes 'val'"):
        train_cli.main([*base[:4], "--val-data", str(data_roots["train"]), "--out", str(tmp_path / "other")])
    with pytest.raises(SystemExit, match="config 'tiny', not 'cpu'"):
        train_cli.main([*base[:1], "cpu", *base[2:], "--resume"])


def test_train_cli_starts_a_new_run_from_earlier_weights(data_roots, tmp_path):
    base = [
        "--config",
        "tiny",
        "--data",
        str(data_roots["train"]),
        "--val-data",
        str(data_roots["val"]),
        "--threads",
        "1",
        "--max-steps",
        "2",
    ]
    train_cli.main([*base, "--out", str(tmp_path / "first")])
    first = read_checkpoint(tmp_path / "first" / "best.pt")
    train_cli.main([*base, "--out", str(tmp_path / "second"), "--init-from", str(tmp_path / "first" / "best.pt")])
    second = read_checkpoint(tmp_path / "second" / "last.pt")
    init = second["meta"]["init_from"]
    assert init["step"] == first["meta"]["step"] == 2 and init["cumulative_step"] == 2
    assert init["data_mix"] == first["meta"]["data_mix"] and second["train_state"]["step"] == 2
    third_out = tmp_path / "third"  # a chain keeps the cumulative count; a resumed run keeps its start
    train_cli.main([*base, "--out", str(third_out), "--init-from", str(tmp_path / "second" / "last.pt")])
    train_cli.main([*base[:-1], "3", "--out", str(third_out), "--resume"])
    assert read_checkpoint(third_out / "last.pt")["meta"]["init_from"]["cumulative_step"] == 4
    with pytest.raises(SystemExit, match="--init-from starts a new run"):
        train_cli.main([*base, "--out", str(third_out), "--resume", "--init-from", str(tmp_path / "first" / "best.pt")])
    with pytest.raises(SystemExit, match="differs from the 'cpu' preset"):
        train_cli.main(
            [
                *base[:1],
                "cpu",
                *base[2:],
                "--out",
                str(tmp_path / "other"),
                "--init-from",
                str(tmp_path / "first" / "best.pt"),
            ]
        )
    (tmp_path / "broken.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(SystemExit, match="--init-from: .*broken.pt"):
        train_cli.main([*base, "--out", str(tmp_path / "other"), "--init-from", str(tmp_path / "broken.pt")])


# Losses of the first four steps and the validation of a tiny run (seed 0, fp32, the data of ``data_roots``) by the
# trainer from before common.training (commit 721dc31): a change of the sample stream, of the update order or of the
# schedule changes them.
PREVIOUS_TRAINER_LOSSES = [1.3861852884292603, 1.3896454572677612, 1.3622844219207764, 1.3567959070205688]
PREVIOUS_TRAINER_VAL_LOSS = 1.3491653800010681


def logged_losses(out, split: str) -> list[float]:
    rows = (out / "log.csv").read_text().splitlines()
    header = rows[0].split(",")
    return [float(dict(zip(header, r.split(",")))["loss"]) for r in rows[1:] if f",{split}," in r]


def test_training_matches_the_previous_trainer_and_resumes_its_last_pt(data_roots, tmp_path):
    base = [
        "--config",
        "tiny",
        "--data",
        str(data_roots["train"]),
        "--val-data",
        str(data_roots["val"]),
        "--threads",
        "1",
        "--precision",
        "fp32",
        "--log-every",
        "1",
    ]
    whole = tmp_path / "whole"
    train_cli.main([*base, "--out", str(whole), "--max-steps", "4", "--keep-every", "2"])
    assert logged_losses(whole, "train") == pytest.approx(PREVIOUS_TRAINER_LOSSES, rel=1e-4)
    assert logged_losses(whole, "val") == pytest.approx([PREVIOUS_TRAINER_VAL_LOSS], rel=1e-4)
    assert sorted(p.name for p in whole.glob("step_*.pt")) == ["step_2.pt", "step_4.pt"]
    snapshot, cfg, meta = load_model(whole / "step_4.pt")
    assert cfg.model == TINY.model and meta["step"] == 4 and "train_state" not in read_checkpoint(whole / "step_4.pt")
    last = read_checkpoint(whole / "last.pt")["model"]
    assert all(torch.equal(v, last[k]) for k, v in snapshot.state_dict().items())

    cut = tmp_path / "cut"  # stopped at step 2, its last.pt rewritten in the layout of before the time-aware drop
    train_cli.main([*base, "--out", str(cut), "--max-steps", "2"])
    payload = torch.load(cut / "last.pt", weights_only=True)
    payload["train_state"] = {k: payload["train_state"][k] for k in ("optimizer", "step", "best_val", "wall_s")}
    payload["meta"].pop("precision")
    payload["meta"]["metrics"].pop("val_step")
    torch.save(payload, cut / "last.pt")
    train_cli.main([*base, "--out", str(cut), "--max-steps", "4", "--resume"])
    assert logged_losses(cut, "train") == pytest.approx(PREVIOUS_TRAINER_LOSSES, rel=1e-4)
    assert read_checkpoint(cut / "last.pt")["train_state"]["lr_drop_step"] == 3


def test_the_shipped_checkpoint_loads():
    model, cfg, meta = load_model(shipped_checkpoint("transporter_cpu.pt"))
    assert cfg.name == "cpu" and not model.training and meta["step"] > 0
