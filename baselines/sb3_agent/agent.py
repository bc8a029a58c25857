"""Build, save and load the SB3 agent; every checkpoint problem is one clear error."""
from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import gymnasium as gym

from common.checkpoint import CheckpointError
from envs.wrappers import NormalizedSuctionActions

ALGORITHM = "PPO"
NUM_POINTS = 512  # points per cloud the agent sees: the extractor's nearest-neighbour channel is O(N²)
TRAIN_RESOLUTION = (320, 240)  # training renders at a quarter of the benchmark's pixels; clouds are resampled anyway


def env_kwargs(obs_mode: str) -> dict:
    """The env settings the agent was trained with (and is evaluated with, except the camera resolution)."""
    if obs_mode == "pointcloud":
        return {"obs_mode": "pointcloud", "num_points": NUM_POINTS}
    if obs_mode == "state":
        return {"obs_mode": "state"}
    raise ValueError(f"unknown obs_mode {obs_mode!r}; valid: pointcloud, state")


def make_train_env(obs_mode: str, split: str = "train", resolution: tuple[int, int] = TRAIN_RESOLUTION) -> gym.Env:
    import envs  # noqa: F401  (registers ArticulatedGoal-v0)
    env = gym.make("ArticulatedGoal-v0", split=split, camera_resolution=resolution, **env_kwargs(obs_mode))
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
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"SB3 checkpoint {path} does not exist (train one with "
                                f"`python -m baselines.sb3_agent.train`, or pass --checkpoint)")
    try:
        with zipfile.ZipFile(path) as archive:
            return json.loads(archive.read("articulated_goal.json"))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, OSError) as exc:
        raise CheckpointError(f"{path}: not an articulated-goal SB3 checkpoint ({type(exc).__name__}: {exc})") from exc


def load_agent(path: str | Path, observation_space: gym.Space | None = None):
    """The PPO model of a checkpoint; ``CheckpointError`` if unreadable or trained on other observations."""
    from stable_baselines3 import PPO
    meta = read_meta(path)
    if meta.get("algorithm") != ALGORITHM:
        raise CheckpointError(f"{path}: holds a {meta.get('algorithm')!r} agent, this code loads {ALGORITHM}")
    try:
        model = PPO.load(path, device="cpu")
    except Exception as exc:  # SB3 raises many types for a damaged archive
        raise CheckpointError(f"{path}: cannot load the PPO model ({type(exc).__name__}: {exc})") from exc
    if observation_space is not None and model.observation_space != observation_space:
        raise CheckpointError(f"{path}: trained on observations {model.observation_space}, but this env gives "
                              f"{observation_space} (obs_mode / num_points differ)")
    return model
