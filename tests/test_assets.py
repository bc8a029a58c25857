"""Assets: deterministic procedural generation, physical validity (envs.asset_tools.validate), splits, the real
PartNet-Mobility fixture in both layouts, and errors on malformed inputs that name the file and the problem."""

from __future__ import annotations

import json
import os
import re
import shutil
import time
from pathlib import Path

import articulated_goal.envs  # noqa: F401  (registers ArticulatedGoal-v0)
import numpy as np
import pytest
from articulated_goal.common.limits import MAX_ASSET_FILE_BYTES, MAX_MESH_FACES, MiB
from articulated_goal.envs.asset_tools import validate as V
from articulated_goal.envs.assets import procedural
from articulated_goal.envs.assets.loader import (
    MIN_RANGE,
    PARTNET_FRONT_QUAT,
    PARTNET_SCALE,
    list_instances,
    read_instance,
    scan_root,
)
from articulated_goal.envs.assets.procedural import (
    GENERATORS,
    build_spec,
    default_cache_root,
    ensure_instance,
    generator_module,
)
from articulated_goal.envs.categories import (
    ALL_CATEGORIES,
    SPLITS,
    TEST_CATEGORIES,
    TRAIN_CATEGORIES,
    categories_for_split,
    procedural_instance_ids,
)
from articulated_goal.envs.scene import JOINT_DAMPING_PRISMATIC, JOINT_DAMPING_REVOLUTE, ArticulatedScene

# tests/test_assets.py -> parents[0] = tests, [1] = the repo root, [2] = the folder holding it and shared/
FIXTURE_ROOT = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "partnet_mobility"
FIXTURE_ID = "100809"
needs_fixture = pytest.mark.skipif(
    not (FIXTURE_ROOT / FIXTURE_ID / "mobility.urdf").is_file(),
    reason=f"PartNet-Mobility fixture not present at {FIXTURE_ROOT}",
)


# ----------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def gen_root(tmp_path_factory) -> Path:
    """A private procedural cache: tests never depend on (or write to) the user's cache."""
    return tmp_path_factory.mktemp("procedural")


@pytest.fixture(scope="module")
def bundled_cache(tmp_path_factory):
    """Point the bundled assets (``asset_root=None``) at a fresh cache for this module."""
    root = tmp_path_factory.mktemp("bundled")
    mp = pytest.MonkeyPatch()
    mp.setenv("ARTICULATED_GOAL_ASSETS", str(root))
    assert default_cache_root().parent == root
    yield default_cache_root()
    mp.undo()


@pytest.fixture(scope="module")
def scene() -> ArticulatedScene:
    return ArticulatedScene(lights=False)


def _copy_instance(gen_root: Path, dest: Path, category: str = "Laptop", instance_id: int = 0) -> Path:
    shutil.copytree(ensure_instance(category, instance_id, root=gen_root), dest)
    return dest


def _assert_valid(report: V.ValidationReport) -> None:
    assert report.ok, report.problems
    assert report.problems == []
    assert len(report.movable_joints) >= 1
    assert len(report.rest_drift) == report.num_joints
    assert report.max_rest_drift <= V.REST_DRIFT_TOLERANCE
    assert len(report.reach) == len(report.movable_joints)
    assert report.min_reach >= 1.0 - V.REACH_TOLERANCE


# ------------------------------------------------------------------------------------ procedural generation
def test_every_category_has_its_generator_module_and_every_generator_module_a_category():
    modules = {path.stem for path in GENERATORS.glob("*.py")} - {"__init__"}
    named = {generator_module(c) for c in ALL_CATEGORIES}
    problems = [
        f"category {c} (envs/categories.py) has no generator envs/assets/generators/{generator_module(c)}.py"
        for c in ALL_CATEGORIES
        if generator_module(c) not in modules
    ]
    problems += [
        f"envs/assets/generators/{m}.py is the generator of no category of envs/categories.py (a category "
        f"is found by its name in snake case)"
        for m in sorted(modules - named)
    ]
    assert not problems, "; ".join(problems)
    assert [generator_module(c) for c in ("CoffeeMachine", "USB", "TrashCan", "Door")] == [
        "coffee_machine",
        "usb",
        "trash_can",
        "door",
    ]


def test_a_category_without_its_generator_is_refused_naming_the_file(tmp_path, monkeypatch):
    monkeypatch.setattr(procedural, "GENERATORS", tmp_path)
    with pytest.raises(RuntimeError, match=f"category 'KitchenPot'.*{tmp_path / 'kitchen_pot'}.py is missing"):
        build_spec("KitchenPot", 0)


@pytest.mark.parametrize("category", ALL_CATEGORIES)
def test_generation_is_deterministic(category, tmp_path):
    a, b = build_spec(category, 0), build_spec(category, 0)
    assert list(a.links) == list(b.links)
    for name, la in a.links.items():
        lb = b.links[name]
        assert (la.parent, la.joint_type, la.lower, la.upper) == (lb.parent, lb.joint_type, lb.lower, lb.upper)
        np.testing.assert_array_equal(la.origin, lb.origin)
        np.testing.assert_array_equal(la.axis, lb.axis)
        assert len(la.primitives) == len(lb.primitives)
        for pa, pb in zip(la.primitives, lb.primitives):
            np.testing.assert_array_equal(pa.mesh.vertices, pb.mesh.vertices)
            np.testing.assert_array_equal(pa.mesh.faces, pb.mesh.faces)
    # The seed matters: another instance id gives another object.
    other = build_spec(category, 1)

    def verts(s):
        return np.concatenate([p.mesh.vertices.ravel() for link in s.links.values() for p in link.primitives])

    va, vo = verts(a), verts(other)
    assert va.shape != vo.shape or not np.array_equal(va, vo), f"{category}: instances 0 and 1 are identical"

    fa = ensure_instance(category, 0, root=tmp_path / "a")
    fb = ensure_instance(category, 0, root=tmp_path / "b")
    files_a = sorted(p.relative_to(fa) for p in fa.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(fb) for p in fb.rglob("*") if p.is_file())
    assert files_a == files_b
    assert Path("mobility.urdf") in files_a and Path("meta.json") in files_a
    for rel in files_a:
        assert (fa / rel).read_bytes() == (fb / rel).read_bytes(), f"{category}: {rel} differs between runs"
    meta = json.loads((fa / "meta.json").read_text())
    assert meta["model_cat"] == category and meta["source"] == "procedural"
    assert meta["movable_links"], f"{category}: meta.json lists no movable link"


@pytest.mark.parametrize("category", ALL_CATEGORIES)
def test_instance_zero_is_physically_valid(category, gen_root, scene):
    inst = read_instance(ensure_instance(category, 0, root=gen_root))
    assert inst.category == category and inst.source == "procedural"
    report = V.validate_instance(inst, scene=scene)
    _assert_valid(report)
    assert scene.object is None  # unloaded again
    assert report.seconds > 0  # timed, not bounded: speed is bench_env's job, not a test's


@pytest.mark.slow
@pytest.mark.parametrize("split", SPLITS)
def test_every_bundled_instance_is_valid(split, bundled_cache, scene):
    bad = []
    for inst in list_instances(None, split):
        report = V.validate_instance(inst, scene=scene)
        if not report.ok:
            bad.append(f"{inst.category}/{inst.instance}: {report.problems}")
    assert not bad, "\n".join(bad)


# ---------------------------------------------------------------------------------------------------- splits
def test_split_counts_and_disjointness(bundled_cache):
    seen: dict[tuple[str, str], str] = {}
    folders: dict[Path, str] = {}
    for split in SPLITS:
        insts = list_instances(None, split)
        assert {i.category for i in insts} == set(categories_for_split(split))
        for c in categories_for_split(split):
            ids = [i.instance for i in insts if i.category == c]
            assert ids == [str(k) for k in procedural_instance_ids(c, split)]
        for i in insts:
            assert i.folder.parent.parent == bundled_cache  # generated into the cache asset_root=None uses
            key = (i.category, i.instance)
            assert key not in seen, f"{key} is in both {seen[key]} and {split}"
            assert i.folder not in folders
            seen[key], folders[i.folder] = split, split
    for c in TRAIN_CATEGORIES:
        assert len(procedural_instance_ids(c, "train")) >= 24
        assert len(procedural_instance_ids(c, "test_seen")) >= 6
        assert len(procedural_instance_ids(c, "val")) >= 1
        assert procedural_instance_ids(c, "test_unseen") == []
    for c in TEST_CATEGORIES:
        assert len(procedural_instance_ids(c, "test_unseen")) >= 8
        assert all(procedural_instance_ids(c, s) == [] for s in ("train", "val", "test_seen"))
    assert not set(TRAIN_CATEGORIES) & set(TEST_CATEGORIES)


# --------------------------------------------------------------------------------- real PartNet-Mobility data
@needs_fixture
def test_fixture_raw_layout():
    inst = read_instance(FIXTURE_ROOT / FIXTURE_ID)
    assert (inst.category, inst.instance, inst.source) == ("Remote", FIXTURE_ID, "partnet-mobility")
    assert inst.scale == PARTNET_SCALE and inst.orientation == tuple(PARTNET_FRONT_QUAT)
    assert inst.movable_links is None
    by_cat = scan_root(FIXTURE_ROOT)
    assert list(by_cat) == ["Remote"]
    assert [i.instance for i in by_cat["Remote"]] == [FIXTURE_ID]
    assert by_cat["Remote"][0] == inst
    # A novel category of the tuning group, so a user root serves it as val_novel only.
    assert [i.instance for i in list_instances(FIXTURE_ROOT, "val_novel")] == [FIXTURE_ID]
    with pytest.raises(ValueError, match="no instances for split 'test_unseen'"):
        list_instances(FIXTURE_ROOT, "test_unseen")
    with pytest.raises(ValueError, match="no instances for split 'train'"):
        list_instances(FIXTURE_ROOT, "train")


@needs_fixture
def test_fixture_umpnet_layout(tmp_path):
    (tmp_path / "Remote").mkdir()
    (tmp_path / "Remote" / FIXTURE_ID).symlink_to(FIXTURE_ROOT / FIXTURE_ID, target_is_directory=True)
    by_cat = scan_root(tmp_path)
    assert list(by_cat) == ["Remote"]
    (inst,) = by_cat["Remote"]
    assert (inst.category, inst.instance, inst.source) == ("Remote", FIXTURE_ID, "partnet-mobility")
    assert inst.folder == tmp_path / "Remote" / FIXTURE_ID
    assert inst.urdf.is_file()


@needs_fixture
def test_fixture_validates_and_buttons_are_movable(scene):
    inst = read_instance(FIXTURE_ROOT / FIXTURE_ID)
    obj = scene.load(inst, yaw=0.0)
    try:
        joints = obj.articulation.get_active_joints()
        assert len(joints) == 57 and all(j.type == "prismatic" for j in joints)
        # The URDF says 0..5 mm; SAPIEN scales prismatic limits with the mesh: 2.75 mm at scale 0.55. That is above
        # the loader's 2 mm floor for prismatic joints, so every button is a movable (target-eligible) joint.
        np.testing.assert_allclose(obj.limits[:, 0], 0.0, atol=1e-9)
        np.testing.assert_allclose(obj.limits[:, 1], 0.005 * PARTNET_SCALE, rtol=1e-5)
        assert MIN_RANGE["prismatic"] < 0.005 * PARTNET_SCALE
        assert obj.movable_joints == list(range(57))
        assert inst.movable_joint_indices(joints, obj.limits) == list(range(57))
        # A slightly larger floor would turn them all into fixed joints: the 2 mm threshold is what admits them.
        assert inst.movable_joint_indices(joints, obj.limits * (MIN_RANGE["prismatic"] / 0.00276)) == []
    finally:
        scene.unload()
    report = V.validate_instance(inst, scene=scene)
    _assert_valid(report)
    assert report.num_joints == 57 and report.movable_joints == list(range(57))


@needs_fixture
def test_fixture_moveable_link_meta_restricts_targets(tmp_path, scene):
    """UMPNet's object_meta_info.json ``moveable_link`` limits the target joints (fixture files linked, not copied)."""
    folder = tmp_path / "Remote" / FIXTURE_ID
    folder.mkdir(parents=True)
    for item in (FIXTURE_ROOT / FIXTURE_ID).iterdir():
        (folder / item.name).symlink_to(item, target_is_directory=item.is_dir())
    (folder / "object_meta_info.json").write_text(json.dumps({"moveable_link": ["link_3", "link_10"]}))
    (inst,) = scan_root(tmp_path)["Remote"]
    assert inst.movable_links == ("link_3", "link_10")
    obj = scene.load(inst, yaw=0.0)
    try:
        names = [obj.articulation.get_active_joints()[i].child_link.name for i in obj.movable_joints]
        assert sorted(names) == ["link_10", "link_3"]
    finally:
        scene.unload()


@needs_fixture
def test_fixture_in_gym_env():
    import gymnasium as gym

    env = gym.make(
        "ArticulatedGoal-v0",
        asset_root=str(FIXTURE_ROOT),
        split="val_novel",
        camera_resolution=(96, 72),
        num_points=256,
    )
    try:
        obs, info = env.reset(seed=0)
        assert (info["category"], info["instance"], info["joint_type"]) == ("Remote", FIXTURE_ID, "prismatic")
        assert obs["pointcloud"].shape == (256, 3) and obs["goal_pointcloud"].shape == (256, 3)
        assert np.isfinite(obs["pointcloud"]).all() and np.isfinite(obs["goal_pointcloud"]).all()
        assert 0 < info["d0"] <= 0.005 * PARTNET_SCALE + 1e-6
        action = np.concatenate([obs["pointcloud"][0], [0.0, 0.0, -0.002]]).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        assert info["step"] == 1 and np.isfinite(reward)
        assert env.observation_space.contains(obs)
    finally:
        env.close()


# ------------------------------------------------------------------------------------------ malformed inputs
def test_broken_xml_names_file(gen_root, tmp_path):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    urdf = folder / "mobility.urdf"
    urdf.write_text(urdf.read_text()[:400])
    with pytest.raises(ValueError, match="malformed URDF") as exc:
        read_instance(folder)
    assert str(urdf) in str(exc.value)


@pytest.mark.parametrize(
    "info, message",
    [
        ({"scale": "big"}, "'scale' must hold finite numbers, got 'big'"),
        ({"scale": [0.5]}, "'scale' must hold finite numbers"),
        ({"scale": 0}, "'scale' must be positive"),
        ({"scale": 1e30}, r"'scale' must lie in \[0.01, 100.0\] \(common/limits.py\), got 1e\+30"),
        ({"orientation": [0, 0, 0, 0]}, r"'orientation' \[0, 0, 0, 0\] is not a rotation"),
        ({"orientation": [0, 0, 1]}, r"'orientation' must be a quaternion \[x, y, z, w\], got \[0, 0, 1\]"),
        ({"orientation": 1.0}, "'orientation' must be a quaternion"),
        ({"orientation": [0, 0, "z", 1]}, "'orientation' must hold finite numbers, got 'z'"),
        ({"moveable_link": "link_0"}, "'moveable_link' must name links"),
        ({"moveable_link": [0, 1]}, "'moveable_link' must name links"),
        ([1, 2], "expected a JSON object, got list"),
    ],
)
def test_object_meta_info_values_of_the_wrong_type_name_the_file_and_the_key(gen_root, tmp_path, info, message):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    meta = json.loads((folder / "meta.json").read_text())
    (folder / "meta.json").write_text(json.dumps({k: v for k, v in meta.items() if k != "source"}))  # PartNet-style
    (folder / "object_meta_info.json").write_text(json.dumps(info))
    with pytest.raises(ValueError, match=f"object_meta_info.json: {message}") as exc:
        read_instance(folder, "Laptop")
    assert str(folder / "object_meta_info.json") in str(exc.value)


def test_object_meta_info_overrides_in_umpnet_form(gen_root, tmp_path):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    meta = json.loads((folder / "meta.json").read_text())
    (folder / "meta.json").write_text(json.dumps({k: v for k, v in meta.items() if k != "source"}))
    (folder / "object_meta_info.json").write_text(
        json.dumps({"scale": 0.4, "orientation": [0, 0, 0, 1], "moveable_link": {"link_1": {"joint_type": "hinge"}}})
    )
    inst = read_instance(folder, "Laptop")
    assert (inst.scale, inst.orientation, inst.movable_links) == (0.4, (1.0, 0.0, 0.0, 0.0), ("link_1",))


def test_missing_mesh_names_file_and_mesh(gen_root, tmp_path):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    (folder / "textured_objs" / "original-1.obj").unlink()
    with pytest.raises(FileNotFoundError, match=r"textured_objs/original-1\.obj does not exist") as exc:
        read_instance(folder)
    assert str(folder / "mobility.urdf") in str(exc.value)


JOINT = r'(<joint name="joint_0"[^>]*>\s*)'  # the Laptop's lid joint, then its origin, axis and limit


@pytest.mark.parametrize(
    "pattern, new, message",
    [
        (
            JOINT + r'<origin xyz="[^"]*"/>',
            r'\1<origin xyz="nan 0.22 0.04"/>',
            r"joint 'joint_0' origin xyz 'nan 0.22 0.04': not three finite numbers",
        ),
        (
            JOINT + r'<origin xyz="[^"]*"/>',
            r'\1<origin xyz="0 0.22 0.04" rpy="0 inf 0"/>',
            r"joint 'joint_0' origin rpy '0 inf 0': not three finite numbers",
        ),
        (r'<axis xyz="[^"]*"/>', '<axis xyz="0 0 0"/>', r"joint 'joint_0' axis 0.0 0.0 0.0 has no direction"),
        (r'<axis xyz="[^"]*"/>', '<axis xyz="1 0"/>', r"joint 'joint_0' axis '1 0': not three finite numbers"),
        (r'upper="[^"]*"', 'upper="1e6"', r"joint 'joint_0' limits 0.0..1000000.0 reach past ±12.5664 \(rad"),
        (
            r'<origin xyz="0 0 0"/>',
            '<origin xyz="1e9 0 0"/>',
            r"link 'base' origin xyz 1e9 0 0 lies past 100 URDF units",
        ),
    ],
)
def test_urdf_values_past_their_bounds_name_the_file_and_the_joint(gen_root, tmp_path, pattern, new, message):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    urdf = folder / "mobility.urdf"
    text, n = re.subn(pattern, new, urdf.read_text(), count=1)
    assert n == 1
    urdf.write_text(text)
    with pytest.raises(ValueError, match=message) as exc:
        read_instance(folder)
    assert str(exc.value).startswith(f"{urdf}: ")


def test_meta_json_that_is_not_utf8_or_lists_no_links_names_the_file(gen_root, tmp_path):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    meta = folder / "meta.json"
    text = meta.read_text()
    meta.write_bytes(text.encode().replace(b'"Laptop"', b'"Lap\xfftop"'))
    with pytest.raises(ValueError, match=r"meta.json: not valid JSON \(UnicodeDecodeError") as exc:
        read_instance(folder)
    assert str(exc.value).startswith(f"{meta}: ")
    meta.write_text(json.dumps({**json.loads(text), "movable_links": 5}))
    with pytest.raises(ValueError, match=r"meta.json: 'movable_links' must be a list of link names, got 5"):
        read_instance(folder)


def test_validate_reports_any_bad_instance_and_never_raises(gen_root, tmp_path, capsys):
    tree = tmp_path / "tree"
    folder = _copy_instance(gen_root, tree / "1")
    meta = json.loads((folder / "meta.json").read_text())
    (folder / "meta.json").write_text(json.dumps({**meta, "movable_links": 5}))
    out = tmp_path / "validation.jsonl"
    assert V.main(["--asset-root", str(tree), "--out", str(out), "--no-progress"]) != 0
    (report,) = [json.loads(line) for line in out.read_text().splitlines()]
    assert not report["ok"] and "'movable_links' must be a list of link names" in report["problems"][0]
    assert "Traceback" not in capsys.readouterr().err


def test_a_mesh_past_its_size_or_face_bound_is_refused_before_it_is_read(gen_root, tmp_path):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    mesh = folder / "textured_objs" / "original-0.obj"
    with open(mesh, "r+b") as f:  # sparse: 65 MiB that take no disk and, unread, no memory
        f.truncate(MAX_ASSET_FILE_BYTES + MiB)
    with pytest.raises(
        ValueError,
        match=r"mobility.urdf: mesh file textured_objs/original-0.obj: 65 MiB, past the "
        r"limit of 64 MiB for a file of an instance",
    ):
        read_instance(folder)
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n" + "f 1 2 3\n" * (MAX_MESH_FACES + 1))
    with pytest.raises(
        ValueError,
        match=r"original-0.obj is not a usable mesh \(1000001 faces, past the limit of "
        r"1000000",
    ):
        read_instance(folder)


def test_joint_without_limit_names_file_and_joint(gen_root, tmp_path):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    urdf = folder / "mobility.urdf"
    text, n = re.subn(r"\s*<limit [^>]*/>", "", urdf.read_text())
    assert n == 1  # Laptop: one revolute lid joint
    urdf.write_text(text)
    with pytest.raises(ValueError, match=r"joint 'joint_0' has no <limit>") as exc:
        read_instance(folder)
    assert str(urdf) in str(exc.value)


def test_inverted_limits_name_file(gen_root, tmp_path):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    urdf = folder / "mobility.urdf"
    urdf.write_text(re.sub(r'lower="[^"]*" upper="[^"]*"', 'lower="1.0" upper="0.5"', urdf.read_text()))
    with pytest.raises(ValueError, match=r"joint 'joint_0' limits 1.0..0.5") as exc:
        read_instance(folder)
    assert str(urdf) in str(exc.value)


def test_meta_not_json_names_file(gen_root, tmp_path):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    (folder / "meta.json").write_text('{"model_cat": "Laptop",')
    with pytest.raises(ValueError, match="not valid JSON") as exc:
        read_instance(folder)
    assert str(folder / "meta.json") in str(exc.value)


def test_missing_urdf_names_file(gen_root, tmp_path):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    (folder / "mobility.urdf").unlink()
    with pytest.raises(FileNotFoundError, match="missing") as exc:
        read_instance(folder)
    assert str(folder / "mobility.urdf") in str(exc.value)


def test_raw_layout_without_meta_names_file(gen_root, tmp_path):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    (folder / "meta.json").unlink()
    with pytest.raises(FileNotFoundError, match="category") as exc:
        read_instance(folder)
    assert str(folder / "meta.json") in str(exc.value)
    assert read_instance(folder, category="Laptop").category == "Laptop"  # the UMPNet layout names it


def test_missing_asset_root_names_path(tmp_path):
    import gymnasium as gym

    missing = tmp_path / "no_such_root"
    for call in (
        lambda: scan_root(missing),
        lambda: list_instances(missing, "test_unseen"),
        lambda: gym.make("ArticulatedGoal-v0", asset_root=str(missing), split="test_unseen"),
    ):
        with pytest.raises(FileNotFoundError, match="no such directory") as exc:
            call()
        assert str(missing) in str(exc.value)
    (tmp_path / "empty" / "Box").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="no <id>/mobility.urdf") as exc:
        scan_root(tmp_path / "empty")
    assert str(tmp_path / "empty") in str(exc.value)


# -------------------------------------------------------------------------------- validation of bad instances
def test_validate_reports_degenerate_limits(gen_root, tmp_path, scene):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    urdf = folder / "mobility.urdf"
    urdf.write_text(re.sub(r'lower="[^"]*" upper="[^"]*"', 'lower="0.3" upper="0.3"', urdf.read_text()))
    inst = read_instance(folder)  # lower == upper is legal URDF (a locked joint) ...
    report = V.validate_instance(inst, scene=scene)  # ... but leaves the object with nothing to move
    assert not report.ok
    assert any("no movable joint" in p and str(urdf) in p for p in report.problems), report.problems
    assert scene.object is None


def test_validate_reports_corrupted_urdf(gen_root, tmp_path, scene):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    inst = read_instance(folder)
    (folder / "mobility.urdf").write_text("<robot name='x'><link name='base'>")
    report = V.validate_instance(inst, scene=scene)
    assert not report.ok and any("malformed URDF" in p for p in report.problems), report.problems
    # ... and the scene still works for the next instance.
    _assert_valid(V.validate_instance(read_instance(ensure_instance("Laptop", 0, root=gen_root)), scene=scene))


def test_validate_reports_missing_mesh_and_missing_folder(gen_root, tmp_path, scene):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    inst = read_instance(folder)
    (folder / "textured_objs" / "original-0.obj").unlink()
    report = V.validate_instance(inst, scene=scene)
    assert not report.ok and any("original-0.obj does not exist" in p for p in report.problems)
    shutil.rmtree(folder)
    report = V.validate_instance(inst, scene=scene)
    assert not report.ok and any(str(folder) in p for p in report.problems), report.problems


def test_validate_reports_invisible_object(gen_root, tmp_path, scene):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    urdf = folder / "mobility.urdf"
    text, n = re.subn(r"<visual[ >].*?</visual>", "", urdf.read_text(), flags=re.DOTALL)
    assert n > 0
    urdf.write_text(text)  # collision geometry only: it simulates, but the cameras see nothing
    report = V.validate_instance(read_instance(folder), scene=scene)
    assert not report.ok and report.visible_points == 0
    assert any(p.startswith("render: the env's cameras see 0 points") for p in report.problems), report.problems


def test_validate_reports_render_failure(gen_root, scene, monkeypatch):
    def fail(self, link_index_of_entity):
        raise RuntimeError("filesystem error: cannot make canonical path")

    monkeypatch.setattr(V.DepthCameraRig, "capture", fail)
    report = V.validate_instance(read_instance(ensure_instance("Laptop", 0, root=gen_root)), scene=scene)
    assert not report.ok
    assert report.problems == [
        ("render: the env's cameras failed to render it (filesystem error: cannot make canonical path)")
    ]
    assert scene.object is None  # unloaded for the next instance


def test_validate_reports_joint_that_cannot_be_driven(gen_root, scene, monkeypatch):
    monkeypatch.setattr(V, "DRIVE_STIFFNESS", 0.0)  # as if the joint were stuck: the drive cannot move it
    inst = read_instance(ensure_instance("Laptop", 0, root=gen_root))
    report = V.validate_instance(inst, scene=scene)
    assert not report.ok
    assert any(p.startswith("drive: joint 0") for p in report.problems), report.problems
    assert report.min_reach < 0.5
    assert report.max_rest_drift <= V.REST_DRIFT_TOLERANCE  # the rest check itself passed


def test_validate_reports_drift_at_rest(gen_root, monkeypatch):
    scene = ArticulatedScene(lights=False)
    step = scene.step

    def drifting_step(n: int = 1) -> None:  # a part that creeps 5% of its range per call, toward mid-range
        step(n)
        art = scene.object.articulation
        q, (lo, hi) = art.get_qpos(), art.get_qlimits()[0]
        q[0] += 0.05 * (hi - lo) * (1.0 if q[0] < (lo + hi) / 2 else -1.0)
        art.set_qpos(q)

    monkeypatch.setattr(scene, "step", drifting_step)
    report = V.validate_instance(read_instance(ensure_instance("Laptop", 0, root=gen_root)), scene=scene)
    assert not report.ok
    assert report.rest_drift[0] == pytest.approx(0.05, abs=0.01)
    assert any(p.startswith("rest: joint 0") for p in report.problems), report.problems


def test_validate_loaded_restores_env_drives(gen_root, scene):
    inst = read_instance(ensure_instance("StorageFurniture", 0, root=gen_root))
    obj = scene.load(inst, yaw=0.0)
    try:
        report = V.validate_loaded(scene, obj)
        _assert_valid(report)
        for kind, j in zip(obj.joint_types, obj.articulation.get_active_joints()):
            assert j.stiffness == 0.0
            assert j.damping == pytest.approx(
                JOINT_DAMPING_PRISMATIC if kind == "prismatic" else JOINT_DAMPING_REVOLUTE
            )
            assert j.drive_mode == "force"
    finally:
        scene.unload()


# ------------------------------------------------------------------------------------------------------- CLI
def test_cli_bundled_subset(bundled_cache, tmp_path, capsys):
    out = tmp_path / "v.jsonl"
    rc = V.main(["--categories", "Laptop,Box", "--limit-per-category", "1", "--out", str(out), "--no-progress"])
    assert rc == 0
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [(r["split"], r["category"], r["instance"]) for r in rows] == [
        ("train", "Laptop", "0"),
        ("val", "Laptop", "24"),
        ("test_seen", "Laptop", "26"),
        ("test_unseen", "Box", "0"),
    ]
    assert all(r["ok"] and r["max_rest_drift"] <= 0.01 and r["min_reach"] >= 0.98 for r in rows)
    assert "validated 4 instances" in capsys.readouterr().out


def test_cli_user_root_reports_broken_instance(gen_root, tmp_path, capsys):
    root = tmp_path / "root"
    _copy_instance(gen_root, root / "Box" / "good", "Box", 0)
    bad = _copy_instance(gen_root, root / "Box" / "bad", "Box", 1)
    (bad / "mobility.urdf").write_text("<robot")
    out = tmp_path / "v.jsonl"
    rc = V.main(["--asset-root", str(root), "--out", str(out), "--no-progress"])
    assert rc == 1
    rows = {r["instance"]: r for r in map(json.loads, out.read_text().splitlines())}
    assert set(rows) == {"good", "bad"}
    assert rows["good"]["ok"] and rows["good"]["split"] == "test_unseen"
    assert not rows["bad"]["ok"] and "malformed URDF" in rows["bad"]["problems"][0]
    printed = capsys.readouterr().out
    assert "1 failed" in printed and "FAILED Box/bad" in printed


def test_cli_missing_root(tmp_path, capsys):
    assert V.main(["--asset-root", str(tmp_path / "nope"), "--out", str(tmp_path / "v.jsonl")]) == 2
    assert "no such directory" in capsys.readouterr().err


def test_random_bytes_in_a_mesh_fail_loading_and_validation(gen_root, tmp_path, scene):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    inst = read_instance(folder)
    (folder / "textured_objs" / "original-1.obj").write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(ValueError, match=r"original-1\.obj is not a usable mesh") as exc:
        read_instance(folder)  # what every env reads at construction: the env refuses the instance
    assert str(folder / "mobility.urdf") in str(exc.value)
    report = V.validate_instance(inst, scene=scene)
    assert not report.ok and any("not a usable mesh" in p for p in report.problems), report.problems


def test_generation_removes_temp_folders_a_killed_writer_left(tmp_path):
    from articulated_goal.envs.assets.urdf_writer import STALE_TEMP_SECONDS

    parent = tmp_path / "Laptop"
    stale, live = parent / ".0.dead1234", parent / ".0.live5678"  # a kill -9 mid-write; another process writing
    for tmp in (stale, live):
        (tmp / "textured_objs").mkdir(parents=True)
        (tmp / "textured_objs" / "original-0.obj").write_text("v 0 0 0\n")
    old = time.time() - STALE_TEMP_SECONDS - 60
    for path in (stale, stale / "textured_objs", stale / "textured_objs" / "original-0.obj"):
        os.utime(path, (old, old))
    folder = ensure_instance("Laptop", 0, root=tmp_path)
    assert (folder / "mobility.urdf").is_file()
    assert not stale.exists() and live.exists()


def test_validate_reports_a_moving_link_the_cameras_cannot_see(gen_root, tmp_path, scene):
    folder = _copy_instance(gen_root, tmp_path / "inst")
    urdf = folder / "mobility.urdf"
    lid = re.search(r'<link name="link_0">.*?</link>', urdf.read_text(), flags=re.DOTALL).group(0)
    urdf.write_text(urdf.read_text().replace(lid, re.sub(r"<visual[ >].*?</visual>", "", lid, flags=re.DOTALL)))
    report = V.validate_instance(read_instance(folder), scene=scene)  # the base is seen, the lid it must move not
    assert not report.ok and report.visible_points >= V.MIN_VISIBLE_POINTS
    assert any("see no point of link 'link_0'" in p for p in report.problems), report.problems
