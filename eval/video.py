"""Episode GIFs for debugging a policy: current and goal clouds, keypoints, suction point and drag arrow per step."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

KEYPOINT_COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink",
                    "tab:olive", "tab:cyan", "tab:gray")


class EpisodeRecorder:
    """Collects one frame per step; ``save`` writes the GIF."""

    def __init__(self, max_points: int = 1500):
        self.frames: list[np.ndarray] = []
        self.max_points = max_points

    def add(self, obs: dict, action: np.ndarray, info: dict, policy_state: dict | None) -> None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        rng = np.random.default_rng(0)
        cur = _subsample(np.asarray(obs["pointcloud"]), self.max_points, rng)
        goal = _subsample(np.asarray(obs["goal_pointcloud"]), self.max_points, rng)
        fig = plt.figure(figsize=(8, 4), dpi=80)
        for k, (title, cloud, key) in enumerate((("current", cur, "keypoints"), ("goal", goal, "goal_keypoints"))):
            ax = fig.add_subplot(1, 2, k + 1, projection="3d")
            ax.scatter(cloud[:, 0], cloud[:, 1], cloud[:, 2], s=0.5, c="0.6", depthshade=False)
            if policy_state is not None and key in policy_state and len(policy_state[key]):
                kps = np.asarray(policy_state[key])
                ax.scatter(kps[:, 0], kps[:, 1], kps[:, 2], s=40, depthshade=False,
                           c=[KEYPOINT_COLOURS[i % len(KEYPOINT_COLOURS)] for i in range(len(kps))])
            if k == 0:
                p, u = np.asarray(action[:3]), np.asarray(action[3:])
                ax.scatter(*p, s=60, c="k", marker="x")
                ax.quiver(*p, *u, color="k", linewidth=2)
            _equal_axes(ax, np.concatenate([cur, goal]))
            ax.set_title(title, fontsize=9)
            ax.view_init(elev=25, azim=-70)
            ax.set_axis_off()
        fig.suptitle(f"{info['category']} #{info['instance']}  step {info['step']}  "
                     f"norm. dist. {info['normalized_distance']:.2f}", fontsize=9)
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        plt.close(fig)
        from PIL import Image
        buf.seek(0)
        self.frames.append(np.asarray(Image.open(buf).convert("RGB")))

    def save(self, path: str | Path, fps: float = 2.0) -> Path:
        from PIL import Image
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        images = [Image.fromarray(f) for f in self.frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
        return path


def _subsample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return points if len(points) <= n else points[rng.choice(len(points), n, replace=False)]


def _equal_axes(ax, points: np.ndarray) -> None:
    centre = (points.max(axis=0) + points.min(axis=0)) / 2
    half = (points.max(axis=0) - points.min(axis=0)).max() / 2 + 0.05
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
