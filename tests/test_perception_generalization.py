"""Perception generalization (docs/results.md, "Generalization to unseen categories"): the leave-categories-out
split, the augmentations' exact correspondences, the benchmark-like triplets, the trainer's recipe and the varied
instances."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from articulated_goal.envs.asset_tools.variety import VARIETY_FIRST_ID, varied_spec, write_varied
from articulated_goal.envs.cameras import CAMERA_EYES
from articulated_goal.envs.categories import HOLDOUT_CATEGORIES, TEST_CATEGORIES, TRAIN_CATEGORIES
from articulated_goal.envs.episodes import GOAL_LOW_FRACTION, START_DISTANCE_FRACTION
from articulated_goal.eval.benchmark.run_perception import split_selection
from articulated_goal.transporter import train as train_cli
from articulated_goal.transporter.augment import (
    Augmentation,
    anisotropic_scale,
    augment_frames,
    depth_noise,
    drop_view,
    patch_dropout,
    rotation,
    sparse_indices,
)
from articulated_goal.transporter.checkpoint import read_checkpoint
from articulated_goal.transporter.config import get_preset
from articulated_goal.transporter.dataset import benchmark_triplets, make_sample, ordered_triplets, sequence_triplets
from articulated_goal.transporter.sequences import save_sequence, sequence_path

from tests.test_transporter import door_sequence

TINY = get_preset("tiny")


# ------------------------------------------------------------------------------------------------ holdout split
def test_holdout_categories_are_train_categories_disjoint_from_training_and_test():
    held = set(HOLDOUT_CATEGORIES)
    assert 2 <= len(held) <= 3 and held < set(TRAIN_CATEGORIES) and not held & set(TEST_CATEGORIES)
    data_split, categories = split_selection(None, "holdout", None)
    assert data_split == "val" and categories == list(HOLDOUT_CATEGORIES)  # in a fixed order, every call
    assert split_selection(None, "holdout", None) == (data_split, categories)
    with pytest.raises(SystemExit, match="unknown category"):
        split_selection(None, "holdout", ["Laptop"])  # a trained-on category is not a held-out one
    with pytest.raises(SystemExit, match="unknown category"):
        split_selection(None, "holdout", ["Oven"])


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    """Synthetic door sequences filed under one held-out and one kept category, for train, val and holdout."""
    out = {}
    for split, seed in (("train", 0), ("val", 1)):
        root = tmp_path_factory.mktemp(split)
        rng = np.random.default_rng(seed)
        for category in (HOLDOUT_CATEGORIES[0], "Laptop"):
            for k in range(2):
                save_sequence(sequence_path(root, category, str(seed), k), door_sequence(rng, points=256))
        (root / "config.json").write_text(json.dumps({"split": split, "asset_root": None}))
        out[split] = root
    return out


def test_trainer_leaves_the_holdout_categories_out_and_reports_their_loss(roots, tmp_path):
    torch.set_num_threads(1)
    out = tmp_path / "run"
    base = [
        "--config",
        "tiny",
        "--data",
        str(roots["train"]),
        "--val-data",
        str(roots["val"]),
        "--holdout-data",
        str(roots["val"]),
        "--out",
        str(out),
        "--threads",
        "1",
        "--triplets",
        "both",
        "--tilt",
        "20",
        "--scale",
        "0.1",
        "--dropout",
        "0.5",
        "--depth-noise",
        "0.003",
        "--sparse",
        "0.7",
    ]
    train_cli.main([*base, "--max-steps", "2", "--lr", "0.002"])
    payload = read_checkpoint(out / "last.pt")
    meta = payload["meta"]
    assert payload["config"].train.lr == 0.002
    mix = meta["data_mix"]
    assert mix["train"][0]["sequences_per_category"] == {"Laptop": 2}
    assert mix["val"][0]["sequences_per_category"] == {"Laptop": 2}
    assert mix["holdout"][0]["sequences_per_category"] == {HOLDOUT_CATEGORIES[0]: 2}
    assert meta["recipe"]["triplets"] == "both" and meta["recipe"]["augmentation"]["tilt"] == pytest.approx(
        math.radians(20)
    )
    assert meta["metrics"]["holdout"]["loss"] > 0 and meta["cumulative_step"] == 2
    assert sum(",holdout," in r for r in (out / "log.csv").read_text().splitlines()) == 1
    with pytest.raises(SystemExit, match="--resume: the run was trained with"):
        train_cli.main([*base[:-2], "--max-steps", "3", "--resume"])  # another augmentation than the run's
    with pytest.raises(SystemExit, match="learning rate 0.002; it cannot change"):
        train_cli.main([*base, "--max-steps", "3", "--resume", "--lr", "0.01"])
    train_cli.main([*base, "--max-steps", "3", "--resume"])
    assert read_checkpoint(out / "last.pt")["meta"]["cumulative_step"] == 3
    chained = tmp_path / "chained"
    train_cli.main([*base[:8], "--out", str(chained), "--max-steps", "2", "--init-from", str(out / "last.pt")])
    assert read_checkpoint(chained / "last.pt")["meta"]["cumulative_step"] == 5


# ------------------------------------------------------------------------------------------------ augmentations
def test_rotation_is_proper_and_tilts_at_most_the_bound():
    rng = np.random.default_rng(0)
    for _ in range(20):
        r = rotation(rng, math.pi, math.radians(30))
        assert np.allclose(r @ r.T, np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)
        assert math.degrees(math.acos(np.clip((r @ [0, 0, 1])[2], -1, 1))) <= 30 + 1e-9
    assert np.allclose((rotation(np.random.default_rng(1), math.pi, 0.0) @ [0, 0, 1]), [0, 0, 1])


def test_a_known_point_maps_to_its_image_under_the_linear_augmentations():
    rng = np.random.default_rng(2)
    s = anisotropic_scale(rng, 0.3)
    assert np.all(np.abs(np.diag(s) - 1) <= 0.3) and np.count_nonzero(s - np.diag(np.diag(s))) == 0
    frames = [np.random.default_rng(k).uniform(-0.5, 0.5, (300, 3)) for k in range(3)]
    aug = Augmentation(tilt=0.5, scale=0.3)
    clouds, kept, linear = augment_frames(frames, aug, math.pi, np.random.default_rng(3))
    for frame, cloud, idx in zip(frames, clouds, kept):
        assert np.array_equal(idx, np.arange(len(frame)))  # nothing dropped: point i is still row i
        assert np.allclose(cloud, frame @ linear.T)
    p = np.array([[0.1, -0.2, 0.3]])  # the same map moves every frame's point p to A·p
    assert np.allclose(augment_frames([p] * 3, aug, math.pi, np.random.default_rng(3))[0][0], p @ linear.T)


def test_depth_noise_moves_points_along_their_nearest_camera_ray():
    rng = np.random.default_rng(4)
    points = rng.uniform(-0.4, 0.4, (200, 3)) + [0, 0, 0.5]
    moved = depth_noise(points, 0.01, np.random.default_rng(5))
    eyes = np.asarray(CAMERA_EYES)
    nearest = np.linalg.norm(points[:, None] - eyes[None], axis=2).argmin(1)
    ray = points - eyes[nearest]
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    shift = moved - points
    assert np.allclose(np.cross(shift, ray), 0, atol=1e-12) and np.abs(shift).max() > 0


def test_dropouts_and_sparsity_keep_the_kept_points_exact():
    rng = np.random.default_rng(6)
    points = rng.uniform(-0.5, 0.5, (1000, 3))
    kept = patch_dropout(points, 0.2, np.random.default_rng(7))
    assert len(kept) == 800 and len(np.unique(kept)) == 800
    gone = np.setdiff1d(np.arange(1000), kept)
    centre_dist = lambda idx, c: np.linalg.norm(points[idx] - c, axis=1)  # noqa: E731
    c = points[np.random.default_rng(7).integers(1000)]
    assert centre_dist(gone, c).max() <= centre_dist(kept, c).min()  # a ball was removed
    view = drop_view(points + [0, 0, 1], 0)
    eyes = np.asarray(CAMERA_EYES)
    nearest = np.linalg.norm((points + [0, 0, 1])[:, None] - eyes[None], axis=2).argmin(1)
    assert np.array_equal(view, np.flatnonzero(nearest != 0))
    sub = sparse_indices(1000, 0.5, np.random.default_rng(8))
    assert 500 <= len(sub) <= 1000 and np.all(np.diff(sub) > 0)
    frames = [points, points + 0.01, points + 0.02]
    aug = Augmentation(dropout=1.0, view_dropout=1.0, sparse=0.6)
    clouds, kept, linear = augment_frames(frames, aug, 0.3, np.random.default_rng(9))
    for frame, cloud, idx in zip(frames, clouds, kept):
        assert len(idx) < len(frame) and np.allclose(cloud, frame[idx] @ linear.T)
    with pytest.raises(ValueError, match="sparse"):
        Augmentation(sparse=0.0)


def test_occupancy_targets_follow_the_augmented_inputs():
    """Without jitter and with every point resampled, each on-surface query is one of frame 2's input points: the
    targets and the inputs share the sample's map and normalization."""
    seq = door_sequence(np.random.default_rng(10), points=128)
    data = TINY.data.__class__(num_points=128, on_queries=64, off_queries=8, jitter_sigma=0.0, jitter_clip=0.0)
    sample = make_sample(
        seq["points"],
        ordered_triplets(seq["fractions"], data.gap_range),
        data,
        np.random.default_rng(11),
        Augmentation(tilt=0.6, scale=0.25),
    )
    pc2, on = sample["pc2"].numpy(), sample["queries"][:64].numpy()
    dist = np.linalg.norm(on[:, None] - pc2[None], axis=2).min(1)
    assert dist.max() < 1e-5
    plain = make_sample(
        seq["points"], ordered_triplets(seq["fractions"], data.gap_range), data, np.random.default_rng(11)
    )
    assert not np.allclose(plain["pc2"].numpy(), pc2)


# ------------------------------------------------------------------------------------------------ triplets
def test_benchmark_triplets_span_a_goal_and_a_start():
    fractions = np.linspace(0.1, 1.0, 11).astype(np.float32)
    trips = benchmark_triplets(fractions)
    assert len(trips)
    lo, hi = START_DISTANCE_FRACTION
    for a, b, c in trips:
        assert a < b < c
        assert min(abs(fractions[a] - GOAL_LOW_FRACTION), abs(fractions[c] - 1.0)) < 1e-4
        assert lo - 1e-4 <= fractions[c] - fractions[a] <= hi + 1e-4
    gap = ordered_triplets(fractions, TINY.data.gap_range)
    both = sequence_triplets(fractions, TINY.data, "both")
    assert len(both) == len(np.unique(np.concatenate([gap, trips]), axis=0))
    assert np.array_equal(sequence_triplets(fractions, TINY.data, "gap"), gap)
    with pytest.raises(ValueError, match="unknown triplet rule"):
        sequence_triplets(fractions, TINY.data, "random")


# ------------------------------------------------------------------------------------------------ variety
def test_varied_instances_are_deterministic_new_and_train_only():
    a, b = varied_spec("StorageFurniture", 3), varied_spec("StorageFurniture", 3)
    verts = lambda spec: np.concatenate([p.mesh.vertices for l in spec.links.values() for p in l.primitives])  # noqa
    assert np.array_equal(verts(a), verts(b))
    assert not np.array_equal(verts(a), verts(varied_spec("StorageFurniture", 4)))
    with pytest.raises(ValueError, match="train categories only"):
        varied_spec("Oven", 0)
    assert VARIETY_FIRST_ID > 100


@pytest.mark.slow
@pytest.mark.parametrize("category", TRAIN_CATEGORIES)
def test_varied_instances_validate(category, tmp_path):
    from articulated_goal.envs.asset_tools.validate import validate_instance
    from articulated_goal.envs.assets.loader import read_instance

    for k in range(2):
        report = validate_instance(read_instance(write_varied(category, k, tmp_path), category))
        assert report.ok, report.problems
