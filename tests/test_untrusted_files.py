"""Files from elsewhere stay data: checkpoints run no code, asset metadata writes nothing outside its folder."""

import base64
import json
import pickle
import shutil
import stat
import tempfile
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from articulated_goal.baselines.sb3_agent.agent import load_agent
from articulated_goal.common.checkpoint import CheckpointError
from articulated_goal.common.resources import shipped_checkpoint
from articulated_goal.envs.articulated_goal_env import observation_space
from articulated_goal.envs.asset_tools.validate import validate_instance
from articulated_goal.envs.assets.loader import assets_digest, read_instance, untextured_copy
from articulated_goal.envs.assets.procedural import ensure_instance
from articulated_goal.envs.recording import RecordEpisode
from articulated_goal.eval.benchmark import run_benchmark
from articulated_goal.transporter import make_dataset
from articulated_goal.transporter.sequences import sequence_path
from stable_baselines3.common.utils import set_random_seed

SB3_ZIPS = {"sb3_ppo.zip": observation_space("pointcloud", 512), "sb3_ppo_state.zip": observation_space("state")}


class WritesMarker:
    """A pickle payload: unpickling it creates ``path`` (what any code in a checkpoint could do instead)."""

    def __init__(self, path: Path):
        self.path = str(path)

    def __reduce__(self):
        return open, (self.path, "w")


def rewrite_data(source: Path, dest: Path, edit) -> Path:
    """A copy of the SB3 zip ``source`` whose JSON ``data`` entry is ``edit(data)``."""
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(dest, "w") as out:
        for item in src.infolist():
            blob = src.read(item)
            if item.filename == "data":
                data = json.loads(blob)
                edit(data)
                blob = json.dumps(data).encode()
            out.writestr(item, blob)
    return dest


def payload(marker: Path) -> str:
    return base64.b64encode(pickle.dumps(WritesMarker(marker))).decode()


@pytest.mark.parametrize("name", sorted(SB3_ZIPS))
def test_shipped_sb3_checkpoints_load_without_unpickling_and_act_as_sb3_loads_them(name):
    space = SB3_ZIPS[name]
    safe = load_agent(shipped_checkpoint(name), space)
    sb3 = load_agent(shipped_checkpoint(name), space, trust=True)  # SB3's PPO.load, the loader used before
    space.seed(0)
    for k in range(3):
        obs = space.sample()
        for deterministic in (True, False):
            set_random_seed(k)
            a, _ = safe.predict(obs, deterministic=deterministic)
            set_random_seed(k)
            b, _ = sb3.predict(obs, deterministic=deterministic)
            assert np.array_equal(a, b)


def test_a_pickle_payload_in_an_sb3_checkpoint_never_runs(tmp_path):
    marker = tmp_path / "payload_ran"
    evil = rewrite_data(
        shipped_checkpoint("sb3_ppo_state.zip"),
        tmp_path / "evil.zip",
        lambda d: d.update(evil={":type:": "<class 'function'>", ":serialized:": payload(marker)}),
    )
    out = tmp_path / "run"
    with pytest.raises(
        SystemExit,
        match=r"unusable checkpoint: .*evil.zip: data entry 'evil' holds a pickled "
        r".*--trust-checkpoint",
    ) as exc:
        run_benchmark.main(
            [
                "--policy",
                "sb3-state",
                "--checkpoint",
                str(evil),
                "--split",
                "test_unseen",
                "--categories",
                "Door",
                "--episodes-per-category",
                "1",
                "--out",
                str(out),
            ]
        )
    assert "\n" not in str(exc.value.code) and not out.exists() and not marker.exists()

    # A payload in place of the pickles the loader does not need: the weights load, the payload stays data.
    def swap_every_pickle(data):
        for value in data.values():
            if isinstance(value, dict) and ":serialized:" in value:
                value[":serialized:"] = payload(marker)

    swapped = rewrite_data(shipped_checkpoint("sb3_ppo.zip"), tmp_path / "swapped.zip", swap_every_pickle)
    assert load_agent(swapped, SB3_ZIPS["sb3_ppo.zip"]) is not None and not marker.exists()
    with pytest.raises(CheckpointError):  # trusting it runs the payload: the file is as dangerous as it looks
        load_agent(swapped, SB3_ZIPS["sb3_ppo.zip"], trust=True)
    assert marker.exists()


def test_an_sb3_checkpoint_of_another_architecture_needs_trust(tmp_path):
    other = rewrite_data(
        shipped_checkpoint("sb3_ppo_state.zip"),
        tmp_path / "wide.zip",
        lambda d: d["policy_kwargs"].update(net_arch=[256, 256]),
    )
    with pytest.raises(CheckpointError, match="data entry 'policy_kwargs' describes another policy.*--trust"):
        load_agent(other)


def test_an_sb3_checkpoint_of_the_wrong_kind_is_refused_before_the_run_folder(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(
        SystemExit,
        match=r"policy 'sb3-state': unusable checkpoint: .*sb3_ppo.zip: trained on "
        r"observations Dict",
    ) as exc:
        run_benchmark.main(
            [
                "--policy",
                "sb3-state",
                "--checkpoint",
                str(shipped_checkpoint("sb3_ppo.zip")),
                "--split",
                "test_unseen",
                "--categories",
                "Door",
                "--out",
                str(out),
            ]
        )
    assert "\n" not in str(exc.value.code) and not out.exists()
    with pytest.raises(SystemExit, match="--trust-checkpoint: policy 'oracle' reads no pickled checkpoint"):
        run_benchmark.main(["--policy", "oracle", "--trust-checkpoint", "--split", "test_unseen", "--out", str(out)])


# ------------------------------------------------------------------------------------ paths stay under their roots
@pytest.fixture(scope="module")
def laptop(tmp_path_factory) -> Path:
    """A procedural Laptop instance in a private cache (tests never write to the user's)."""
    return ensure_instance("Laptop", 0, root=tmp_path_factory.mktemp("procedural"))


def raw_tree(laptop: Path, root: Path, model_cat: str) -> Path:
    """A raw-layout tree ``root/1/`` holding the Laptop with ``model_cat`` in its meta.json."""
    folder = root / "1"
    shutil.copytree(laptop, folder)
    meta = json.loads((folder / "meta.json").read_text())
    (folder / "meta.json").write_text(json.dumps({**meta, "model_cat": model_cat}))
    return root


def test_a_traversing_model_cat_writes_nothing_outside_out(laptop, tmp_path, capsys):
    tree = raw_tree(laptop, tmp_path / "tree", "../escaped")  # OUT/../escaped: a sibling of --out
    with pytest.raises(SystemExit, match=r"1/meta.json: field 'model_cat' must be a plain name.*'\.\./escaped'"):
        make_dataset.main(
            [
                "--split",
                "test_unseen",
                "--asset-root",
                str(tree),
                "--out",
                str(tmp_path / "out"),
                "--sequences-per-instance",
                "1",
                "--frames",
                "2",
                "--points",
                "64",
                "--camera-resolution",
                "64x48",
            ]
        )
    assert not (tmp_path / "escaped").exists()
    with pytest.raises(SystemExit):  # --record on that tree: one line of error, no traceback
        run_benchmark.main(
            [
                "--policy",
                "random-action",
                "--asset-root",
                str(tree),
                "--split",
                "test_unseen",
                "--episodes-per-category",
                "1",
                "--camera-resolution",
                "64x48",
                "--record",
                str(tmp_path / "rec"),
                "--out",
                str(tmp_path / "bench"),
            ]
        )
    err = capsys.readouterr().err
    assert "field 'model_cat' must be a plain name" in err and "Traceback" not in err
    assert not (tmp_path / "escaped").exists() and not (tmp_path / "rec").exists()
    with pytest.raises(ValueError, match="must be a plain name"):
        RecordEpisode.set_name(object.__new__(RecordEpisode), "../outside")
    with pytest.raises(ValueError, match="leads outside"):
        sequence_path(tmp_path / "out", "..", "1", 0)


def test_mesh_and_material_paths_outside_the_instance_are_errors_naming_the_urdf(laptop, tmp_path):
    (tmp_path / "outside").mkdir()
    shutil.copy(laptop / "textured_objs" / "original-0.obj", tmp_path / "outside" / "evil.obj")
    folder = tmp_path / "tree" / "1"
    shutil.copytree(laptop, folder)
    urdf = folder / "mobility.urdf"
    text = urdf.read_text()
    urdf.write_text(text.replace("textured_objs/original-0.obj", "../../outside/evil.obj", 1))
    with pytest.raises(ValueError, match=r"mobility.urdf: mesh file \.\./\.\./outside/evil.obj leads outside") as e:
        read_instance(folder)
    assert str(urdf) in str(e.value)
    report = validate_instance(replace(read_instance(laptop), folder=folder))  # read before the URDF changed
    assert not report.ok and any("leads outside" in p for p in report.problems), report.problems
    urdf.write_text(text)
    mesh = folder / "textured_objs" / "original-0.obj"
    mesh.write_text("mtllib ../../../outside/x.mtl\n" + mesh.read_text())
    with pytest.raises(ValueError, match=r"original-0.obj: material library \.\./\.\./\.\./outside/x.mtl leads out"):
        read_instance(folder)


def test_untextured_copies_go_to_a_private_folder(laptop, tmp_path):
    mesh = tmp_path / "m.obj"
    mesh.write_text("mtllib gone.mtl\nusemtl x\n" + (laptop / "textured_objs" / "original-0.obj").read_text())
    copy = untextured_copy(mesh)
    folder = copy.parent
    assert folder.parent == Path(tempfile.gettempdir()) and folder.name.startswith("articulated_goal_untextured_")
    assert folder.name != "articulated_goal_untextured" and stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert b"mtllib" not in copy.read_bytes() and untextured_copy(mesh) == copy  # made once per process


# --------------------------------------------------------------------------------- the asset digest pins contents
def test_the_asset_digest_pins_file_contents_not_just_instance_ids(laptop, tmp_path):
    tree = raw_tree(laptop, tmp_path / "a", "Laptop")
    digest = assets_digest(tree, ["train", "val", "test_seen"])
    assert assets_digest(shutil.copytree(tree, tmp_path / "elsewhere"), ["train", "val", "test_seen"]) == digest
    mesh = tree / "1" / "textured_objs" / "original-0.obj"
    mesh.write_text(mesh.read_text().replace("v ", "v 0.01 ", 1))  # same ids, same size class, other geometry
    changed = assets_digest(tree, ["train", "val", "test_seen"])
    assert changed != digest
    (tree / "1" / "object_meta_info.json").write_text(json.dumps({"scale": 0.5}))
    assert assets_digest(tree, ["train", "val", "test_seen"]) not in (digest, changed)


# ----------------------------------------------------------------------------------------- count flags of every CLI
def _mains():
    from articulated_goal.baselines import collect
    from articulated_goal.baselines.inverse import train as inverse_train
    from articulated_goal.eval.benchmark import run_perception
    from articulated_goal.transporter import train as transporter_train

    return {
        "transporter.train": (transporter_train.main, ["--data", "d", "--val-data", "v", "--out", "o"]),
        "make_dataset": (make_dataset.main, ["--split", "train", "--out", "o"]),
        "collect": (collect.main, ["--episodes", "1", "--out", "o"]),
        "inverse.train": (inverse_train.main, ["--data", "d", "--out", "o"]),
        "run_benchmark": (run_benchmark.main, ["--policy", "random-action"]),
        "run_perception": (run_perception.main, ["--detector", "random", "--split", "test_seen"]),
    }


@pytest.mark.parametrize(
    "tool, flag, value",
    [
        ("transporter.train", "--steps", "-1"),
        ("transporter.train", "--steps", "0"),
        ("transporter.train", "--batch-size", "0"),
        ("transporter.train", "--loader-workers", "-1"),
        ("make_dataset", "--workers", "0"),
        ("make_dataset", "--frames-per-sequence", "1"),
        ("collect", "--workers", "-1"),
        ("collect", "--episodes", "0"),
        ("inverse.train", "--steps", "0"),
        ("run_benchmark", "--workers", "0"),
        ("run_benchmark", "--episodes-per-category", "1000000000000"),
        ("run_perception", "--pairs-per-category", "0"),
    ],
)
def test_count_flags_refuse_nonpositive_and_absurd_values_in_one_line(tool, flag, value, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # whatever a tool would write lands here, and nothing may be written
    main, required = _mains()[tool]
    with pytest.raises(SystemExit) as exc:
        main([*required, flag, value])
    assert exc.value.code == 2  # argparse's usage error, before any work
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"argument {flag}: must be an integer from" in err and f"got {int(value):,}" in err
    assert not list(tmp_path.iterdir())
