"""Real PartNet-Mobility objects end to end: one object per category family loads, validates, renders and runs an
episode; ``--asset-root`` is honoured and recorded by the benchmark, the collector and the perception benchmark; a
missing texture loads the object untextured with a warning naming the file. Skipped without the shared tree; the
tree's files are linked or copied into ``tmp_path``, never into the repository."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import articulated_goal.envs  # noqa: F401  (registers ArticulatedGoal-v0)
import gymnasium as gym
import numpy as np
import pytest
from articulated_goal.envs.asset_tools.validate import MIN_VISIBLE_POINTS, validate_instance
from articulated_goal.envs.assets.loader import assets_digest, read_instance, split_categories
from articulated_goal.envs.categories import TRAIN_CATEGORIES

# tests/test_real_assets.py -> parents[1] = the repo root, [2] = the folder holding it and shared/
REAL_ROOT = Path(__file__).resolve().parents[2] / "shared" / "partnet_mobility"
needs_real = pytest.mark.skipif(not REAL_ROOT.is_dir(), reason=f"no PartNet-Mobility tree at {REAL_ROOT}")

# One object per family: hinged door, drawer, hinged lid, lifted lid (revolute and prismatic, train and test).
FAMILIES = [("Door", "8877"), ("Table", "20453"), ("Laptop", "11405"), ("KitchenPot", "100040")]
TEXTURED = ("Door", "8877")  # its .mtl files name images/texture_0.jpg and texture_1.jpg


def _tree(root: Path, *objects: tuple[str, str]) -> Path:
    """A UMPNet-layout tree of links to the shared objects (nothing copied)."""
    for category, instance in objects:
        (root / category).mkdir(parents=True, exist_ok=True)
        (root / category / instance).symlink_to(REAL_ROOT / category / instance, target_is_directory=True)
    return root


def _split(category: str) -> str:
    return "train" if category in TRAIN_CATEGORIES else "test_unseen"  # a lone instance of a train category


def _run_oracle(env, seed: int = 0) -> dict:
    from articulated_goal.eval.benchmark.registry import build_policy, policy_entry

    policy = build_policy(policy_entry("oracle"), env, None, seed)
    policy.seed(seed)
    obs, info = env.reset(seed=seed)
    policy.reset(obs, info)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        done = terminated or truncated
    return info


@needs_real
@pytest.mark.slow
@pytest.mark.parametrize("category, instance", FAMILIES)
def test_real_object_validates_renders_and_runs_an_episode(tmp_path, category, instance):
    root = _tree(tmp_path, (category, instance))
    report = validate_instance(read_instance(root / category / instance, category))
    assert report.ok, report.problems
    assert report.visible_points >= MIN_VISIBLE_POINTS and report.movable_joints
    env = gym.make(
        "ArticulatedGoal-v0",
        asset_root=str(root),
        split=_split(category),
        privileged=True,
        camera_resolution=(320, 240),
        num_points=2048,
        render_mode="rgb_array",
    )
    try:
        info = _run_oracle(env)
        assert (info["category"], info["instance"]) == (category, instance)
        assert info["success"], info
        assert env.render().std() > 0  # a picture of something, not a blank frame
    finally:
        env.close()


@needs_real
def test_missing_texture_loads_untextured_with_a_warning(tmp_path):
    category, instance = TEXTURED
    folder = tmp_path / category / instance
    shutil.copytree(REAL_ROOT / category / instance, folder)
    (folder / "images" / "texture_0.jpg").unlink()
    with pytest.warns(UserWarning, match=r"texture \.\./images/texture_0\.jpg does not exist; .* untextured") as rec:
        inst = read_instance(folder, category)
    assert any(".mtl" in str(w.message) for w in rec)
    assert inst.untextured and all(m.suffix == ".obj" for m in inst.untextured)
    report = validate_instance(inst)
    assert report.ok, report.problems
    assert report.untextured and "texture_0.jpg" in report.untextured[0]
    with pytest.warns(UserWarning, match="untextured"):
        env = gym.make(
            "ArticulatedGoal-v0",
            asset_root=str(tmp_path),
            split="test_unseen",
            camera_resolution=(160, 120),
            num_points=512,
            render_mode="rgb_array",
        )
    try:
        obs, info = env.reset(seed=0)  # crashed in take_picture before: "cannot make canonical path"
        assert info["instance"] == instance and np.isfinite(obs["pointcloud"]).all()
        assert env.render().shape == (120, 160, 3)
    finally:
        env.close()
    assert (REAL_ROOT / category / instance / "images" / "texture_0.jpg").is_file()  # the shared tree untouched


@needs_real
def test_benchmark_honours_and_records_asset_root(tmp_path):
    from articulated_goal.eval.benchmark.run_benchmark import run_benchmark

    root = _tree(tmp_path / "assets", ("Door", "8877"))
    out = tmp_path / "run"
    rows = run_benchmark(
        "random-action",
        split="all",
        episodes_per_category=1,
        camera_resolution=(160, 120),
        asset_root=str(root),
        out=out,
    )
    assert [r["category"] for r in rows if r["group"] != "mean"] == ["Door"]  # the tree's categories only
    (record,) = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert (record["split"], record["instance"]) == ("test_unseen", "8877")  # no test_seen: the tree has none
    config = json.loads((out / "config.json").read_text())
    assert config["asset_root"] == str(root.resolve()) and config["splits"] == ["test_unseen"]
    assert config["assets"] == assets_digest(root, ["test_unseen"]) is not None
    other = _tree(tmp_path / "other", ("Door", "8877"), ("Box", "100664"))
    with pytest.raises(SystemExit, match="different configuration"):
        run_benchmark(
            "random-action",
            split="all",
            episodes_per_category=1,
            camera_resolution=(160, 120),
            asset_root=str(other),
            out=out,
        )
    with pytest.raises(SystemExit, match="different configuration"):  # nor on the bundled assets
        run_benchmark(
            "random-action",
            split="test_unseen",
            categories=["Door"],
            episodes_per_category=1,
            camera_resolution=(160, 120),
            out=out,
        )


@needs_real
def test_split_categories_of_the_tree():
    assert split_categories(REAL_ROOT, "test_unseen") == (
        "Box",
        "Dishwasher",
        "Safe",
        "Oven",
        "WashingMachine",
        "Table",
        "KitchenPot",
        "Door",
    )
    assert set(split_categories(REAL_ROOT, "train")) <= set(TRAIN_CATEGORIES)
    assert assets_digest(REAL_ROOT, ["test_unseen"]) != assets_digest(REAL_ROOT, ["test_seen"])


@needs_real
def test_perception_refuses_sequences_of_other_assets(tmp_path):
    from articulated_goal.eval.benchmark.run_perception import check_data

    data = tmp_path / "data"
    data.mkdir()
    (data / "config.json").write_text(json.dumps({"split": "test_unseen", "asset_root": None}))
    check_data(data, "test_unseen", None)
    with pytest.raises(SystemExit, match="sequences of the bundled assets .* not of .*partnet_mobility"):
        check_data(data, "test_unseen", str(REAL_ROOT))
    (data / "config.json").write_text(json.dumps({"split": "test_unseen", "asset_root": str(REAL_ROOT)}))
    check_data(data, "test_unseen", str(REAL_ROOT))
    with pytest.raises(SystemExit, match="not of the bundled assets"):
        check_data(data, "test_unseen", None)


@needs_real
@pytest.mark.slow
def test_collect_on_real_train_instances_and_train_on_two_folders(tmp_path):
    from articulated_goal.baselines.collect import collect
    from articulated_goal.baselines.interactions import load_interactions

    root = _tree(tmp_path / "assets", ("Laptop", "10040"))
    out = collect(
        tmp_path / "real", split="train", episodes=2, steps=2, num_points=256, resolution=(96, 72), asset_root=root
    )
    config = json.loads((out / "collect_config.json").read_text())
    assert config["asset_root"] == str(root.resolve()) and config["assets"] == assets_digest(root, ["train"])
    with np.load(out / "ep_000000.npz") as d:
        assert (str(d["category"]), str(d["instance"])) == ("Laptop", "10040")
    shutil.copytree(out, tmp_path / "copy")
    both = load_interactions([out, tmp_path / "copy"])
    assert len(both) == 2 * len(load_interactions(out)) and set(both.episode) == {0, 1, 2, 3}
    other = _tree(tmp_path / "other", ("Laptop", "10040"), ("Laptop", "10269"))
    with pytest.raises(SystemExit, match="different configuration"):
        collect(out, split="train", episodes=2, steps=2, num_points=256, resolution=(96, 72), asset_root=other)


# ------------------------------------------------------------------------------------ make benchmark-real's driver
def test_driver_skips_a_missing_tree(tmp_path, capsys):
    from articulated_goal.eval.benchmark import benchmark_real

    assert benchmark_real.main(["--asset-root", str(tmp_path / "none"), "--out", str(tmp_path / "out")]) == 0
    assert "skipping the real-object benchmarks: no PartNet-Mobility tree at" in capsys.readouterr().out
    assert not (tmp_path / "out").exists()
    with pytest.raises(SystemExit):  # more than 10 episodes per category is refused
        benchmark_real.main(["--asset-root", str(tmp_path), "--episodes-per-category", "11"])


def test_driver_tables(tmp_path):
    from articulated_goal.eval.benchmark import benchmark_real
    from articulated_goal.eval.metrics.summary import wilson_interval

    outcomes = {("test_seen", "Laptop"): [True, False, True], ("test_unseen", "Door"): [True, True, False]}
    lines = []
    for (split, cat), successes in outcomes.items():
        for i, ok in enumerate(successes + [True]):  # a fourth episode outside the request
            lines.append(
                json.dumps(
                    {
                        "key": f"{split}/{cat}/{i}",
                        "split": split,
                        "category": cat,
                        "index": i,
                        "success": ok,
                        "normalized_distance": 0.05 if ok else 0.5,
                    }
                )
            )
    (tmp_path / "oracle").mkdir()
    (tmp_path / "oracle" / "episodes.jsonl").write_text("\n".join(lines) + "\n")
    table = "\n".join(benchmark_real.manipulation_table(tmp_path, ["oracle", "keypoint"], per_category=3))
    lo, hi = wilson_interval(2, 3)
    assert f"| oracle | 2/3 | 0.67 [{lo:.2f}, {hi:.2f}] | 2/3 | 0.67 [{lo:.2f}, {hi:.2f}] |" in table
    assert "| policy | Laptop | Mean train | Door | Mean test |" in table and "keypoint" not in table
    assert "| oracle | 0.20 | " in table  # normalized distance: (0.05 + 0.5 + 0.05) / 3
