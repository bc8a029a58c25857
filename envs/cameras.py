"""Three fixed depth cameras fused into one world-frame point cloud with per-point link labels.

Camera placement is the 3D Implicit Transporter's (docs/paper_notes.md §5.2): eyes at [0, −2, 2], [1.732, 1, 2] and
[−1.732, 1, 2], all looking at the origin with +z up, horizontal field of view 69.40° (UMPNet's camera). The ground is
removed with UMPNet's crop z > 0.005 m (and by segmentation: only object pixels are kept).

The cameras render with the suite's own shader pack (``envs/shaders/depth_segmentation``): one geometry pass that
writes camera-frame positions and segmentation ids, nothing else. SAPIEN's default pack also shades, lights and
composites every frame, 79% of a capture's time on the CPU renderer (``eval/speed/bench_env.py --profile``); the
positions and ids are bit for bit the default pack's (docs/design.md §3.1, "Cameras").
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sapien
from articulated_goal.envs.scene import check_render_process

CAMERA_EYES = ((0.0, -2.0, 2.0), (1.732, 1.0, 2.0), (-1.732, 1.0, 2.0))
DEFAULT_CAMERA_RESOLUTION = (640, 480)  # UMPNet's
HORIZONTAL_FOV_DEG = 69.40
NEAR, FAR = 0.01, 10.0
GROUND_CROP_Z = 0.005
DEPTH_SHADER_DIR = Path(__file__).resolve().parent / "shaders" / "depth_segmentation"
COLOR_SHADER_DIR = "default"  # SAPIEN's pack: lit colour images (videos, render_mode="rgb_array")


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


def vertical_fov(resolution: tuple[int, int]) -> float:
    """The cameras' vertical field of view (rad) at ``resolution``: UMPNet's horizontal one over its aspect."""
    width, height = (int(v) for v in resolution)
    return float(2 * np.arctan(np.tan(np.deg2rad(HORIZONTAL_FOV_DEG) / 2) * height / width))


def above_ground(points: np.ndarray) -> np.ndarray:
    """Which of world ``points`` (n, 3) survive UMPNet's ground crop (z > ``GROUND_CROP_Z``): every observation
    cloud's, rendered or sampled from the meshes (``envs/mesh_points.py``)."""
    return points[:, 2] > GROUND_CROP_Z


def world_to_pixel(camera: sapien.render.RenderCameraComponent, points) -> tuple[np.ndarray, np.ndarray]:
    """Where world ``points`` (n, 3) fall in ``camera``'s image: pixel coordinates (n, 2) as (x right, y down), pixel
    (row r, column c) covering [c, c + 1) × [r, r + 1), and depths (n,) along the view axis (≤ 0: behind the camera).

    From SAPIEN's own matrices (OpenCV convention): the extrinsic takes world to camera coordinates, the intrinsic
    camera coordinates to pixels. Overlays on ``render()`` frames use it (``envs/frames.py``).
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    extrinsic = camera.get_extrinsic_matrix()
    in_camera = pts @ extrinsic[:3, :3].T + extrinsic[:3, 3]
    depth = in_camera[:, 2]
    pixel = in_camera @ camera.get_intrinsic_matrix().T
    with np.errstate(divide="ignore", invalid="ignore"):
        return pixel[:, :2] / depth[:, None], depth


def add_camera(
    scene: sapien.Scene,
    name: str,
    resolution: tuple[int, int],
    fovy: float,
    shader_dir: str | Path,
    near: float = NEAR,
    far: float = FAR,
) -> sapien.render.RenderCameraComponent:
    """A camera rendering with ``shader_dir``. The shader pack is global SAPIEN state read when a camera is made
    (ManiSkill and this suite set it to different packs), so it is set for this camera and then restored."""
    previous = sapien.render.get_camera_shader_dir()
    sapien.render.set_camera_shader_dir(str(shader_dir))
    try:
        return scene.add_camera(name, int(resolution[0]), int(resolution[1]), float(fovy), near, far)
    finally:
        sapien.render.set_camera_shader_dir(previous)


class DepthCameraRig:
    """The three cameras of the benchmark, rendering position and segmentation images.

    ``color=True`` adds a camera of SAPIEN's default pack at the first eye, for ``color_image`` (videos).
    ``shader_dir`` is for checks against other packs: any pack whose Position and Segmentation targets follow SAPIEN's
    default layout gives the same clouds.
    """

    def __init__(
        self,
        scene: sapien.Scene,
        resolution: tuple[int, int],
        eyes=CAMERA_EYES,
        color: bool = False,
        shader_dir: str | Path = DEPTH_SHADER_DIR,
    ):
        width, height = (int(v) for v in resolution)
        if width < 16 or height < 16:
            raise ValueError(f"camera_resolution must be at least 16x16, got {resolution}")
        self.scene = scene
        self.pid = os.getpid()  # the process whose render engine the cameras use
        self.fovy = vertical_fov((width, height))
        self.cameras = []
        for k, eye in enumerate(eyes):
            cam = add_camera(scene, f"depth_{k}", (width, height), self.fovy, shader_dir)
            cam.entity.set_pose(look_at_pose(eye))
            self.cameras.append(cam)
        self.color_camera = None
        if color:
            self.color_camera = add_camera(scene, "color", (width, height), self.fovy, COLOR_SHADER_DIR)
            self.color_camera.entity.set_pose(look_at_pose(eyes[0]))

    def capture(self, link_index_of_entity: dict[int, int], timings: dict[str, float] | None = None) -> FusedCloud:
        """Render all cameras and fuse the object's pixels into one world-frame cloud.

        With ``timings``, the seconds spent in each stage are added to it (``eval/speed/bench_env.py --profile``).
        """
        check_render_process(self.pid)
        lap = _Laps(timings)
        self.scene.update_render()
        lap("update_render")
        for cam in self.cameras:  # all three queued before the first read-back: numpy work overlaps rendering
            cam.take_picture()
        lap("submit")
        lut = _link_lookup(link_index_of_entity)
        points, labels = [], []
        for cam in self.cameras:
            ids = cam.get_picture("Segmentation")[..., 1]  # waits for this camera's render
            lap("render wait + Segmentation read-back")
            position = cam.get_picture("Position")  # camera-frame xyz (OpenGL)
            lap("Position read-back")
            link = np.take(lut, ids, mode="clip")  # ids beyond the table clip to its last entry, -1
            pixels = np.flatnonzero(link >= 0)
            lap("object mask")
            model = cam.get_model_matrix()
            xyz = position.reshape(-1, 4)[pixels, :3] @ model[:3, :3].T + model[:3, 3]
            keep = above_ground(xyz)
            points.append(xyz[keep])
            labels.append(link.reshape(-1)[pixels][keep])
            lap("transform + ground crop")
        cloud = FusedCloud(np.concatenate(points).astype(np.float32), np.concatenate(labels).astype(np.int32))
        lap("concatenate")
        return cloud

    def color_image(self) -> np.ndarray:
        """(H, W, 3) uint8 picture of the scene as it is now, from the first eye (needs ``color=True``)."""
        if self.color_camera is None:
            raise RuntimeError("this camera rig has no colour camera (made with color=False)")
        check_render_process(self.pid)
        self.scene.update_render()
        self.color_camera.take_picture()
        rgba = self.color_camera.get_picture("Color")
        if rgba.dtype == np.uint8:
            return rgba[..., :3].copy()
        return (np.clip(rgba[..., :3], 0, 1) * 255).astype(np.uint8)


def _link_lookup(link_index_of_entity: dict[int, int]) -> np.ndarray:
    """Table from render entity id to link index, -1 for every other id (floor, background); its last entry is -1,
    so ids beyond the object's clip onto it."""
    size = max(link_index_of_entity, default=-1) + 2
    lut = np.full(size, -1, dtype=np.int32)
    lut[np.fromiter(link_index_of_entity.keys(), dtype=np.int64, count=len(link_index_of_entity))] = np.fromiter(
        link_index_of_entity.values(), dtype=np.int32, count=len(link_index_of_entity)
    )
    return lut


class _Laps:
    """Adds the time since the previous lap to ``timings[name]``; does nothing without ``timings``."""

    def __init__(self, timings: dict[str, float] | None) -> None:
        self.timings = timings
        self.last = time.perf_counter()

    def __call__(self, name: str) -> None:
        if self.timings is None:
            return
        now = time.perf_counter()
        self.timings[name] = self.timings.get(name, 0.0) + now - self.last
        self.last = now


def sample_points(cloud: FusedCloud, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` points of ``cloud`` (without replacement when it has enough)."""
    k = len(cloud.points)
    if k == 0:
        raise RuntimeError("the cameras see no point of the object")
    return rng.choice(k, size=n, replace=k < n)
