"""Perception data, metrics and keypoint detectors: a tiny sequence set rendered end to end, hand-made poses for the
metrics, and each detector on one pair."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from articulated_goal.baselines.detectors import make_detector
from articulated_goal.common.geometry import kabsch, to_matrix
from articulated_goal.eval.benchmark import run_perception
from articulated_goal.eval.metrics.perception import (
    EMPTY_PENALTY,
    ackd,
    add,
    apply,
    keypoint_errors,
    pair_metrics,
    relative_motion,
    repeatability,
)
from articulated_goal.eval.metrics.perception_pairs import MIN_FRAME_GAP, evaluation_pairs
from articulated_goal.transporter import make_dataset
from articulated_goal.transporter.sequences import list_sequences, load_sequence, save_sequence
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

CATEGORIES = ["Laptop", "Refrigerator"]
# One sequence per instance and shard 0/6 of 2 categories x 6 test_seen instances: instance 26 of each category.
TINY = [
    "--split",
    "test_seen",
    "--categories",
    ",".join(CATEGORIES),
    "--sequences-per-instance",
    "1",
    "--frames",
    "3",
    "--points",
    "2048",
    "--camera-resolution",
    "160x120",
]


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("perception")
    make_dataset.main([*TINY, "--shard", "0/6", "--out", str(root)])
    return root


def _pair(seq: dict, a: int, b: int):
    part_a = seq["link_index"][a] == seq["moving_link"]
    part_b = seq["link_index"][b] == seq["moving_link"]
    T = relative_motion(seq["moving_link_pose"][a], seq["moving_link_pose"][b])
    return seq["points"][a], seq["points"][b], part_a, part_b, T


# ------------------------------------------------------------------------------------------------ data
def test_tiny_dataset_format(tiny_root):
    paths = list_sequences(tiny_root)
    assert [p.relative_to(tiny_root).as_posix() for p in paths] == ["Laptop/26_0.npz", "Refrigerator/26_0.npz"]
    assert list_sequences(tiny_root, ["Laptop"]) == paths[:1]
    with np.load(paths[0]) as raw:
        assert raw["points"].dtype == np.float16 and raw["link_index"].dtype == np.int16
        assert raw["qpos"].dtype == raw["moving_link_pose"].dtype == raw["fractions"].dtype == np.float32
    for path in paths:
        seq = load_sequence(path)
        assert seq["points"].shape == (3, 2048, 3) and seq["points"].dtype == np.float32
        assert seq["link_index"].shape == (3, 2048)
        assert seq["moving_link_pose"].shape == (3, 4, 4)
        assert seq["category"] == path.parent.name and seq["instance"] == "26"
        assert seq["joint_type"] in ("revolute", "prismatic") and abs(seq["yaw"]) <= np.deg2rad(45)
        np.testing.assert_allclose(seq["fractions"], [0.1, 0.55, 1.0], atol=1e-6)
        q = seq["qpos"][:, seq["joint_index"]]
        assert np.all(np.diff(q) > 0)  # the swept joint moves monotonically up its range
        others = np.delete(seq["qpos"], seq["joint_index"], axis=1)
        np.testing.assert_allclose(others, others[:1].repeat(3, 0), atol=1e-4)  # the other joints stay put
        assert set(np.unique(seq["link_index"])) <= {-1, *range(64)}
        assert (seq["link_index"] == seq["moving_link"]).any(axis=1).all()
    assert not list(tiny_root.rglob(".*tmp*"))  # atomic writes leave no temporary file


def test_ground_truth_pose_matches_clouds(tiny_root):
    """Moving the part's source points by the GT motion lands them on the target cloud (to the sampling spacing)."""
    for path in list_sequences(tiny_root):
        seq = load_sequence(path)
        pc_a, pc_b, part_a, part_b, T = _pair(seq, 0, 2)
        target = np.unique(pc_b[part_b], axis=0)  # clouds smaller than --points are sampled with replacement
        tgt = cKDTree(target)
        spacing = np.median(tgt.query(target, k=2)[0][:, 1])  # median neighbour distance of the target
        moved = np.median(tgt.query(apply(T, pc_a[part_a]))[0])
        unmoved = np.median(tgt.query(pc_a[part_a])[0])
        assert moved < spacing + 0.004, (path, moved, spacing)
        assert unmoved > 5 * moved, (path, unmoved, moved)


def test_rerun_skips_and_shards_partition(tiny_root, tmp_path, capsys):
    before = {p: p.stat().st_mtime_ns for p in list_sequences(tiny_root)}
    make_dataset.main([*TINY, "--shard", "0/6", "--out", str(tiny_root)])
    assert "2 already done, 0 to generate" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in list_sequences(tiny_root)} == before
    tasks = make_dataset.make_tasks("test_seen", CATEGORIES, 2)
    shards = [tasks[i::3] for i in range(3)]
    assert sorted((t.instance.category, t.instance.instance, t.k) for s in shards for t in s) == sorted(
        (t.instance.category, t.instance.instance, t.k) for t in tasks
    )
    # A task gives the same file whatever shard renders it: here Laptop 26 alone (shard 0/12).
    make_dataset.main([*TINY, "--shard", "0/12", "--out", str(tmp_path)])
    again, first = load_sequence(tmp_path / "Laptop" / "26_0.npz"), load_sequence(tiny_root / "Laptop" / "26_0.npz")
    for key in ("points", "link_index", "qpos", "moving_link_pose"):
        np.testing.assert_array_equal(again[key], first[key])
    with pytest.raises(SystemExit, match="different configuration"):
        make_dataset.main([*TINY[:-2], "--camera-resolution", "320x240", "--out", str(tmp_path)])


def test_load_sequence_rejects_bad_files(tiny_root, tmp_path):
    good = load_sequence(tiny_root / "Laptop" / "26_0.npz")
    (tmp_path / "Laptop").mkdir()
    truncated = tmp_path / "Laptop" / "1_0.npz"
    truncated.write_bytes((tiny_root / "Laptop" / "26_0.npz").read_bytes()[:500])
    with pytest.raises(ValueError, match="1_0.npz"):
        load_sequence(truncated)
    garbage = tmp_path / "Laptop" / "4_0.npz"
    garbage.write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="4_0.npz: unreadable"):
        load_sequence(garbage)
    with pytest.raises(FileNotFoundError, match="5_0.npz"):
        load_sequence(tmp_path / "Laptop" / "5_0.npz")
    missing = tmp_path / "Laptop" / "2_0.npz"
    np.savez(missing, points=good["points"])
    with pytest.raises(ValueError, match="2_0.npz.*missing keys"):
        load_sequence(missing)
    saved = tmp_path / "Laptop" / "3_0.npz"
    save_sequence(saved, good)
    assert load_sequence(saved)["instance"] == "26"


# ------------------------------------------------------------------------------------------------ metrics
KP = np.array([[0.5, 0.0, 0.2], [0.8, 0.1, 0.6], [0.3, -0.2, 1.0], [0.6, 0.3, 0.4], [0.2, 0.2, 0.1], [0.9, -0.1, 0.8]])
PART = np.random.default_rng(0).uniform([0.1, -0.3, 0.0], [1.0, 0.3, 1.2], size=(200, 3))


def _hinge(angle: float, pivot=(0.1, -0.3, 0.0)) -> np.ndarray:
    """Rotation by ``angle`` about the vertical axis through ``pivot`` (a door hinge)."""
    R = Rotation.from_rotvec([0.0, 0.0, angle]).as_matrix()
    return to_matrix(R, np.asarray(pivot) - R @ np.asarray(pivot))


def test_identity_motion():
    T = np.eye(4)
    assert ackd(KP, KP, T) == 0.0 and repeatability(KP, KP, T) == 1.0 and add(KP, KP, T, PART) < 1e-12


def test_pure_rotation_about_hinge():
    T = _hinge(0.6)
    m = pair_metrics(KP, apply(T, KP), T, PART)
    assert m["ackd"] < 1e-12 and m["rr@0.1"] == 1.0 and m["add"] < 1e-9
    # Keypoints that stay put (on the static base): error = chord 2·r·sin(θ/2), r = distance to the hinge axis.
    r = np.linalg.norm(KP[:, :2] - [0.1, -0.3], axis=1)
    np.testing.assert_allclose(keypoint_errors(KP, KP, T), 2 * r * np.sin(0.3), atol=1e-12)
    assert ackd(KP, KP, T) == pytest.approx(np.mean(2 * r * np.sin(0.3)))


def test_pure_translation():
    T = to_matrix(np.eye(3), [0.0, 0.07, 0.0])  # a drawer pulled 7 cm
    assert ackd(KP, KP, T) == pytest.approx(0.07)
    assert repeatability(KP, KP, T, 0.1) == 1.0 and repeatability(KP, KP, T, 0.05) == 0.0
    assert add(KP, KP, T, PART) == pytest.approx(0.07)  # T̂ = identity, every part point is off by 7 cm
    assert add(KP, apply(T, KP), T, PART) < 1e-12


def test_kabsch_recovers_rigid_motion_and_never_reflects():
    rng = np.random.default_rng(1)
    R = Rotation.random(random_state=2).as_matrix()
    t = rng.normal(size=3)
    R_hat, t_hat = kabsch(KP, KP @ R.T + t)
    np.testing.assert_allclose(R_hat, R, atol=1e-10)
    np.testing.assert_allclose(t_hat, t, atol=1e-10)
    mirrored = KP * [1, 1, -1]
    R_m, _ = kabsch(KP, mirrored)
    assert np.linalg.det(R_m) == pytest.approx(1.0)


@pytest.mark.parametrize(
    "kp", [KP[:1], np.repeat(KP[:1], 6, axis=0), KP[:1] + np.outer(np.arange(6), [1, 2, 0]), KP[:2], np.zeros((6, 3))]
)
def test_kabsch_degenerate_sets(kp):
    """One point, repeated points, collinear points, two points: a proper rotation, no NaN, exact on the points."""
    T = _hinge(0.4)
    R, t = kabsch(kp, apply(T, kp))
    assert np.all(np.isfinite(R)) and np.all(np.isfinite(t))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(kp @ R.T + t, apply(T, kp), atol=1e-9)
    assert np.isfinite(add(kp, apply(T, kp), T, PART))
    R_same, t_same = kabsch(kp, kp)  # near-identical source and target
    np.testing.assert_allclose(kp @ R_same.T + t_same, kp, atol=1e-9)


def test_empty_keypoints_and_bad_input():
    none = np.zeros((0, 3))
    m = pair_metrics(none, none, np.eye(4), PART)
    assert m == {"ackd": EMPTY_PENALTY, "rr@0.1": 0.0, "rr@0.05": 0.0, "add": EMPTY_PENALTY, "n_keypoints": 0}
    with pytest.raises(ValueError, match="NaN"):
        kabsch(KP, KP * np.nan)
    with pytest.raises(ValueError, match="same shape"):
        keypoint_errors(KP, KP[:3], np.eye(4))


# ------------------------------------------------------------------------------------------------ pairs, detectors
def test_evaluation_pairs_are_fixed(tiny_root):
    pairs = evaluation_pairs(tiny_root, CATEGORIES, per_category=5)
    assert pairs == evaluation_pairs(tiny_root, CATEGORIES, per_category=5)
    assert {p.category for p in pairs} == set(CATEGORIES)
    assert all(abs(p.source - p.target) >= MIN_FRAME_GAP for p in pairs)
    assert len(pairs) == 4  # 3 frames: only (0, 2) and (2, 0) per sequence


@pytest.mark.parametrize("name", ["random", "iss"])
@pytest.mark.parametrize("use_mask", [False, True])
def test_descriptor_detectors(tiny_root, name, use_mask):
    pytest.importorskip("open3d", exc_type=ImportError)
    seq = load_sequence(tiny_root / "Refrigerator" / "26_0.npz")
    pc_a, pc_b, part_a, part_b, _ = _pair(seq, 0, 2)
    det = make_detector(name, num_keypoints=6, seed=3)
    kp_a, kp_b = det.detect(pc_a, pc_b, part_a if use_mask else None, part_b if use_mask else None)
    assert kp_a.shape == kp_b.shape and kp_a.shape[1] == 3 and 0 < len(kp_a) <= 6
    if name == "random":
        assert len(kp_a) == 6
    on_a = cKDTree(pc_a[part_a] if use_mask else pc_a).query(kp_a)[0]
    on_b = cKDTree(pc_b[part_b] if use_mask else pc_b).query(kp_b)[0]
    assert on_a.max() < 1e-6 and on_b.max() < 1e-6  # keypoints are points of the (masked) clouds


def test_oracle_detector_scores_perfectly(tiny_root):
    seq = load_sequence(tiny_root / "Laptop" / "26_0.npz")
    pc_a, pc_b, part_a, _, T = _pair(seq, 2, 0)
    det = make_detector("oracle")
    with pytest.raises(RuntimeError, match="set_pair"):
        det.detect(pc_a, pc_b)
    det.set_pair(T, part_a)
    kp_a, kp_b = det.detect(pc_a, pc_b)
    m = pair_metrics(kp_a, kp_b, T, pc_a[part_a])
    assert m["n_keypoints"] == 6 and m["ackd"] < 1e-6 and m["add"] < 1e-5 and m["rr@0.05"] == 1.0


def test_detector_registry_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        make_detector("transporter", checkpoint=str(tmp_path / "missing.pt"))
    with pytest.raises(ValueError, match="valid detectors"):
        make_detector("sift")
    with pytest.raises(ValueError, match="takes none"):
        make_detector("iss", yaw_views=(0.0, 45.0))


def test_run_perception_end_to_end_and_resume(tiny_root, tmp_path, capsys):
    out = tmp_path / "oracle"
    argv = [
        "--detector",
        "oracle",
        "--split",
        "test_seen",
        "--categories",
        ",".join(CATEGORIES),
        "--pairs-per-category",
        "2",
        "--data",
        str(tiny_root),
        "--out",
        str(out),
    ]
    run_perception.main(argv)
    records = [json.loads(line) for line in (out / "pairs.jsonl").read_text().splitlines()]
    assert len(records) == 4 and all(r["ackd"] < 1e-6 for r in records)
    assert (out / "summary.csv").read_text().splitlines()[0].startswith("category,pairs,ackd,rr@0.1,rr@0.05,add")
    assert "| **Mean** | 4 | 0.000 | 1.000 | 1.000 | 0.000 | 0 |" in (out / "summary.md").read_text()
    assert (out / "keypoints.png").stat().st_size > 0
    run_perception.main(argv)
    assert "4 already done, 0 to run" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="different configuration"):
        run_perception.main([*argv, "--seed", "1"])
    with pytest.raises(SystemExit, match="does not exist"):
        run_perception.main(
            [
                "--detector",
                "transporter",
                "--checkpoint",
                str(tmp_path / "missing.pt"),
                "--split",
                "test_seen",
                "--data",
                str(tiny_root),
                "--out",
                str(tmp_path / "t"),
            ]
        )
    with pytest.raises(SystemExit, match="--yaw-views applies to --detector transporter"):
        run_perception.main([*argv, "--yaw-views=0,45"])
    for bad in ["0,nan", "", "0,x"]:
        with pytest.raises(SystemExit):  # argparse's usage error, naming --yaw-views
            run_perception.main([*argv, f"--yaw-views={bad}"])
    assert "--yaw-views" in capsys.readouterr().err


def test_run_perception_pins_the_transporter_views(tiny_root, tmp_path, capsys):
    out = tmp_path / "transporter"
    argv = [
        "--detector",
        "transporter",
        "--split",
        "test_seen",
        "--categories",
        CATEGORIES[0],
        "--pairs-per-category",
        "1",
        "--data",
        str(tiny_root),
        "--out",
        str(out),
    ]
    run_perception.main([*argv, "--yaw-views=-45,0,45"])
    assert json.loads((out / "config.json").read_text())["yaw_views"] == [-45.0, 0.0, 45.0]
    with pytest.raises(SystemExit, match="different configuration"):
        run_perception.main(argv)  # the default, one view: not the results in the folder


def test_run_perception_refuses_sequences_of_another_split(tiny_root, tmp_path):
    train = tmp_path / "train"
    shutil.copytree(tiny_root, train)
    config = json.loads((train / "config.json").read_text())
    (train / "config.json").write_text(json.dumps({**config, "split": "train"}))
    argv = [
        "--detector",
        "random",
        "--split",
        "test_seen",
        "--categories",
        ",".join(CATEGORIES),
        "--data",
        str(train),
        "--out",
        str(tmp_path / "out"),
    ]
    with pytest.raises(SystemExit, match="holds train sequences .* not test_seen"):
        run_perception.main(argv)
    (train / "config.json").unlink()
    with pytest.raises(SystemExit, match="no config.json naming the split"):
        run_perception.main(argv)
    with pytest.raises(SystemExit, match=r"unknown category \['laptop'\].*did you mean 'Laptop'"):
        run_perception.main([*argv[:5], "laptop", *argv[6:]])
    assert not (tmp_path / "out").exists()


def test_make_dataset_regenerates_a_truncated_file_on_rerun(tiny_root, tmp_path, capsys):
    root = tmp_path / "data"
    shutil.copytree(tiny_root, root)
    truncated = root / "Laptop" / "26_0.npz"
    truncated.write_bytes(truncated.read_bytes()[:1000])
    make_dataset.main([*TINY, "--shard", "0/6", "--out", str(root)])
    captured = capsys.readouterr()
    assert "1 already done, 1 to generate" in captured.out and "regenerating" in captured.err
    again, first = load_sequence(truncated), load_sequence(tiny_root / "Laptop" / "26_0.npz")
    np.testing.assert_array_equal(again["points"], first["points"])


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> str:
    """The README's smoke run: a tiny-preset Transporter (4 keypoints) trained two steps on clouds rendered at
    160x120 (one Laptop instance each of train and val); the path of its best.pt."""
    from articulated_goal.transporter import train as train_cli

    tmp_path = tmp_path_factory.mktemp("checkpoint")
    data = {}
    for split, shard in (("train", "0/24"), ("val", "0/2")):  # one Laptop instance each
        data[split] = tmp_path / split
        make_dataset.main(
            [
                "--split",
                split,
                "--categories",
                "Laptop",
                "--sequences-per-instance",
                "1",
                "--frames",
                "3",
                "--points",
                "512",
                "--resolution",
                "160x120",
                "--shard",
                shard,
                "--out",
                str(data[split]),
            ]
        )
    train_cli.main(
        [
            "--preset",
            "tiny",
            "--data",
            str(data["train"]),
            "--val-data",
            str(data["val"]),
            "--out",
            str(tmp_path / "run"),
            "--steps",
            "2",
            "--threads",
            "1",
        ]
    )
    return str(tmp_path / "run" / "best.pt")


def test_a_checkpoint_tells_its_keypoints_resolution_and_preset(tiny_checkpoint):
    from articulated_goal.transporter import TransporterDetector

    settings = TransporterDetector.from_checkpoint(tiny_checkpoint).settings
    assert (settings.preset, settings.num_keypoints, settings.resolution) == ("tiny", 4, (160, 120))
    shipped = TransporterDetector.from_checkpoint().settings
    assert (shipped.preset, shipped.num_keypoints, shipped.resolution) == ("cpu", 6, (640, 480))


def test_the_scoring_tools_take_the_checkpoints_keypoints_and_refuse_a_count_that_contradicts_them(
    tiny_checkpoint, tiny_root, tmp_path, capsys
):
    """Scored with no --num-keypoints; a count that contradicts the checkpoint is refused by name, in both tools
    that score detections."""
    from articulated_goal.eval.benchmark import run_articulation

    out = tmp_path / "scored"
    argv = [
        "--detector",
        "transporter",
        "--checkpoint",
        tiny_checkpoint,
        "--split",
        "test_seen",
        "--categories",
        "Laptop",
        "--pairs-per-category",
        "1",
        "--data",
        str(tiny_root),
        "--out",
        str(out),
    ]
    run_perception.main(argv)
    assert (
        f"checkpoint {tiny_checkpoint}: preset tiny, 4 keypoints, trained on clouds rendered at 160x120"
        in capsys.readouterr().out
    )
    assert json.loads((out / "config.json").read_text())["num_keypoints"] == 4
    assert len(json.loads((out / "pairs.jsonl").read_text().splitlines()[0])["kp_source"]) == 4
    refused = f"--num-keypoints 6 contradicts the checkpoint {tiny_checkpoint}: preset tiny, 4 keypoints"
    with pytest.raises(SystemExit, match=refused):
        run_perception.main([*argv, "--num-keypoints", "6", "--out", str(tmp_path / "other")])
    with pytest.raises(SystemExit, match=refused):
        run_articulation.main([*argv[:-1], str(tmp_path / "joints"), "--num-keypoints", "6"])
    assert not (tmp_path / "other").exists() and not (tmp_path / "joints").exists()


def test_the_benchmark_notes_a_resolution_other_than_the_checkpoints(tiny_checkpoint, tmp_path, capsys):
    from articulated_goal.eval.benchmark.run_benchmark import run_benchmark

    rows = run_benchmark(
        "keypoint",
        split="test_unseen",
        categories=["Door"],
        episodes_per_category=1,
        camera_resolution=(80, 60),
        checkpoint=tiny_checkpoint,
        out=tmp_path / "benchmark",
    )
    assert rows[0]["category"] == "Door"
    assert (
        f"note: {tiny_checkpoint}: preset tiny, 4 keypoints, trained on clouds rendered at 160x120; this run renders "
        f"at 80x60"
    ) in capsys.readouterr().out


def test_a_dataset_of_the_mesh_source_pins_it(tiny_root, tmp_path):
    mesh = tmp_path / "mesh"
    make_dataset.main([*TINY, "--shard", "0/12", "--point-source", "mesh", "--out", str(mesh)])
    assert json.loads((mesh / "config.json").read_text())["point_source"] == "mesh"
    seq, rendered = load_sequence(mesh / "Laptop" / "26_0.npz"), load_sequence(tiny_root / "Laptop" / "26_0.npz")
    assert seq["points"].shape == rendered["points"].shape and seq["joint_index"] == rendered["joint_index"]
    assert not np.array_equal(seq["points"], rendered["points"])  # other clouds of the same states
    np.testing.assert_array_equal(seq["qpos"], rendered["qpos"])
    distance = cKDTree(rendered["points"][0]).query(seq["points"][0])[0]
    assert np.median(distance) < 0.02  # near the rendered surface (160x120 renders: a coarse reference)
    with pytest.raises(SystemExit, match="different configuration"):
        make_dataset.main([*TINY, "--shard", "0/12", "--out", str(mesh)])  # the rendered source into its folder
