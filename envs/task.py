"""The ArticulatedGoal task on one SAPIEN scene: what both forms of the env run (docs/design.md §3.10).

``ArticulatedGoal-v0`` (``envs/articulated_goal_env.py``, a Gymnasium env on a scene of its own) is this class plus
Gymnasium's API; ``ArticulatedGoal-v1`` (``envs/maniskill_env.py``, a ManiSkill3 ``BaseEnv``) runs one on the scene
ManiSkill builds. Episodes, objects, cameras, suction, metrics, observations and the privileged helpers live here
once, so the two forms cannot drift apart.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
import sapien
from articulated_goal.common.geometry import farthest_from_axis
from articulated_goal.envs.assets.loader import AssetInstance, list_instances
from articulated_goal.envs.cameras import DEFAULT_CAMERA_RESOLUTION, DepthCameraRig, FusedCloud, sample_points
from articulated_goal.envs.categories import step_budget
from articulated_goal.envs.episodes import (
    EpisodeSpec,
    benchmark_seed,
    check_spec_joints,
    sample_joint_values,
    sample_yaw,
)
from articulated_goal.envs.mesh_points import MeshPointSource
from articulated_goal.envs.metrics import EpisodeProgress
from articulated_goal.envs.observability import GoalDifference, goal_difference
from articulated_goal.envs.point_source import POINT_SOURCES
from articulated_goal.envs.scene import ArticulatedScene, LoadedObject, read_joints
from articulated_goal.envs.suction import ATTACH_RADIUS, MAX_DISPLACEMENT, SuctionGripper, clip_displacement
from gymnasium import spaces
from scipy.spatial import cKDTree

MAX_JOINTS = 64  # privileged qpos vectors are zero-padded to this length
STATE_DIM = 14
WORKSPACE_LOW = np.array([-1.5, -1.5, 0.0], dtype=np.float32)
WORKSPACE_HIGH = np.array([1.5, 1.5, 2.0], dtype=np.float32)
SCORINGS = ("strict", "paper")


def action_space() -> spaces.Box:
    """``Box(6)``: the suction point (within the workspace) and the displacement (each coordinate within the drag
    limit), metres, world frame."""
    return spaces.Box(
        low=np.concatenate([WORKSPACE_LOW, np.full(3, -MAX_DISPLACEMENT, np.float32)]),
        high=np.concatenate([WORKSPACE_HIGH, np.full(3, MAX_DISPLACEMENT, np.float32)]),
        dtype=np.float32,
    )


@dataclass
class EpisodeState:
    """Everything one episode owns: created by ``reset``, advanced by ``step``, read by observations and ``info``."""

    spec: EpisodeSpec
    object: LoadedObject
    joint_type: str  # of the target joint
    target_link: int  # the part the target joint moves
    progress: EpisodeProgress  # distances, reward and success of the target joint
    max_steps: int
    obs_rng: np.random.Generator  # point sampling, a function of (seed, episode)
    goal_obs: dict[str, np.ndarray]  # the goal's sampled cloud (and privileged keys)
    goal_link_index: np.ndarray  # render link index of each goal point (ArticulatedGoal-v1's segmentation)
    goal_link_pose: np.ndarray  # 4x4 world pose of the target part in the goal state
    cloud: FusedCloud  # the current full-resolution render the gripper attaches to
    grasp_local: np.ndarray  # the state vector's target-part point, in the part's frame
    goal_render: np.ndarray  # the goal state's full-resolution points (K, 3), for the observability measure
    start_render: np.ndarray  # the start state's full-resolution points
    steps: int = 0
    done: bool = False


class StepOutcome(NamedTuple):
    """What one action did: the reward, whether the episode ended (and how), and where the suction held."""

    reward: float
    terminated: bool
    truncated: bool
    attached: bool
    on_target: bool


class ArticulatedGoalTask:
    """Objects, cameras and suction gripper on ``scene`` (None: a scene of its own), with the episode running on it.

    The arguments are those of ``ArticulatedGoal-v0`` (its class docstring); ``color`` adds the lit colour camera
    of ``render_mode="rgb_array"``.
    """

    def __init__(
        self,
        split: str = "train",
        categories: list[str] | None = None,
        asset_root: str | None = None,
        num_points: int = 5000,
        camera_resolution: tuple[int, int] = DEFAULT_CAMERA_RESOLUTION,
        privileged: bool = False,
        scoring: str = "strict",
        color: bool = False,
        scene: sapien.Scene | None = None,
        point_source: str = "render",
    ):
        if scoring not in SCORINGS:
            raise ValueError(f"unknown scoring {scoring!r}; valid: {', '.join(SCORINGS)}")
        if point_source not in POINT_SOURCES:
            raise ValueError(f"unknown point_source {point_source!r}; valid: {', '.join(POINT_SOURCES)}")
        if int(num_points) < 1:
            raise ValueError(f"num_points must be positive, got {num_points}")
        self.split, self.asset_root = split, asset_root
        self.instances: list[AssetInstance] = list_instances(asset_root, split, categories)
        self.categories = sorted({i.category for i in self.instances})
        self._instances_by_key = {(i.category, i.instance): i for i in self.instances}
        self.num_points, self.privileged, self.scoring = int(num_points), bool(privileged), scoring

        self.world = ArticulatedScene(scene=scene)
        self.cameras = DepthCameraRig(self.world.scene, camera_resolution, color=color)
        self.point_source = point_source
        self.mesh_points = MeshPointSource(camera_resolution) if point_source == "mesh" else None
        self.gripper = SuctionGripper(self.world.scene)

        self.episode: EpisodeState | None = None
        self._joint_cache: dict[tuple[str, str], tuple[np.ndarray, list[int]]] = {}

    # ------------------------------------------------------------------ episodes
    def sample_episode_spec(self, rng: np.random.Generator, category: str | None = None) -> EpisodeSpec:
        """Draw an episode of this env's split (optionally of one category) from ``rng``."""
        pool = [i for i in self.instances if category is None or i.category == category]
        if not pool:
            raise ValueError(f"unknown category {category!r} for this env; valid: {', '.join(self.categories)}")
        instance = pool[int(rng.integers(len(pool)))]
        limits, movable = self._joint_info(instance)
        target, start, goal = sample_joint_values(rng, limits, movable)
        return EpisodeSpec(
            instance.category,
            instance.instance,
            sample_yaw(rng),
            target,
            tuple(float(v) for v in start),
            tuple(float(v) for v in goal),
        )

    def _joint_info(self, instance: AssetInstance) -> tuple[np.ndarray, list[int]]:
        """Joint limits and movable joints of an instance (loaded once into a scratch scene, then cached)."""
        key = (instance.category, instance.instance)
        if key not in self._joint_cache:
            self._joint_cache[key] = read_joints(instance)[:2]
        return self._joint_cache[key]

    def benchmark_episodes(self, category: str, count: int, base_seed: int = 0) -> list[EpisodeSpec]:
        """The fixed benchmark episodes 0..count-1 of (this split, ``category``)."""
        return [
            self.sample_episode_spec(
                np.random.default_rng(benchmark_seed(self.split, category, i, base_seed)), category
            )
            for i in range(count)
        ]

    @property
    def episode_spec(self) -> dict | None:
        """The current episode's spec in plain types (``json.dumps`` takes it; ``EpisodeSpec.from_dict`` reads it),
        its observation seed included: ``reset(options={"episode": spec})`` replays the episode bit for bit."""
        return None if self.episode is None else self.episode.spec.to_dict()

    @property
    def object(self) -> LoadedObject | None:
        return None if self.episode is None else self.episode.object

    @property
    def target_link(self) -> int:
        return self._current().target_link

    @property
    def joint_type(self) -> str:
        return self._current().joint_type

    @property
    def steps(self) -> int:
        """Steps taken in the current episode."""
        return self._current().steps

    def _current(self) -> EpisodeState:
        if self.episode is None:
            raise RuntimeError("no episode yet; call reset() first")
        return self.episode

    def check_episode_spec(self, spec: EpisodeSpec | dict | str) -> EpisodeSpec:
        """``spec`` parsed and checked against this env's split and categories and against its object's joints
        (loaded into a scratch scene, never the env's); ``ValueError`` naming the problem and the valid values."""
        spec = EpisodeSpec.from_dict(spec)
        if spec.category not in self.categories:
            raise ValueError(
                f"episode spec category {spec.category!r} is not in this env (split {self.split}); "
                f"valid categories: {', '.join(self.categories)}"
            )
        ids = [i.instance for i in self.instances if i.category == spec.category]
        if spec.instance not in ids:
            raise ValueError(
                f"episode spec instance {spec.instance!r} is not a {spec.category} instance of split "
                f"{self.split}; valid instances: {', '.join(ids)}"
            )
        instance = self._instances_by_key[(spec.category, spec.instance)]
        limits, movable = self._joint_info(instance)
        check_spec_joints(spec, limits, movable, str(instance.urdf))
        return spec

    def start_episode(self, spec: EpisodeSpec, seed: int) -> None:
        """Start the (checked) ``spec`` under observation seed ``seed``: load its object, render its goal and start
        states. Point sampling has its own stream, a function of (``seed``, spec), and the episode's spec records
        the seed: a replayed spec sees exactly the clouds of the reset that drew it."""
        self.episode = None  # should loading fail from here on, the env clearly needs a reset
        spec = replace(spec, seed=int(seed))
        self.episode = self._load_episode(spec, np.random.default_rng([int(seed), spec.sampling_key()]))

    def _load_episode(self, spec: EpisodeSpec, obs_rng: np.random.Generator) -> EpisodeState:
        instance = self._instances_by_key[(spec.category, spec.instance)]
        obj = self.world.load(instance, spec.yaw)
        self.gripper.bind(obj)
        j = spec.target_joint
        joint_type, target_link = obj.joint_types[j], obj.link_of_joint[j]
        lo, hi = obj.limits[j]
        progress = EpisodeProgress(spec.qpos_goal[j], spec.qpos_start[j], joint_type, float(hi - lo))

        self.world.set_qpos(np.asarray(spec.qpos_goal))
        goal_link_pose = obj.links[target_link].entity_pose.to_transformation_matrix()
        goal_cloud = self.capture()
        idx = sample_points(goal_cloud, self.num_points, obs_rng)
        goal_obs = {
            "goal_pointcloud": goal_cloud.points[idx],
            "goal_segmentation": part_labels(obj, goal_cloud.link_index[idx]),
            "goal_qpos": padded(spec.qpos_goal),
        }
        self.world.set_qpos(np.asarray(spec.qpos_start))
        cloud = self.capture()
        grasp_local = _far_point_on_part(obj, cloud, target_link, joint_type, _joint_frame(obj, j))
        return EpisodeState(
            spec,
            obj,
            joint_type,
            target_link,
            progress,
            step_budget(spec.category),
            obs_rng,
            goal_obs,
            goal_cloud.link_index[idx],
            goal_link_pose,
            cloud,
            grasp_local,
            goal_cloud.points,
            cloud.points,
        )

    def goal_difference(self) -> GoalDifference:
        """How far this episode's goal render differs from its start render (``envs.observability``): whether a
        point-cloud policy can see what the goal asks."""
        ep = self._current()
        return goal_difference(ep.goal_render, ep.start_render)

    # ------------------------------------------------------------------ stepping
    def validate_action(self, action) -> np.ndarray:
        """``action`` as a float64 (6,) array; ``ValueError`` for a wrong shape, a non-numeric dtype or NaN/inf."""
        try:
            a = np.asarray(action)
        except Exception as exc:
            raise ValueError(f"action must be an array of 6 numbers, got {type(action).__name__}") from exc
        if a.dtype.kind not in "fiu":
            raise ValueError(f"action dtype must be a real number type (float or int), got {a.dtype}")
        if a.shape != (6,):
            raise ValueError(f"action must have shape (6,) = suction point (3) + displacement (3), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains NaN or inf: {a.tolist()}")
        return a.astype(np.float64)

    def apply_action(self, a: np.ndarray) -> StepOutcome:
        """One step of the running episode with a validated action (``validate_action``): attach, drag, release,
        settle, render; the episode ends on success under ``scoring`` or at its step budget."""
        ep = self.episode
        if ep is None:
            raise RuntimeError("no episode (none started yet, or the last reset failed); call reset() before step()")
        if ep.done:
            raise RuntimeError("the episode has ended; call reset() before step()")
        obj = ep.object
        p = np.clip(a[:3], WORKSPACE_LOW, WORKSPACE_HIGH).astype(np.float64)
        u = clip_displacement(a[3:].astype(np.float64))
        dist = np.linalg.norm(ep.cloud.points - p, axis=1)
        k = int(np.argmin(dist))
        attached = bool(dist[k] <= ATTACH_RADIUS)
        on_target = False
        if attached:
            link = int(ep.cloud.link_index[k])
            on_target = obj.moves_with(link, ep.target_link)
            self.gripper.drag(obj, link, ep.cloud.points[k].astype(np.float64), u)
            ep.cloud = self.capture()
        ep.steps += 1
        reward = ep.progress.update(float(self.world.qpos()[ep.spec.target_joint]))
        terminated = self.succeeded(ep.progress)
        truncated = bool(not terminated and ep.steps >= ep.max_steps)
        ep.done = terminated or truncated
        return StepOutcome(reward, terminated, truncated, attached, on_target)

    # ------------------------------------------------------------------ observations
    def capture(self) -> FusedCloud:
        """The full-resolution cloud of the object as it is now, from ``point_source``: the three cameras' fused
        depth images, or the mesh samples they see (``envs/mesh_points.py``)."""
        return capture_cloud(self.world.loaded, self.cameras, self.mesh_points)

    def observe(self, links: bool = False) -> dict[str, np.ndarray]:
        """The point-cloud observation of ``ArticulatedGoal-v0`` (a new sample of the current render); ``links``
        adds ``link_index`` and ``goal_link_index``, the render link index of each point."""
        ep = self._current()
        idx = sample_points(ep.cloud, self.num_points, ep.obs_rng)
        obs = {"pointcloud": ep.cloud.points[idx], "goal_pointcloud": ep.goal_obs["goal_pointcloud"].copy()}
        if self.privileged:
            obs.update(
                segmentation=part_labels(ep.object, ep.cloud.link_index[idx]),
                goal_segmentation=ep.goal_obs["goal_segmentation"].copy(),
                qpos=self.observe_qpos(),
                goal_qpos=ep.goal_obs["goal_qpos"].copy(),
                target_joint=np.int64(ep.spec.target_joint),
            )
        if links:
            obs.update(link_index=ep.cloud.link_index[idx], goal_link_index=ep.goal_link_index.copy())
        return obs

    def observe_qpos(self) -> np.ndarray:
        """The object's joint values now, zero-padded to ``MAX_JOINTS``."""
        return padded(self.world.qpos())

    def state_vector(self) -> np.ndarray:
        """The privileged (14,) state observation (the class docstring of ``ArticulatedGoal-v0``)."""
        ep = self._current()
        j = ep.spec.target_joint
        q = float(self.world.qpos()[j])
        q_goal = ep.progress.q_goal
        axis, origin = self.joint_axis_world()
        grasp = (ep.object.links[ep.target_link].entity_pose * _pose_at(ep.grasp_local)).p
        lo, hi = ep.object.limits[j]
        return np.concatenate(
            [[q, q_goal, q_goal - q, hi - lo, float(ep.joint_type == "revolute")], axis, origin, grasp]
        ).astype(np.float32)

    def succeeded(self, progress: EpisodeProgress) -> bool:
        """Success under this env's ``scoring`` rule: what terminates the episode, and ``info["is_success"]``."""
        return bool(progress.success if self.scoring == "strict" else progress.success_paper)

    def info(self, attached: bool, on_target: bool) -> dict[str, Any]:
        """``ArticulatedGoal-v0``'s ``info`` (its class docstring), given where the last action's suction held."""
        ep = self._current()
        p = ep.progress
        return {
            "normalized_distance": p.normalized_distance,
            "normalized_distance_paper": p.normalized_distance_paper,
            "success": p.success,
            "success_paper": p.success_paper,
            "is_success": self.succeeded(p),
            "d0": p.d0,
            "distance": p.distance,
            "progress": p.progress,
            "attached": attached,
            "on_target_link": on_target,
            "category": ep.spec.category,
            "instance": ep.spec.instance,
            "joint_type": ep.joint_type,
            "step": ep.steps,
            "max_steps": ep.max_steps,
        }

    # ------------------------------------------------------------------ privileged helpers
    @property
    def surface_points(self) -> np.ndarray:
        """The visible object surface the gripper can attach to (the full-resolution fused cloud, world frame)."""
        return self._current().cloud.points

    def joint_axis_world(self) -> tuple[np.ndarray, np.ndarray]:
        """(unit axis direction, a point on the axis) of the target joint, world frame, current state."""
        ep = self._current()
        return _joint_frame(ep.object, ep.spec.target_joint)

    def target_motion_to_goal(self) -> np.ndarray:
        """Ground truth: the rigid motion (4×4, world) taking the target part from its current pose to the goal's."""
        ep = self._current()
        current = ep.object.links[ep.target_link].entity_pose.to_transformation_matrix()
        return ep.goal_link_pose @ np.linalg.inv(current)

    def part_labels_of(self, points: np.ndarray) -> np.ndarray:
        """Ground truth: the part label of each of ``points`` (taken from the current full-resolution render)."""
        ep = self._current()
        _, idx = cKDTree(ep.cloud.points).query(np.asarray(points, dtype=np.float32))
        return part_labels(ep.object, ep.cloud.link_index[idx])

    def release(self) -> None:
        """Unload the object and drop the scene, cameras, gripper and episode (a released task has none of them)."""
        world = getattr(self, "world", None)
        if world is not None:
            world.unload()
        for name in ("world", "cameras", "gripper"):
            self.__dict__.pop(name, None)
        self.episode = None
        self._joint_cache = {}


def capture_cloud(obj: LoadedObject, cameras: DepthCameraRig | None, mesh_points: MeshPointSource | None) -> FusedCloud:
    """The full-resolution cloud of ``obj`` as it is now: the mesh samples the cameras' eyes see (``mesh_points``,
    ``point_source="mesh"``) or, without them, the fused depth images of ``cameras``. What the env captures, and
    what tools that place objects themselves (``transporter/make_dataset.py``) capture with either source."""
    if mesh_points is not None:
        return mesh_points.capture(obj)
    if cameras is None:
        raise ValueError("capture_cloud needs the cameras or the mesh points to capture with")
    return cameras.capture(obj.link_index_of_entity)


def _pose_at(p: np.ndarray) -> sapien.Pose:
    return sapien.Pose(np.asarray(p, dtype=np.float64))


def part_labels(obj: LoadedObject, link_index: np.ndarray) -> np.ndarray:
    """Per-point part labels (the moving link that carries each point, -1 for the base) from render link indices."""
    return np.asarray(obj.part_of_link, dtype=np.int32)[link_index]


def padded(q) -> np.ndarray:
    """Joint values zero-padded to ``MAX_JOINTS`` (float32)."""
    q = np.asarray(q, dtype=np.float32)
    if len(q) > MAX_JOINTS:
        raise ValueError(f"object has {len(q)} joints; privileged observations hold at most {MAX_JOINTS}")
    out = np.zeros(MAX_JOINTS, dtype=np.float32)
    out[: len(q)] = q
    return out


def _joint_frame(obj: LoadedObject, joint: int) -> tuple[np.ndarray, np.ndarray]:
    """(unit axis direction, a point on the axis) of active joint ``joint``, world frame."""
    pose = obj.articulation.get_active_joints()[joint].get_global_pose().to_transformation_matrix()
    return pose[:3, 0].copy(), pose[:3, 3].copy()  # PhysX joints move along / about their frame's x axis


def _far_point_on_part(
    obj: LoadedObject, cloud: FusedCloud, part: int, joint_type: str, joint_frame: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """A visible point of ``part`` far from the joint axis (revolute) or its centroid (prismatic), in the part's
    frame: the state observation's grasp point."""
    mask = part_labels(obj, cloud.link_index) == part
    pts = cloud.points[mask] if mask.any() else cloud.points
    if joint_type == "revolute":
        axis, origin = joint_frame
        world = pts[farthest_from_axis(pts, axis, origin)[0]]
    else:
        centre = pts.mean(axis=0)
        world = pts[int(np.argmin(np.linalg.norm(pts - centre, axis=1)))]
    pose = obj.links[part].entity_pose
    return (pose.inv() * _pose_at(world)).p
