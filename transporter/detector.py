"""The trained Transporter as a ``KeypointDetector`` (docs/design.md §3.5): world-frame clouds in, world keypoints out.

``detect(pc_a, pc_b)`` resamples both clouds to the model's N₁ points with a fixed seed, normalizes them by their
joint bounding box (docs/paper_notes.md §1.2), runs the keypoint pass and maps the keypoints back to the world. It
is a pure
function of its inputs: the same pair always gives the same keypoints, and translating or scaling both clouds
translates or scales the keypoints (up to float rounding). With ground-truth part masks (the paper's "w/ mask"
setting for its baselines), only the masked points are given to the network, so every keypoint lies on the part.

Test-time views (``yaw_views``, ``transporter.views``): the pair is also shown turned about the vertical through its
centre, in one batched pass; each view's keypoints are turned back and the views averaged row by row.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from articulated_goal.common.resources import checkpoint_path
from articulated_goal.transporter.checkpoint import CheckpointSettings, checkpoint_settings, load_model
from articulated_goal.transporter.config import TransporterConfig
from articulated_goal.transporter.model import Transporter
from articulated_goal.transporter.normalize import keypoints_to_world, resample_indices, shared_frame, to_normalized
from articulated_goal.transporter.views import (
    DEFAULT_YAW_VIEWS,
    average_views,
    check_yaw_views,
    turn,
    turn_back,
    yaw_turn,
)

SHIPPED_CHECKPOINT = "transporter_cpu.pt"  # in the package data (common.resources)


class TransporterDetector:
    """m corresponding keypoints of two world-frame clouds; rows i of ``kp_a`` and ``kp_b`` correspond.

    A ``KeypointDetector`` (``policies.base``): deterministic, its input resampling seeded once at construction.
    """

    needs_ground_truth = False

    def __init__(
        self,
        model: Transporter,
        config: TransporterConfig,
        num_points: int | None = None,
        device: str | torch.device = "cpu",
        seed: int = 0,
        meta: dict | None = None,
        yaw_views: tuple[float, ...] = DEFAULT_YAW_VIEWS,
    ):
        self.model = model.to(device).eval()
        self.yaw_views = check_yaw_views(yaw_views)
        self.config = config
        self.num_points = num_points or config.data.num_points
        self.device = torch.device(device)
        self.resample_seed = seed
        self.meta = meta or {}
        self.path: Path | None = None  # the checkpoint file, when loaded from one

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path | None = None,
        device: str | torch.device | None = None,
        num_points: int | None = None,
        seed: int = 0,
        yaw_views: tuple[float, ...] = DEFAULT_YAW_VIEWS,
    ) -> TransporterDetector:
        """Load a checkpoint written by ``transporter.train`` (default: the shipped one); ``FileNotFoundError`` if
        there is none, ``CheckpointError`` if it is unusable."""
        path = checkpoint_path(path, SHIPPED_CHECKPOINT)
        if not path.is_file():
            raise FileNotFoundError(
                f"Transporter checkpoint {path} does not exist (train one with "
                f"`articulated-goal-train-transporter`, or pass --checkpoint)"
            )
        model, config, meta = load_model(path)
        device = device or ("cuda" if torch.cuda.is_available() else "cpu")
        detector = cls(model, config, num_points=num_points, device=device, seed=seed, meta=meta, yaw_views=yaw_views)
        detector.path = path
        return detector

    @property
    def num_keypoints(self) -> int:
        return self.config.model.num_keypoints

    @property
    def settings(self) -> CheckpointSettings:
        """Preset, keypoint count and training resolution of the checkpoint."""
        return checkpoint_settings(self.config, self.meta)

    def seed(self, seed: int) -> None:
        """Nothing to reseed: the same pair always gives the same keypoints (the resampling seed is fixed)."""

    def detect(
        self, pc_a: np.ndarray, pc_b: np.ndarray, mask_a: np.ndarray | None = None, mask_b: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """pc_a (N, 3), pc_b (M, 3) world metres [, boolean part masks] -> kp_a, kp_b (m, 3) float64 world metres."""
        clouds = []
        for name, pc, mask in (("pc_a", pc_a, mask_a), ("pc_b", pc_b, mask_b)):
            pc = np.asarray(pc, dtype=np.float64)
            if pc.ndim != 2 or pc.shape[1] != 3 or len(pc) == 0 or not np.isfinite(pc).all():
                raise ValueError(f"{name} must be a non-empty, finite (N, 3) array, got shape {pc.shape}")
            if mask is not None:
                mask = np.asarray(mask)
                if mask.dtype != bool or mask.shape != (len(pc),):
                    raise ValueError(
                        f"mask of {name} must be boolean of shape ({len(pc)},), got {mask.dtype} {mask.shape}"
                    )
                if not mask.any():
                    return np.zeros((0, 3)), np.zeros((0, 3))
                pc = pc[mask]
            clouds.append(pc)
        rng = np.random.default_rng(self.resample_seed)
        picked = [pc[resample_indices(len(pc), self.num_points, rng)] for pc in clouds]
        pivot, _ = shared_frame(picked)
        views: tuple[list[np.ndarray], list[np.ndarray]] = ([], [])
        frames = []
        for yaw in self.yaw_views:
            rotation = yaw_turn(yaw)
            shown = [turn(pc, rotation, pivot) for pc in picked]
            center, scale = shared_frame(shown)
            for view_batch, pc in zip(views, shown):
                view_batch.append(to_normalized(pc, center, scale))
            frames.append((rotation, center, scale))
        batch = [torch.from_numpy(np.stack(v)).to(self.device) for v in views]
        with torch.inference_mode():
            kp_a, kp_b = (kp.cpu().numpy() for kp in self.model.keypoints(*batch))
        world_a, world_b = (
            average_views(
                [
                    turn_back(keypoints_to_world(kp[v], center, scale), rotation, pivot)
                    for v, (rotation, center, scale) in enumerate(frames)
                ]
            )
            for kp in (kp_a, kp_b)
        )
        return world_a, world_b
