"""The random-interaction data of ``baselines.collect``, loaded for learning: one record per interaction.

Hindsight relabelling (Andrychowicz et al. 2017; docs/paper_notes.md §8.5): the cloud after an interaction is a goal
that the interaction reaches, so every interaction that moved a joint is a labelled (current, goal, action) example
for a goal-conditioned model. The episode's own (protocol) goal gives a second label per interaction: the reward,
the decrease of the normalized distance to it, which is negative when the drag went the wrong way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from articulated_goal.baselines.collect import read_episode
from articulated_goal.baselines.directions import fibonacci_sphere

MOVED_THRESHOLD = 0.01  # rad or m: Where2Act's "moved" (|Δq| > 0.01, docs/paper_notes.md §9.1)


@dataclass
class InteractionData:
    """Flat arrays over interactions; clouds are shared per episode (``clouds[episode][t]``)."""

    clouds: list[np.ndarray]  # per episode (T+1, N, 3)
    goal_clouds: list[np.ndarray]  # per episode (N, 3)
    episode: np.ndarray  # (K,) episode of each interaction
    step: np.ndarray  # (K,) step t: before = clouds[e][t], after = clouds[e][t+1]
    point_index: np.ndarray  # (K,) suction point, an index into the before cloud
    direction: np.ndarray  # (K, 3) unit drag direction
    length: np.ndarray  # (K,) commanded drag length, m
    reward: np.ndarray  # (K,) decrease of d/d0 toward the episode's goal
    moved: np.ndarray  # (K,) any joint moved by more than MOVED_THRESHOLD
    # per episode, for labels against other states than the goal (UMPNet's arrow of time); empty for data built
    # without joint values (synthetic tests)
    qpos: list[np.ndarray] = field(default_factory=list)  # (T+1, dof) joint values of every state
    goal_qpos: list[np.ndarray] = field(default_factory=list)  # (dof,)
    limits: list[np.ndarray] = field(default_factory=list)  # (dof, 2) lower, upper

    def __len__(self) -> int:
        return len(self.episode)

    def before(self, k: int) -> np.ndarray:
        return self.clouds[self.episode[k]][self.step[k]]

    def after(self, k: int) -> np.ndarray:
        return self.clouds[self.episode[k]][self.step[k] + 1]

    def goal(self, k: int) -> np.ndarray:
        return self.goal_clouds[self.episode[k]]


def load_interactions(folders: str | Path | Sequence[str | Path], max_episodes: int | None = None) -> InteractionData:
    """Every ``ep_*.npz`` of one or more collection folders (e.g. the bundled assets' and a PartNet-Mobility
    tree's), episodes numbered across them in order; a clear error for an empty folder or a damaged file."""
    folders = [folders] if isinstance(folders, (str, Path)) else list(folders)
    files = []
    for folder in folders:
        found = sorted(Path(folder).glob("ep_*.npz"))
        if not found:
            raise FileNotFoundError(
                f"{folder}: no ep_*.npz interaction files (collect them with "
                f"`articulated-goal-collect --out {folder} --episodes N`)"
            )
        files += found
    files = files[:max_episodes]
    directions = fibonacci_sphere()
    clouds, goals = [], []
    joints: dict[str, list[np.ndarray]] = {"qpos": [], "goal_qpos": [], "limits": []}
    cols: dict[str, list[np.ndarray]] = {
        k: [] for k in ("episode", "step", "point_index", "direction_index", "length", "reward", "moved")
    }
    for e, f in enumerate(files):
        d = read_episode(f)
        qpos = d["qpos"]
        n = len(d["point_index"])
        clouds.append(d["clouds"])
        goals.append(d["goal_cloud"])
        for key in joints:
            joints[key].append(d[key])
        for key in ("point_index", "direction_index", "length", "reward"):
            cols[key].append(d[key])
        cols["episode"].append(np.full(n, e))
        cols["step"].append(np.arange(n))
        cols["moved"].append(np.abs(np.diff(qpos, axis=0)).max(axis=1) > MOVED_THRESHOLD)
    arrays = {k: np.concatenate(v) for k, v in cols.items()}
    return InteractionData(
        clouds=clouds,
        goal_clouds=goals,
        episode=arrays["episode"],
        step=arrays["step"],
        point_index=arrays["point_index"],
        direction=directions[arrays["direction_index"]],
        length=arrays["length"],
        reward=arrays["reward"],
        moved=arrays["moved"],
        qpos=joints["qpos"],
        goal_qpos=joints["goal_qpos"],
        limits=joints["limits"],
    )


def drag_batch(
    data: InteractionData, indices: np.ndarray, current: list, goal: list, point: list
) -> dict[str, torch.Tensor]:
    """The tensors a drag-scoring baseline's batch shares: the resampled ``current`` and ``goal`` clouds, the row of
    the held ``point`` in each, and the interactions' drags (direction, length) and whether they moved a joint."""
    return {
        "current": torch.from_numpy(np.stack(current)),
        "goal": torch.from_numpy(np.stack(goal)),
        "point": torch.tensor(point),
        "direction": torch.from_numpy(data.direction[indices].astype(np.float32)),
        "length": torch.from_numpy(data.length[indices].astype(np.float32)),
        "moved": torch.from_numpy(data.moved[indices].astype(np.float32)),
    }
