"""Record episodes of ``ArticulatedGoal-v0`` to files, and replay them (in the spirit of ManiSkill's ``RecordEpisode``).

    env = RecordEpisode(gym.make("ArticulatedGoal-v0", split="test_unseen", render_mode="rgb_array"), "records")
    ...                                   # reset / step as usual: each episode lands in records/episode_00000.npz
    info = replay_episode("records/episode_00000.npz")   # same spec, seed and actions -> same outcome, or an error

One compressed ``.npz`` per episode holds what imitation learning and replay need: the episode spec, the reset seed
and the env's ``gym.make`` arguments (JSON strings), ``obs`` (T+1 observations; ``obs/<key>`` for each key of a
point-cloud observation), ``actions`` (T, 6), ``rewards``, ``terminated``, ``truncated`` (T,), and ``info/<key>``
(T+1 values: the reset's info, then each step's). With ``render_mode="rgb_array"`` a video goes beside it, a GIF
(Pillow) or an mp4 (needs ``imageio-ffmpeg``, the ``video`` extra), of T+1 frames of ``env.render()`` drawn over by
``envs.frames``: frame k is the scene before step k + 1 with that step's suction point and drag, frame T the final
state (after the last step let the object settle; a GIF holds it longer), all with the goal cloud projected in green
and a caption (step, normalized distance, outcome). An episode is written when it ends, or when the next ``reset``
or ``close`` cuts it short; each file atomically.
Replay works because the env is deterministic given (spec, seed, actions): docs/design.md §3.1.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from articulated_goal.common.paths import plain_name
from articulated_goal.envs.frames import Drag, annotate_frame
from articulated_goal.envs.suction import clip_displacement

VIDEO_FORMATS = ("gif", "mp4")
FINAL_FRAME_HOLD = 3  # a GIF shows its final state this many frame times, so a looping video does not hide it


class RecordEpisode(gym.Wrapper):
    """Save every episode that runs through this wrapper to ``output_dir`` (module docstring for the file layout).

    ``save_video`` (default: whether the env renders ``rgb_array``) adds a GIF or mp4 of the annotated frames.
    Files are ``<name_prefix>_<n>`` with n counting episodes from 0, unless :meth:`set_name` names the next one;
    :meth:`skip_next` leaves the next one out (``eval/run_benchmark.py`` records the first N of each category).
    """

    def __init__(
        self,
        env: gym.Env,
        output_dir: str | Path,
        save_video: bool | None = None,
        video_format: str = "gif",
        fps: float | None = None,
        name_prefix: str = "episode",
    ):
        super().__init__(env)
        if video_format not in VIDEO_FORMATS:
            raise ValueError(f"unknown video_format {video_format!r}; valid: {', '.join(VIDEO_FORMATS)}")
        self.save_video = env.render_mode == "rgb_array" if save_video is None else bool(save_video)
        if self.save_video and env.render_mode != "rgb_array":
            raise ValueError("save_video needs an env made with render_mode='rgb_array'")
        if self.save_video and video_format == "mp4":
            import imageio_ffmpeg  # noqa: F401  (fail now, not at the end of the first episode)
        self.output_dir = Path(output_dir)
        self.output_dir.mkdir(parents=True, exist_ok=True)
        self.video_format, self.name_prefix = video_format, name_prefix
        self.fps = float(fps or env.metadata.get("render_fps", 2))
        self.episode_count = 0
        self._name: str | None = None
        self._skip = False  # the next episode is not recorded
        self._skipping = False  # the running one is not
        self._keypoints: tuple[np.ndarray, np.ndarray] | None = None
        self._episode: dict[str, Any] | None = None

    def set_name(self, name: str) -> None:
        """Name the files of the next episode (``<name>.npz``), e.g. by its benchmark key (a plain file name, so
        they land in the output folder)."""
        self._name = plain_name(name, "a recorded episode's name")

    def skip_next(self) -> None:
        """Run the next episode without recording it (it still counts in the file numbers)."""
        self._skip = True

    def discard(self) -> None:
        """Drop the episode in progress without writing it (one the benchmark protocol set aside)."""
        self._episode = None

    def mark_keypoints(self, keypoints, goal_keypoints) -> None:
        """Draw these corresponding keypoints (world, (m, 3) each: a keypoint policy's decision) on the frame of the
        next step: dots, and rings of the same colour at their goal positions."""
        self._keypoints = (
            np.asarray(keypoints, dtype=np.float64).reshape(-1, 3),
            np.asarray(goal_keypoints, dtype=np.float64).reshape(-1, 3),
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._flush()
        obs, info = self.env.reset(seed=seed, options=options)
        name = self._name or f"{self.name_prefix}_{self.episode_count:05d}"
        self._name, self._keypoints = None, None
        self._skipping, self._skip = self._skip, False
        self.episode_count += 1
        if self._skipping:
            return obs, info
        self._episode = {
            "name": name,
            "seed": seed,
            "spec": json.dumps(self._goal_env.episode_spec),
            "obs": [obs],
            "infos": [info],
            "actions": [],
            "rewards": [],
            "terminated": [],
            "truncated": [],
            "frames": [],
        }
        if self.save_video:
            self._episode["scene"] = self.env.render()  # the scene before the next step: its frame's picture
            self._episode["goal_pixels"] = self._visible(self._goal_env.goal_pointcloud)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._skipping:
            return obs, reward, terminated, truncated, info
        ep = self._episode
        if ep is None:
            raise RuntimeError("RecordEpisode: call reset() before step()")
        ep["actions"].append(np.asarray(action, dtype=np.float64))
        ep["obs"].append(obs)
        ep["infos"].append(info)
        ep["rewards"].append(float(reward))
        ep["terminated"].append(bool(terminated))
        ep["truncated"].append(bool(truncated))
        if self.save_video:
            ep["frames"].append(self._step_frame(ep, ep["actions"][-1], info))
            ep["scene"] = self.env.render()
        if terminated or truncated:
            self._flush()
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        self._flush()
        super().close()

    @property
    def _goal_env(self) -> Any:
        """The env under the wrappers: one of the suite's (``episode_spec``, ``goal_pointcloud``, ``render_pixels``),
        which Gymnasium's types know only as an Env."""
        return self.env.unwrapped

    def _visible(self, points: np.ndarray) -> np.ndarray:
        """The render pixels of the world ``points`` in front of the camera."""
        pixels, depth = self._goal_env.render_pixels(points)
        return pixels[depth > 0]

    def _step_frame(self, ep: dict, action: np.ndarray, info: dict) -> np.ndarray:
        """The frame of the step just taken: the scene before it, its drag, the distance it started from."""
        p = action[:3]
        (start, end), depth = self._goal_env.render_pixels(np.stack([p, p + clip_displacement(action[3:])]))
        before = ep["infos"][-2]
        keypoints = None
        if self._keypoints is not None:
            keypoints = tuple(self._goal_env.render_pixels(k)[0] for k in self._keypoints)
            self._keypoints = None
        caption = (
            f"{info['category']} | step {info['step']}/{info['max_steps']} | "
            f"d/d0 {before['normalized_distance']:.2f}" + ("" if info["attached"] else " | held nothing")
        )
        drag = Drag(start, end, bool(info["attached"])) if (depth > 0).all() else None
        return annotate_frame(ep["scene"], ep["goal_pixels"], caption, drag, keypoints)

    def _final_frame(self, ep: dict) -> np.ndarray:
        """The last frame: the scene after the last step (settled), and the outcome."""
        info = ep["infos"][-1]
        ended = bool(ep["actions"]) and (ep["terminated"][-1] or ep["truncated"][-1])
        outcome = "SUCCESS" if info["is_success"] else "failure" if ended else "stopped"
        caption = (
            f"{info['category']} | final, {info['step']} steps | d/d0 {info['normalized_distance']:.2f} | {outcome}"
        )
        return annotate_frame(ep["scene"], ep["goal_pixels"], caption)

    def _flush(self) -> None:
        """Write the episode in progress, if any (atomically: a killed run leaves no half file)."""
        ep, self._episode = self._episode, None
        if ep is None:
            return
        arrays: dict[str, Any] = {
            "spec": np.array(ep["spec"]),
            "seed": np.array(-1 if ep["seed"] is None else int(ep["seed"])),
            "env_kwargs": np.array(json.dumps(_make_kwargs(self.env))),
            "actions": np.array(ep["actions"], dtype=np.float64).reshape(-1, 6),
            "rewards": np.array(ep["rewards"], dtype=np.float64),
            "terminated": np.array(ep["terminated"]),
            "truncated": np.array(ep["truncated"]),
        }
        arrays.update(_stacked("obs", ep["obs"]))
        for key in ep["infos"][0]:
            arrays[f"info/{key}"] = np.array([info[key] for info in ep["infos"]])
        path = self.output_dir / f"{ep['name']}.npz"
        tmp = path.with_name(f".{path.stem}.tmp.npz")
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)
        if self.save_video:
            _write_video(
                self.output_dir / f"{ep['name']}.{self.video_format}", [*ep["frames"], self._final_frame(ep)], self.fps
            )


def _make_kwargs(env: gym.Env) -> dict:
    """The env's ``gym.make`` arguments (to rebuild it for a replay); empty for an env built without ``gym.make``."""
    spec = env.spec
    return {} if spec is None else {k: v for k, v in spec.kwargs.items() if k != "render_mode"}


def _stacked(prefix: str, observations: list) -> dict[str, np.ndarray]:
    if isinstance(observations[0], dict):
        return {f"{prefix}/{k}": np.stack([o[k] for o in observations]) for k in observations[0]}
    return {prefix: np.stack(observations)}


def _write_video(path: Path, frames: list[np.ndarray], fps: float) -> None:
    import imageio.v3 as iio

    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    if path.suffix == ".gif":
        durations = [1000.0 / fps] * (len(frames) - 1) + [FINAL_FRAME_HOLD * 1000.0 / fps]
        iio.imwrite(tmp, np.stack(frames), duration=durations, loop=0)
    else:
        iio.imwrite(tmp, np.stack(frames), fps=fps)
    os.replace(tmp, path)


@dataclass
class RecordedEpisode:
    """One episode file read back: the arrays of the module docstring, the JSON strings parsed."""

    spec: dict
    seed: int | None
    env_kwargs: dict
    actions: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    observations: dict[str, np.ndarray] | np.ndarray
    infos: dict[str, np.ndarray]


def load_episode(path: str | Path) -> RecordedEpisode:
    """Read an episode written by :class:`RecordEpisode`."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    seed = int(arrays["seed"])
    obs = arrays["obs"] if "obs" in arrays else {k[4:]: v for k, v in arrays.items() if k.startswith("obs/")}
    return RecordedEpisode(
        json.loads(str(arrays["spec"])),
        None if seed < 0 else seed,
        json.loads(str(arrays["env_kwargs"])),
        arrays["actions"],
        arrays["rewards"],
        arrays["terminated"],
        arrays["truncated"],
        obs,
        {k[5:]: v for k, v in arrays.items() if k.startswith("info/")},
    )


class ReplayMismatch(AssertionError):
    """A replayed episode did not end as the recorded one did."""


REPLAY_CHECKED = ("success", "normalized_distance", "step")  # the outcome a replay must reproduce


def replay_episode(episode: str | Path | RecordedEpisode, env: gym.Env | None = None) -> dict:
    """Replay a recorded episode: ``reset(seed, options={"episode": spec})``, then the recorded actions. Returns the
    last info; raises :class:`ReplayMismatch` if its success, normalized distance or step count differ from the
    recording's. ``env`` defaults to a new ``ArticulatedGoal-v0`` made with the recorded arguments."""
    ep = episode if isinstance(episode, RecordedEpisode) else load_episode(episode)
    own = env is None
    if env is None:
        import articulated_goal.envs  # noqa: F401  (registers ArticulatedGoal-v0)

        env = gym.make("ArticulatedGoal-v0", **ep.env_kwargs)
    try:
        _, info = env.reset(seed=ep.seed, options={"episode": ep.spec})
        for action in ep.actions:
            _, _, _, _, info = env.step(action)
    finally:
        if own:
            env.close()
    recorded = {k: ep.infos[k][-1].item() for k in REPLAY_CHECKED}
    replayed = {k: info[k] for k in REPLAY_CHECKED}
    if not all(np.isclose(recorded[k], replayed[k], rtol=0, atol=1e-6) for k in REPLAY_CHECKED):
        raise ReplayMismatch(f"replay ended with {replayed}, the recording with {recorded}")
    return info
