"""Bounded by construction: every size read from a file meets its bound (common/limits.py) before it is allocated."""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch
from articulated_goal.baselines.inverse.model import InverseModel
from articulated_goal.baselines.sb3_agent.agent import load_agent
from articulated_goal.common import checkpoint as checkpoint_module
from articulated_goal.common.checkpoint import CheckpointError
from articulated_goal.common.limits import MAX_CHECKPOINT_MEMBER_BYTES, MiB
from articulated_goal.common.resources import shipped_checkpoint
from articulated_goal.transporter.checkpoint import load_model

BOMB_BYTES = MAX_CHECKPOINT_MEMBER_BYTES + 16 * MiB  # past the member limit; deflated zeros, about 80 KiB on disk


def rezip(source: Path, dest: Path, replace: dict) -> Path:
    """A copy of the zip ``source`` whose members named in ``replace`` hold what it gives: bytes, or an int, that many
    zero bytes streamed in deflated (a zip bomb that this process never holds)."""
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(dest, "w") as out:
        for item in src.infolist():
            if item.filename not in replace:
                out.writestr(item, src.read(item))
            elif isinstance(replace[item.filename], bytes):
                out.writestr(item.filename, replace[item.filename], zipfile.ZIP_DEFLATED)
            else:
                info = zipfile.ZipInfo(item.filename)
                info.compress_type = zipfile.ZIP_DEFLATED
                with out.open(info, "w", force_zip64=True) as f:
                    for _ in range(replace[item.filename] // MiB):
                        f.write(bytes(MiB))
    return dest


def storage_member(path: Path) -> str:
    """The name of the first tensor storage (``<archive>/data/<n>``) of a torch zip checkpoint."""
    return next(n for n in zipfile.ZipFile(path).namelist() if "/data/" in n)


def sb3_bomb(tmp_path: Path, member: str) -> Path:
    return rezip(shipped_checkpoint("sb3_ppo_state.zip"), tmp_path / f"bomb-{member}.zip", {member: BOMB_BYTES})


def pt_bomb(tmp_path: Path) -> Path:
    source = shipped_checkpoint("transporter_cpu.pt")
    return rezip(source, tmp_path / "bomb.pt", {storage_member(source): BOMB_BYTES})


@pytest.mark.parametrize("member", ["articulated_goal.json", "policy.pth", "data"])
def test_an_sb3_zip_bomb_is_refused_by_member_name_before_inflating(tmp_path, member):
    with pytest.raises(
        CheckpointError,
        match=rf"bomb-{member}.zip: member '{member}' inflates to 80 MiB, past the "
        rf"limit of 64 MiB per member",
    ):
        load_agent(sb3_bomb(tmp_path, member))


def test_a_bomb_inside_the_policy_pth_of_an_sb3_zip_is_refused(tmp_path):
    source = shipped_checkpoint("sb3_ppo_state.zip")
    inner = tmp_path / "policy.pth"
    inner.write_bytes(zipfile.ZipFile(source).read("policy.pth"))
    bomb = rezip(inner, tmp_path / "inner-bomb.pth", {storage_member(inner): BOMB_BYTES})
    outer = rezip(source, tmp_path / "outer.zip", {"policy.pth": bomb.read_bytes()})
    with pytest.raises(CheckpointError, match=r"outer.zip: policy.pth: member '.*/data/\d+' inflates to 80 MiB"):
        load_agent(outer, trust=True)  # SB3's own loader is covered too


def test_a_pt_bomb_is_refused_by_storage_name_before_inflating(tmp_path):
    with pytest.raises(CheckpointError, match=r"bomb.pt: member '.*/data/\d+' inflates to 80 MiB, past the limit"):
        load_model(pt_bomb(tmp_path))


def test_a_checkpoint_past_the_total_limit_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(checkpoint_module, "MAX_CHECKPOINT_TOTAL_BYTES", 2 * MiB)  # the shipped file is 2.35 MiB
    with pytest.raises(
        CheckpointError,
        match=r"transporter_cpu.pt: its 230 members inflate to 2 MiB, past the "
        r"limit of 2 MiB per checkpoint",
    ):
        load_model(shipped_checkpoint("transporter_cpu.pt"))


def test_every_shipped_checkpoint_fits_the_limits_with_room_to_spare():
    for path in shipped_checkpoint("sb3_ppo.zip").parent.iterdir():
        members = zipfile.ZipFile(path).infolist()
        assert max(m.file_size for m in members) * 50 < MAX_CHECKPOINT_MEMBER_BYTES
        assert sum(m.file_size for m in members) * 200 < checkpoint_module.MAX_CHECKPOINT_TOTAL_BYTES


# The peak memory of a refused bomb, in a process of its own (this one's peak is whatever earlier tests reached).
RSS_PROBE = """
import json, resource, sys
import stable_baselines3, torch  # imported before the first reading: they are not what is measured
from articulated_goal.baselines.sb3_agent.agent import load_agent
from articulated_goal.common.checkpoint import CheckpointError
from articulated_goal.transporter.checkpoint import load_model
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
try:
    (load_model if sys.argv[1].endswith(".pt") else load_agent)(sys.argv[1])
    error = None
except CheckpointError as exc:
    error = str(exc)
grew = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
print(json.dumps({"error": error, "grew_mib": grew}))
"""


@pytest.mark.parametrize("kind", ["sb3", "pt"])
def test_a_refused_bomb_takes_no_memory(tmp_path, kind):
    bomb = sb3_bomb(tmp_path, "articulated_goal.json") if kind == "sb3" else pt_bomb(tmp_path)
    out = subprocess.run([sys.executable, "-c", RSS_PROBE, str(bomb)], capture_output=True, text=True, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["error"] and "inflates to 80 MiB" in result["error"]
    assert result["grew_mib"] < 16, result  # inflating it would take 80 MiB and more


# ------------------------------------------------------------------------------------------ sizes in checkpoints
def rewrite_torch(source: Path, dest: Path, edit) -> Path:
    payload = torch.load(source, weights_only=True)
    edit(payload)
    torch.save(payload, dest)
    return dest


# Values just past the bounds where the code before them would allocate what they say (num_keypoints = 10^9 did).
@pytest.mark.parametrize(
    "key, value", [("grid", 4096), ("num_keypoints", 257), ("point_blocks", 33), ("feat_dim", 0), ("grid", 16.0)]
)
def test_transporter_sizes_past_their_bounds_are_refused_at_load(tmp_path, key, value):
    bad = rewrite_torch(
        shipped_checkpoint("transporter_cpu.pt"),
        tmp_path / "big.pt",
        lambda p: p["config"]["model"].update({key: value}),
    )
    with pytest.raises(
        CheckpointError,
        match=rf"big.pt: incompatible config \(config 'model.{key}' must be an "
        rf"integer in \[1, \d+\], got {value!r}",
    ):
        load_model(bad)


def test_transporter_point_counts_past_their_bound_are_refused_at_load(tmp_path):
    bad = rewrite_torch(
        shipped_checkpoint("transporter_cpu.pt"),
        tmp_path / "many.pt",
        lambda p: p["config"]["data"].update(num_points=10**8),
    )
    with pytest.raises(CheckpointError, match=r"many.pt: incompatible config \(config 'data.num_points' must be"):
        load_model(bad)


def test_pair_model_sizes_past_their_bounds_are_refused_at_load(tmp_path):
    bad = rewrite_torch(
        shipped_checkpoint("inverse.pt"), tmp_path / "inverse.pt", lambda p: p["config"].update(num_points=10**11)
    )
    with pytest.raises(
        CheckpointError,
        match=r"inverse.pt: incompatible config \(config 'num_points' must be an "
        r"integer in \[1, 65536\], got 100000000000",
    ):
        InverseModel.load(bad)


def test_nan_weights_are_refused_naming_the_file_and_the_tensor(tmp_path):
    def poison(payload):
        name = next(iter(payload["model"]))
        payload["model"][name] = payload["model"][name] * float("nan")

    bad = rewrite_torch(shipped_checkpoint("transporter_cpu.pt"), tmp_path / "nan.pt", poison)
    with pytest.raises(CheckpointError, match=r"nan.pt: weight '.+' holds NaN or infinite values"):
        load_model(bad)
    source = shipped_checkpoint("sb3_ppo_state.zip")
    with zipfile.ZipFile(source) as archive, archive.open("policy.pth") as f:
        weights = torch.load(f, weights_only=True)
    weights[next(iter(weights))][0] = float("inf")
    pth = tmp_path / "policy.pth"
    torch.save(weights, pth)
    with pytest.raises(CheckpointError, match=r"nan.zip: policy.pth: weight '.+' holds NaN or infinite values"):
        load_agent(rezip(source, tmp_path / "nan.zip", {"policy.pth": pth.read_bytes()}))


def sb3_with_meta(tmp_path: Path, meta) -> Path:
    source = shipped_checkpoint("sb3_ppo.zip")
    return rezip(source, tmp_path / "meta.zip", {"articulated_goal.json": json.dumps(meta).encode()})


def test_sb3_metadata_that_is_not_an_object_or_sizes_past_their_bound_are_one_line(tmp_path):
    with pytest.raises(CheckpointError, match=r"meta.zip: articulated_goal.json holds a JSON list, not an object"):
        load_agent(sb3_with_meta(tmp_path, ["PPO"]))
    meta = json.loads(zipfile.ZipFile(shipped_checkpoint("sb3_ppo.zip")).read("articulated_goal.json"))
    meta["env_kwargs"]["num_points"] = 2**16 + 1  # 10^11 asked the allocator for 1.1 TiB
    with pytest.raises(
        CheckpointError,
        match=r"meta.zip: articulated_goal.json 'env_kwargs.num_points' must be an "
        r"integer in \[1, 65536\], got 65537",
    ):
        load_agent(sb3_with_meta(tmp_path, meta))
    with pytest.raises(CheckpointError, match=r"meta.zip: not an articulated-goal SB3 checkpoint \(UnicodeDecodeError"):
        load_agent(
            rezip(
                shipped_checkpoint("sb3_ppo.zip"),
                tmp_path / "meta.zip",
                {"articulated_goal.json": b'{"algorithm": "\xff"}'},
            )
        )
