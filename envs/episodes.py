"""Episode specs and the UMPNet manipulation protocol that samples them (docs/paper_notes.md §8.1, §8.2).

An episode is a JSON-able :class:`EpisodeSpec`. Sampling, given the object's joint limits:
- the target joint is uniform among the movable joints;
- the goal is at its upper limit or at lower + 0.1·range (UMPNet's test pickles: 1001 vs 1198 of 2199 episodes);
- the start lies in the opposite half, 0.45–0.9 of the range from the goal (measured range of the pickles);
- every other joint takes UMPNet's initial-value rule (15% lower + 0.1·range, 15% upper, 70% uniform) and has the
  same value in start and goal;
- the object gets a uniform yaw in ±45°.
"""
from __future__ import annotations

import json
import zlib
from dataclasses import asdict, dataclass

import numpy as np

YAW_RANGE = np.deg2rad(45.0)
GOAL_AT_UPPER_PROB = 0.5
GOAL_LOW_FRACTION = 0.1  # goal "closed" end: lower + 0.1·range (UMPNet's "not fully closed" hack)
START_DISTANCE_FRACTION = (0.45, 0.9)
OTHER_JOINT_RULE = (0.15, 0.15)  # P(lower + 0.1·range), P(upper); otherwise uniform
SPEC_VERSION = 1


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that defines an episode; ``reset(options={"episode": spec})`` replays it exactly."""

    category: str
    instance: str
    yaw: float
    target_joint: int
    qpos_start: tuple[float, ...]
    qpos_goal: tuple[float, ...]
    version: int = SPEC_VERSION

    def to_dict(self) -> dict:
        d = asdict(self)
        d["qpos_start"], d["qpos_goal"] = list(self.qpos_start), list(self.qpos_goal)
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, d: "dict | EpisodeSpec") -> "EpisodeSpec":
        if isinstance(d, EpisodeSpec):
            return d
        if isinstance(d, str):
            d = json.loads(d)
        missing = [k for k in ("category", "instance", "yaw", "target_joint", "qpos_start", "qpos_goal")
                   if k not in d]
        if missing:
            raise ValueError(f"episode spec is missing {missing}")
        if int(d.get("version", SPEC_VERSION)) != SPEC_VERSION:
            raise ValueError(f"episode spec version {d['version']} is not supported (expected {SPEC_VERSION})")
        start = tuple(float(v) for v in d["qpos_start"])
        goal = tuple(float(v) for v in d["qpos_goal"])
        if len(start) != len(goal):
            raise ValueError(f"episode spec: qpos_start has {len(start)} values, qpos_goal {len(goal)}")
        if not all(np.isfinite(start + goal)) or not np.isfinite(float(d["yaw"])):
            raise ValueError("episode spec holds a non-finite number")
        return cls(str(d["category"]), str(d["instance"]), float(d["yaw"]), int(d["target_joint"]), start, goal)


def sample_initial_qpos(rng: np.random.Generator, limits: np.ndarray, movable: list[int]) -> np.ndarray:
    """UMPNet's initial-value rule for every movable joint (others at their lower limit); also used by the
    perception data (``transporter.make_dataset``) for the joints that are not swept."""
    limits = np.asarray(limits, dtype=float)
    lo, hi = limits[:, 0], limits[:, 1]
    qpos = lo.copy()
    for j in movable:
        r = rng.random()
        if r < OTHER_JOINT_RULE[0]:
            qpos[j] = lo[j] + GOAL_LOW_FRACTION * (hi[j] - lo[j])
        elif r < OTHER_JOINT_RULE[0] + OTHER_JOINT_RULE[1]:
            qpos[j] = hi[j]
        else:
            qpos[j] = rng.uniform(lo[j], hi[j])
    return qpos


def sample_joint_values(rng: np.random.Generator, limits: np.ndarray, movable: list[int]
                        ) -> tuple[int, np.ndarray, np.ndarray]:
    """(target joint, start qpos, goal qpos) per the protocol above."""
    limits = np.asarray(limits, dtype=float)
    lo, hi = limits[:, 0], limits[:, 1]
    span = hi - lo
    qpos = sample_initial_qpos(rng, limits, movable)
    target = int(movable[rng.integers(len(movable))])
    frac = rng.uniform(*START_DISTANCE_FRACTION)
    goal, start = qpos.copy(), qpos.copy()
    if rng.random() < GOAL_AT_UPPER_PROB:
        goal[target] = hi[target]
        start[target] = hi[target] - frac * span[target]
    else:
        goal[target] = lo[target] + GOAL_LOW_FRACTION * span[target]
        start[target] = goal[target] + frac * span[target]
    return target, start, goal


def sample_yaw(rng: np.random.Generator) -> float:
    return float(rng.uniform(-YAW_RANGE, YAW_RANGE))


def benchmark_seed(split: str, category: str, index: int, base_seed: int = 0) -> int:
    """The seed of benchmark episode ``index`` of (split, category): fixed, independent of how many are drawn."""
    return zlib.crc32(f"{base_seed}/{split}/{category}/{int(index)}".encode())
