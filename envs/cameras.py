"""Three fixed depth cameras fused into one world-frame point cloud with per-point link labels.

Camera placement is the 3D Implicit Transporter's (docs/paper_notes.md §5.2): eyes at [0, −2, 2], [1.732, 1, 2] and
[−1.732, 1, 2], all looking at the origin with +z up, horizontal field of view 69.40° (UMPNet's camera). The ground is
removed with UMPNet's crop z > 0.005 m (and by segmentation: only object pixels are kept).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import sapien

from envs.scene import check_render_process

CAMERA_EYES = ((0.0, -2.0, 2.0), (1.732, 1.0, 2.0), (-1.732, 1.0, 2.0))
DEFAULT_CAMERA_RESOLUTION = (640, 480)  # UMPNet's; meets the 0.3 s step target on 2 cores (eval/bench_env.py)
HORIZONTAL_FOV_DEG = 69.40
NEAR, FAR = 0.01, 10.0
GROUND_CROP_Z = 0.005


@dataclass
class FusedCloud:
    """A full-resolution fused observation: points (K, 3) float32 and their link indices (K,) int32."""

    points: np.ndarray
    link_index: np.ndarray


def look_at_pose(eye, target=(0.0, 0.0, 0.0)) -> sapien.Pose:
    """SAPIEN camera pose (x forward, y left, z up) at ``eye`` looking at ``target``."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    forward = target - eye
    forward /= np.linalg.norm(forward)
    left = np.cross([0.0, 0.0, 1.0], forward)
    left /= np.linalg.norm(left)
    up = np.cross(forward, left)
    mat = np.eye(4)
    mat[:3, 0], mat[:3, 1], mat[:3, 2], mat[:3, 3] = forward, left, up, eye
    return sapien.Pose(mat)


class DepthCameraRig:
    """The three cameras of the benchmark, rendering position and segmentation images."""

    def __init__(self, scene: sapien.Scene, resolution: tuple[int, int], eyes=CAMERA_EYES):
        width, height = (int(v) for v in resolution)
        if width < 16 or height < 16:
            raise ValueError(f"camera_resolution must be at least 16x16, got {resolution}")
        self.scene = scene
        self.pid = os.getpid()  # the process whose render engine the cameras use
        # The shader pack is global render state that other SAPIEN users (ManiSkill's "minimal") change; the rig
        # needs the default pack's Position and Segmentation targets.
        sapien.render.set_camera_shader_dir("default")
        fovy = 2 * np.arctan(np.tan(np.deg2rad(HORIZONTAL_FOV_DEG) / 2) * height / width)
        self.cameras = []
        for k, eye in enumerate(eyes):
            cam = scene.add_camera(f"depth_{k}", width, height, float(fovy), NEAR, FAR)
            cam.entity.set_pose(look_at_pose(eye))
            self.cameras.append(cam)

    def capture(self, link_index_of_entity: dict[int, int]) -> FusedCloud:
        """Render all cameras and fuse the object's pixels into one world-frame cloud."""
        check_render_process(self.pid)
        self.scene.update_render()
        points, labels = [], []
        lookup_keys = np.fromiter(link_index_of_entity.keys(), dtype=np.int64)
        lookup_vals = np.fromiter(link_index_of_entity.values(), dtype=np.int64)
        for cam in self.cameras:
            cam.take_picture()
            position = cam.get_picture("Position")  # camera-frame xyz (OpenGL), w < 1 where geometry was hit
            entity = cam.get_picture("Segmentation")[..., 1].astype(np.int64)
            hit = position[..., 3] < 1.0
            hit &= np.isin(entity, lookup_keys)
            model = cam.get_model_matrix()
            xyz = position[..., :3][hit] @ model[:3, :3].T + model[:3, 3]
            ids = entity[hit]
            keep = xyz[:, 2] > GROUND_CROP_Z
            points.append(xyz[keep])
            labels.append(_map(ids[keep], lookup_keys, lookup_vals))
        return FusedCloud(np.concatenate(points).astype(np.float32), np.concatenate(labels).astype(np.int32))


def _map(ids: np.ndarray, keys: np.ndarray, values: np.ndarray) -> np.ndarray:
    order = np.argsort(keys)
    return values[order][np.searchsorted(keys[order], ids)]


def sample_points(cloud: FusedCloud, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` points of ``cloud`` (without replacement when it has enough)."""
    k = len(cloud.points)
    if k == 0:
        raise RuntimeError("the cameras see no point of the object")
    return rng.choice(k, size=n, replace=k < n)
