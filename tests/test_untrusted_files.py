"""Files from elsewhere stay data: checkpoints run no code, asset metadata writes nothing outside its folder."""
import base64
import json
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.utils import set_random_seed

from baselines.sb3_agent.agent import load_agent
from common.checkpoint import CheckpointError
from common.resources import shipped_checkpoint
from envs.articulated_goal_env import observation_space
from eval import run_benchmark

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
    evil = rewrite_data(shipped_checkpoint("sb3_ppo_state.zip"), tmp_path / "evil.zip",
                        lambda d: d.update(evil={":type:": "<class 'function'>", ":serialized:": payload(marker)}))
    out = tmp_path / "run"
    with pytest.raises(SystemExit, match=r"unusable checkpoint: .*evil.zip: data entry 'evil' holds a pickled "
                                         r".*--trust-checkpoint") as exc:
        run_benchmark.main(["--policy", "sb3-state", "--checkpoint", str(evil), "--split", "test_unseen",
                            "--categories", "Door", "--episodes-per-category", "1", "--out", str(out)])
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
    other = rewrite_data(shipped_checkpoint("sb3_ppo_state.zip"), tmp_path / "wide.zip",
                         lambda d: d["policy_kwargs"].update(net_arch=[256, 256]))
    with pytest.raises(CheckpointError, match="data entry 'policy_kwargs' describes another policy.*--trust"):
        load_agent(other)


def test_an_sb3_checkpoint_of_the_wrong_kind_is_refused_before_the_run_folder(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(SystemExit, match=r"policy 'sb3-state': unusable checkpoint: .*sb3_ppo.zip: trained on "
                                         r"observations Dict") as exc:
        run_benchmark.main(["--policy", "sb3-state", "--checkpoint", str(shipped_checkpoint("sb3_ppo.zip")),
                            "--split", "test_unseen", "--categories", "Door", "--out", str(out)])
    assert "\n" not in str(exc.value.code) and not out.exists()
    with pytest.raises(SystemExit, match="--trust-checkpoint: policy 'oracle' reads no pickled checkpoint"):
        run_benchmark.main(["--policy", "oracle", "--trust-checkpoint", "--split", "test_unseen", "--out", str(out)])
