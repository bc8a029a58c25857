"""Build, save and load the SB3 agent; every checkpoint problem is one clear error.

An SB3 zip stores the classes and spaces of its ``data`` entry as cloudpickle, which runs code when read, so a
checkpoint from elsewhere could run anything. :func:`load_agent` therefore never reads them: it builds the policy
the trainer builds (:func:`policy_spec`, the spaces the checkpoint's metadata names) and loads ``policy.pth`` with
``torch.load(weights_only=True)``; the JSON beside each pickled entry that shapes the network must describe that
policy, or the file is refused. ``trust=True`` (``--trust-checkpoint``) loads any zip with SB3's own loader instead.
"""

from __future__ import annotations

import importlib
import io
import json
import os
import re
import sys
import zipfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import gymnasium as gym
from articulated_goal.common.checkpoint import CheckpointError, check_archive, check_finite, check_members
from articulated_goal.common.limits import MAX_POINTS, check_count
from articulated_goal.envs.articulated_goal_env import observation_space as env_observation_space
from articulated_goal.envs.wrappers import NormalizedSuctionActions, normalized_action_space

ALGORITHM = "PPO"
NUM_POINTS = 512  # points per cloud the agent sees: the extractor's nearest-neighbour channel is O(N²)
TRAIN_RESOLUTION = (320, 240)  # training renders at a quarter of the benchmark's pixels; clouds are resampled anyway
LOG_STD_INIT = -0.5  # σ ≈ 0.6 of the [-1, 1] action range
EXTRACTOR_WIDTH = 128
# The entries of an SB3 zip's ``data`` that shape the policy network (checked against what policy_spec builds), and
# those that hold training state only (never read here); a pickled entry of neither kind is refused.
SHAPING = ("policy_class", "policy_kwargs", "observation_space", "action_space", "use_sde")
TRAINING_STATE = frozenset(
    {
        "_last_obs",
        "_last_episode_starts",
        "_last_original_obs",
        "ep_info_buffer",
        "ep_success_buffer",
        "rollout_buffer_class",
        "lr_schedule",
        "clip_range",
        "clip_range_vf",
        "action_noise",
    }
)
# Parts of that JSON that differ between two saves of the same policy: the pickle itself, docstrings, RNG states
# and the memory addresses in reprs.
_UNDESCRIPTIVE = frozenset({":serialized:", "__doc__", "_np_random"})
_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")
# Checkpoints saved before the articulated_goal namespace name this package's classes by their former top-level
# module (``baselines.sb3_agent.features``); they describe the same classes, and load for one more release.
_FORMER_MODULES = ("baselines.sb3_agent.features",)
_FORMER_CLASS = re.compile(r"(?<=<class ')(?=baselines\.)")
TRUST_HINT = "pass --trust-checkpoint to load it with SB3's unpickling loader if you trust the file"


def env_kwargs(obs_mode: str) -> dict:
    """The env settings the agent was trained with (and is evaluated with, except the camera resolution)."""
    if obs_mode == "pointcloud":
        return {"obs_mode": "pointcloud", "num_points": NUM_POINTS}
    if obs_mode == "state":
        return {"obs_mode": "state"}
    raise ValueError(f"unknown obs_mode {obs_mode!r}; valid: pointcloud, state")


def policy_spec(obs_mode: str) -> tuple[str, dict]:
    """The SB3 policy name and ``policy_kwargs`` the agent is trained with (and rebuilt from to load it)."""
    env_kwargs(obs_mode)  # refuses an unknown obs_mode
    kwargs: dict = {}
    if obs_mode == "pointcloud":
        from articulated_goal.baselines.sb3_agent.features import PointCloudPairExtractor

        kwargs = {
            "features_extractor_class": PointCloudPairExtractor,
            "features_extractor_kwargs": {"width": EXTRACTOR_WIDTH},
        }
    kwargs.update(net_arch=[128, 128], log_std_init=LOG_STD_INIT)
    return ("MultiInputPolicy" if obs_mode == "pointcloud" else "MlpPolicy"), kwargs


def make_train_env(
    obs_mode: str, split: str = "train", resolution: tuple[int, int] = TRAIN_RESOLUTION, point_source: str = "render"
) -> gym.Env:
    import articulated_goal.envs  # noqa: F401  (registers ArticulatedGoal-v0)

    env = gym.make(
        "ArticulatedGoal-v0",
        split=split,
        camera_resolution=resolution,
        point_source=point_source,
        **env_kwargs(obs_mode),
    )
    return NormalizedSuctionActions(env)


def save_agent(model, path: str | Path, meta: dict) -> None:
    """Atomic save: the SB3 zip plus our metadata (``articulated_goal.json`` inside the archive)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.zip")
    model.save(tmp)
    with zipfile.ZipFile(tmp, "a") as archive:
        archive.writestr("articulated_goal.json", json.dumps(meta, indent=1))
    os.replace(tmp, path)


def read_meta(path: str | Path) -> dict:
    """Our metadata of an SB3 checkpoint, after the sizes its zip archive and the ``.pth`` archives inside it declare
    are checked (``common.checkpoint.check_archive``): nothing is inflated past ``common/limits.py``, by this
    reader, the weights-only one or SB3's."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"SB3 checkpoint {path} does not exist (train one with `articulated-goal-train-sb3`, or pass --checkpoint)"
        )
    try:
        with zipfile.ZipFile(path) as archive:
            check_members(archive.infolist(), path)
            for name in archive.namelist():
                if name.endswith(".pth"):  # torch archives in the archive: checked before torch inflates them
                    check_archive(io.BytesIO(archive.read(name)), f"{path}: {name}")
            meta = json.loads(archive.read("articulated_goal.json"))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError) as exc:  # ValueError: bad JSON, not UTF-8
        raise CheckpointError(f"{path}: not an articulated-goal SB3 checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: articulated_goal.json holds a JSON {type(meta).__name__}, not an object")
    return meta


def load_agent(path: str | Path, observation_space: gym.Space | None = None, trust: bool = False):
    """The PPO policy (an SB3 ``ActorCriticPolicy``) of a checkpoint, read without unpickling anything unless
    ``trust`` (module docstring); ``CheckpointError`` if unreadable, not the trainer's policy, or trained on other
    observations than ``observation_space``."""
    meta = read_meta(path)
    if meta.get("algorithm") != ALGORITHM:
        raise CheckpointError(f"{path}: holds a {meta.get('algorithm')!r} agent, this code loads {ALGORITHM}")
    if trust:
        from stable_baselines3 import PPO

        try:
            with _former_module_names():
                policy = PPO.load(path, device="cpu").policy
        except Exception as exc:  # SB3 raises many types for a damaged archive
            raise CheckpointError(f"{path}: cannot load the PPO model ({type(exc).__name__}: {exc})") from exc
    else:
        policy = _load_policy_weights(Path(path), meta)
    if observation_space is not None and policy.observation_space != observation_space:
        raise CheckpointError(
            f"{path}: trained on observations {policy.observation_space}, but this env gives "
            f"{observation_space} (obs_mode / num_points differ)"
        )
    return policy


def _load_policy_weights(path: Path, meta: dict):
    """The trainer's policy for the checkpoint's observations, with the zip's ``policy.pth`` loaded into it."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import ConstantSchedule

    obs_mode = meta.get("obs_mode")
    if obs_mode not in ("pointcloud", "state"):
        raise CheckpointError(f"{path}: its metadata names obs_mode {obs_mode!r}; valid: pointcloud, state")
    stored = meta.get("env_kwargs", {})
    if not isinstance(stored, dict):
        raise CheckpointError(f"{path}: articulated_goal.json 'env_kwargs' must be an object, got {stored!r:.80}")
    settings = {**env_kwargs(obs_mode), **stored}
    try:  # the observation space is allocated at this size
        num_points = check_count(
            settings.get("num_points", NUM_POINTS), MAX_POINTS, f"{path}: articulated_goal.json 'env_kwargs.num_points'"
        )
    except ValueError as exc:
        raise CheckpointError(str(exc)) from None
    name, kwargs = policy_spec(obs_mode)
    expected: dict[str, Any] = {
        "policy_class": PPO.policy_aliases[name],
        "policy_kwargs": kwargs,
        "observation_space": env_observation_space(obs_mode, num_points),
        "action_space": normalized_action_space(),
        "use_sde": False,
    }
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
            weights = torch.load(io.BytesIO(archive.read("policy.pth")), map_location="cpu", weights_only=True)
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
        raise CheckpointError(f"{path}: not an SB3 checkpoint ({type(exc).__name__}: {exc})") from exc
    except Exception as exc:  # torch's weights-only unpickler refuses anything but tensors and plain containers
        raise CheckpointError(f"{path}: policy.pth holds more than weights ({type(exc).__name__}: {exc})") from exc
    if not isinstance(weights, dict):
        raise CheckpointError(f"{path}: policy.pth holds a {type(weights).__name__}, not a state_dict")
    check_finite(f"{path}: policy.pth", weights)
    _check_data(path, data, expected)
    policy = expected["policy_class"](
        expected["observation_space"], expected["action_space"], ConstantSchedule(0.0), use_sde=False, **kwargs
    )
    try:
        policy.load_state_dict(weights)
    except (RuntimeError, TypeError) as exc:
        first = str(exc).strip().splitlines()[0]
        raise CheckpointError(f"{path}: policy.pth does not fit the trainer's {name} ({first}); {TRUST_HINT}") from exc
    policy.set_training_mode(False)
    return policy


def _check_data(path: Path, data: dict, expected: dict) -> None:
    """Refuse a ``data`` entry whose JSON describes another policy than ``expected``, and any pickled entry that is
    neither one of those nor training state: either would need the pickle to be read."""
    from stable_baselines3.common.save_util import data_to_json

    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: its data entry is not a JSON object")
    described = json.loads(data_to_json(expected))
    for key in SHAPING:
        if _description(data.get(key)) != _description(described[key]):
            raise CheckpointError(
                f"{path}: data entry {key!r} describes another policy than the trainer's "
                f"({_description(data.get(key))!r:.200}); {TRUST_HINT}"
            )
    for key, value in data.items():
        if isinstance(value, dict) and ":serialized:" in value and key not in SHAPING and key not in TRAINING_STATE:
            raise CheckpointError(
                f"{path}: data entry {key!r} holds a pickled {value.get(':type:', 'object')} that "
                f"an SB3 PPO checkpoint does not have; {TRUST_HINT}"
            )


def _description(entry):
    """What the JSON of an SB3 ``data`` entry says of its object, without the parts that differ between saves
    (addresses, the former module names of this package's classes)."""
    if isinstance(entry, str):
        return _FORMER_CLASS.sub("articulated_goal.", _ADDRESS.sub("", entry))
    if isinstance(entry, list):
        return [_description(v) for v in entry]
    if not isinstance(entry, dict):
        return entry
    return {k: _description(v) for k, v in entry.items() if k not in _UNDESCRIPTIVE}


@contextmanager
def _former_module_names():
    """While SB3 unpickles a trusted checkpoint: its former module names (``_FORMER_MODULES``) resolve to this
    package's modules, and whatever held those names before is put back afterwards."""
    names = {}
    for former in _FORMER_MODULES:
        parts = former.split(".")
        for i in range(1, len(parts) + 1):
            names[".".join(parts[:i])] = importlib.import_module("articulated_goal." + ".".join(parts[:i]))
    saved = {name: sys.modules.get(name) for name in names}
    sys.modules.update(names)
    try:
        yield
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module
