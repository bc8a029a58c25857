"""UMPNet's official test episodes: the safe reader, the converter, the shipped records, PyBullet's joint order and
the coverage of a tree (envs/umpnet_episodes.py). tests/umpnet_pickles holds two of UMPNet's pickles
(real-stanford/umpnet at the commit of ``UMPNET_SOURCE``; MIT licence, tests/umpnet_pickles/UMPNET_LICENSE)."""

from __future__ import annotations

import json
import os
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
from articulated_goal.envs import umpnet_episodes as U

DATA = Path(__file__).parent / "umpnet_pickles"
SHARED = Path(__file__).resolve().parents[2] / "shared" / "partnet_mobility"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason="needs ../shared/partnet_mobility")


def test_a_real_pickle_reads_into_the_shipped_record():
    state = U.read_scene_state(DATA / "umpnet_Box_0.pkl")
    assert state["category_name"] == "Box" and str(state["instance_id"]) == "102456"
    record = U.episode_record(state, 0, "Box/0")
    shipped = [r for r in U.shipped_episodes() if (r["category"], r["index"]) == ("Box", 0)]
    assert shipped == [record]
    # goal = init_val, start = cur_val of the selected joint (UMPNet's reset(scene_state=...))
    joint = state["joint_states"][int(state["selected_joint"])]
    assert (record["goal"], record["start"]) == (joint["init_val"], joint["cur_val"])


class _Payload:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_crafted_pickle_is_refused_by_name_and_runs_nothing(tmp_path):
    marker = tmp_path / "ran"
    evil = tmp_path / "manipulation" / "Box" / "test" / "0.pkl"
    evil.parent.mkdir(parents=True)
    evil.write_bytes(pickle.dumps({"category_name": "Box", "joint_states": _Payload(marker)}))
    with pytest.raises(ValueError, match=r"0\.pkl: refuses the global (posix|os|nt)\.system"):
        U.read_scene_state(evil)
    with pytest.raises(SystemExit, match=r"^error: .*refuses the global") as exc:
        U.main([str(tmp_path), "--out", str(tmp_path / "out.jsonl")])
    assert "\n" not in str(exc.value)
    assert not marker.exists() and not (tmp_path / "out.jsonl").exists()


def test_files_that_are_not_episodes_are_refused_by_name(tmp_path):
    garbled = tmp_path / "1.pkl"
    garbled.write_bytes((DATA / "umpnet_Box_0.pkl").read_bytes()[:100])
    with pytest.raises(ValueError, match=r"1\.pkl: not an UMPNet pickle"):
        U.read_scene_state(garbled)
    other = tmp_path / "2.pkl"
    other.write_bytes(pickle.dumps({"category_name": "Box"}))
    with pytest.raises(ValueError, match=r"2\.pkl: not an UMPNet episode \(missing"):
        U.read_scene_state(other)
    large = tmp_path / "3.pkl"
    large.write_bytes(b"\0" * (U.MAX_PICKLE_BYTES + 1))
    with pytest.raises(ValueError, match=r"3\.pkl: .* bytes, more than an UMPNet episode"):
        U.read_scene_state(large)


def test_the_converter_writes_one_record_per_episode(tmp_path, capsys):
    for category, index in (("Box", 0), ("Window", 3)):
        dest = tmp_path / "test_data" / "manipulation" / category / "test" / f"{index}.pkl"
        dest.parent.mkdir(parents=True)
        shutil.copy(DATA / f"umpnet_{category}_{index}.pkl", dest)
    out = tmp_path / "episodes.jsonl"
    U.main([str(tmp_path / "test_data"), "--out", str(out)])
    assert "wrote 2 episodes of 2 categories" in capsys.readouterr().out
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert [(r["category"], r["index"]) for r in records] == [("Box", 0), ("Window", 3)]
    window = records[1]
    assert set(window) == set(U.RECORD_FIELDS)
    assert window["joint"] == 1 and sorted(window["joints"]) == ["1", "2", "3"]
    assert window["joints"]["2"]["value"] == 0.2992  # the other joints: their init_val, in start and goal alike
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit, match="no <Category>/test/<i>.pkl"):
        U.main([str(tmp_path / "empty"), "--out", str(out)])


def test_the_shipped_records_are_all_2200_official_episodes():
    records = U.shipped_episodes()
    assert len(records) == 2200
    by_category: dict[str, list[int]] = {}
    for r in records:
        by_category.setdefault(r["category"], []).append(r["index"])
        assert r["min"] <= min(r["start"], r["goal"]) and max(r["start"], r["goal"]) <= r["max"]
        assert str(r["joint"]) in r["joints"]
    assert len(by_category) == 22 and {"Bucket", "Switch", "Toy"} <= set(by_category)
    assert all(sorted(v) == list(range(100)) for v in by_category.values())
    assert U.UMPNET_SOURCE["commit"] and "MIT" in U.UMPNET_SOURCE["license"]
    from importlib import resources

    licence = (resources.files("articulated_goal_data") / "UMPNET_LICENSE").read_text()
    assert licence.startswith("MIT License") and "Columbia Artificial Intelligence and Robotics Lab" in licence
    # UMPNet's split: Switch and Toy are train categories there, Bucket a test one
    assert [U.umpnet_group(c) for c in ("Microwave", "Switch", "Toy", "Bucket", "Box")] == [
        "train",
        "train",
        "train",
        "test",
        "test",
    ]


def test_pybullet_numbers_joints_depth_first_in_file_order(tmp_path):
    urdf = tmp_path / "mobility.urdf"
    joint = '<joint name="{n}" type="{t}"><parent link="{p}"/><child link="{c}"/><limit lower="0" upper="{u}"/></joint>'
    urdf.write_text(
        '<robot name="x">'
        + "".join(f'<link name="{n}"/>' for n in ("base", "a", "b", "c"))
        + joint.format(n="j_a", t="fixed", p="base", c="a", u=0)
        + joint.format(n="j_b", t="revolute", p="base", c="b", u=1)
        + joint.format(n="j_c", t="prismatic", p="a", c="c", u=2)
        + "</robot>"
    )
    assert [j["name"] for j in U.pybullet_joint_order(urdf)] == ["j_a", "j_c", "j_b"]  # not the file's j_a, j_b, j_c
    record = {"category": "Box", "index": 0, "instance": "x", "joint": 1, "min": 0.0, "max": 1.1, "scale": 0.55}
    assert U.recorded_joint(record, urdf) == "j_c"  # prismatic: its limits times the scale
    assert U.recorded_joint({**record, "joint": 2, "max": 1.0}, urdf) == "j_b"
    with pytest.raises(ValueError, match="Box/0 .*joint 0 \\(j_a\\) is fixed"):
        U.recorded_joint({**record, "joint": 0}, urdf)
    with pytest.raises(ValueError, match="joint 2 \\(j_b\\) has limits \\[0, 1\\] .*\\[0, 2\\] in the episode"):
        U.recorded_joint({**record, "joint": 2, "max": 2.0}, urdf)


@needs_shared
def test_shared_objects_map_by_limits_and_a_mismatch_is_refused():
    records = U.shipped_episodes()
    counts = U.coverage(records, U.held_instances(SHARED))
    held = {c: h for c, (h, _) in counts.items() if h}
    assert sum(held.values()) == 283
    assert held == {
        "Box": 55,
        "Microwave": 100,
        "Laptop": 31,
        "Safe": 26,
        "WashingMachine": 13,
        "Table": 12,
        "Window": 12,
        "Dishwasher": 10,
        "Refrigerator": 10,
        "Oven": 6,
        "KitchenPot": 5,
        "Door": 3,
    }

    def urdf(r):
        return SHARED / r["category"] / r["instance"] / "mobility.urdf"

    covered = [r for r in records if urdf(r).is_file()]
    kinds = {}
    for r in covered:
        try:
            name = U.recorded_joint(r, urdf(r))
        except ValueError:
            continue
        kinds.setdefault(next(j["type"] for j in U.pybullet_joint_order(urdf(r)) if j["name"] == name), r)
    assert set(kinds) == {"revolute", "prismatic"}  # both kinds map, each by its limits
    pot = next(r for r in covered if r["category"] == "KitchenPot")
    with pytest.raises(ValueError, match=f"KitchenPot/{pot['index']} \\(instance {pot['instance']}\\)"):
        U.recorded_joint(pot, urdf(pot))  # this copy's lid slides another range than UMPNet's


def test_the_yaw_is_recovered_from_the_base_orientation():
    from scipy.spatial.transform import Rotation

    canonical = (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))  # w, x, y, z: the loader's default
    for yaw in (-0.7, 0.0, 0.3, 0.785):
        quat = (Rotation.from_euler("z", yaw) * Rotation.from_quat([0, 0, canonical[3], canonical[0]])).as_quat()
        assert U.record_yaw({"base_orientation": list(quat)}, canonical, "x") == pytest.approx(yaw, abs=1e-6)
    outside = (Rotation.from_euler("z", 1.2) * Rotation.from_quat([0, 0, canonical[3], canonical[0]])).as_quat()
    with pytest.raises(ValueError, match="Box/1: .*turned by 68.8° about z .*UMPNet's canonical orientation"):
        U.record_yaw({"base_orientation": list(outside)}, canonical, "Box/1")
    tilted = (Rotation.from_euler("x", 0.5) * Rotation.from_quat([0, 0, canonical[3], canonical[0]])).as_quat()
    with pytest.raises(ValueError, match="28.6° about a level axis"):
        U.record_yaw({"base_orientation": list(tilted)}, canonical, "Box/2")


def test_coverage_counts_the_instances_a_tree_holds():
    counts = U.coverage(U.shipped_episodes(), {("Box", "102456")})
    assert counts["Box"] == (
        sum(r["instance"] == "102456" for r in U.shipped_episodes() if r["category"] == "Box"),
        100,
    )
    assert counts["Microwave"] == (0, 100) and sum(t for _, t in counts.values()) == 2200


def test_the_protocol_needs_objects_and_says_where_to_get_them():
    from articulated_goal.eval.benchmark.run_benchmark import run_benchmark

    with pytest.raises(ValueError, match="^the umpnet protocol .*--asset-root DIR.*sapien.ucsd.edu"):
        run_benchmark("oracle", protocol="umpnet")


@pytest.mark.slow
@needs_shared
def test_an_official_episode_replays_its_joint_values_in_the_env(tmp_path):
    import articulated_goal.envs  # noqa: F401
    import gymnasium as gym
    from articulated_goal.eval.benchmark.run_benchmark import run_benchmark

    fits, refused, held = U.replay_episodes(SHARED, ["Window"])
    assert held["Window"] == (12, 100) and len(fits) + len(refused) == 12
    split, spec, record = fits[0]
    env = gym.make(
        "ArticulatedGoal-v0",
        split=split,
        asset_root=str(SHARED),
        privileged=True,
        camera_resolution=(160, 120),
        num_points=512,
    )
    try:
        obs, _ = env.reset(seed=0, options={"episode": spec})
        j = int(obs["target_joint"])
        assert obs["qpos"][j] == pytest.approx(record["start"], abs=1e-4)  # cur_val
        assert obs["goal_qpos"][j] == pytest.approx(record["goal"], abs=1e-4)  # init_val
    finally:
        env.close()
    rows = run_benchmark(
        "oracle", protocol="umpnet", asset_root=str(SHARED), categories=["Window"], out=tmp_path / "run"
    )
    keys = [json.loads(line)["key"] for line in (tmp_path / "run" / "episodes.jsonl").read_text().splitlines()]
    assert sorted(keys) == sorted(f"umpnet/Window/{r['index']}" for _, _, r in fits)
    assert rows[0]["category"] == "Window" and rows[0]["episodes"] == len(fits)
    coverage = json.loads((tmp_path / "run" / "config.json").read_text())["umpnet_coverage"]
    assert coverage["run"] == len(fits) and coverage["official"] == 100 and coverage["held"] == {"Window": 12}
    assert len(coverage["refused"]) == len(refused)
