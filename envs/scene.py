"""The SAPIEN world of one environment: physics settings, lights, a visual floor and the loaded object.

Physics follows UMPNet (docs/paper_notes.md §8.1, §10): gravity is off for the object's links, the object's root link is
fixed, and its links collide with nothing (PyBullet, which UMPNet and the 3D Implicit Transporter use, disables
self-collision by default; with PartNet-Mobility's raw collision meshes self-collision makes parts drift at rest). A
viscous joint damping stops parts once the suction releases them. A part can therefore only move as its joint allows.
"""

from __future__ import annotations

import os
import weakref
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sapien
import sapien.physx as physx
from articulated_goal.envs.assets.loader import AssetInstance, untextured_copy
from articulated_goal.envs.sapien_log import sapien_log_lines, warn_once
from articulated_goal.envs.vulkan_driver import render_failure
from sapien.wrapper.articulation_builder import ArticulationBuilder

SIM_TIMESTEP = 1.0 / 240.0  # PyBullet's default rate, used by UMPNet
JOINT_DAMPING_REVOLUTE = 8.0  # N·m·s/rad
JOINT_DAMPING_PRISMATIC = 40.0  # N·s/m
OBJECT_DENSITY = 400.0  # kg/m³ for links without inertial data (wood/plastic-like)
UNTEXTURED_COLOR = (0.7, 0.7, 0.7, 1.0)  # meshes whose texture is missing (envs/assets/loader.py)
CACHED_BUILDERS = 256  # parsed URDFs a scene keeps, the latest used (a split: train has 240): ArticulatedScene._builder

_render_engine: sapien.render.RenderSystem | None = None  # an idle render system: keeps SAPIEN's render engine alive
_engine_pid: int | None = None  # the process that made the latest render engine held here
_live_scenes: weakref.WeakSet[ArticulatedScene] = weakref.WeakSet()  # (with _render_engine) what keeps it alive

FORKED_ENGINE = (
    "process {child} is a fork of process {parent}, which holds SAPIEN's render engine: a forked "
    "child cannot render with it (its first picture would wait forever). Start worker processes with "
    'multiprocessing.get_context("spawn") (gym.make_vec: vector_kwargs={{"context": "spawn"}}), '
    "or fork before the parent makes an env"
)


def check_render_process(pid: int | None = None) -> None:
    """Refuse (``RuntimeError``, naming the spawn context) to render in a process other than ``pid`` (None: the
    one that made the render engine, if one lives): a forked child inherits SAPIEN's render engine without the
    threads behind its Vulkan device, and would hang in its first ``take_picture``."""
    pid = _engine_pid if pid is None else pid
    if pid is not None and pid != os.getpid():
        raise RuntimeError(FORKED_ENGINE.format(child=os.getpid(), parent=pid))


def hold_render_engine() -> sapien.render.RenderSystem:
    """Keep SAPIEN's render engine for the rest of the process (or until :func:`release_render_engine`);
    ``RenderDeviceError`` naming the cause and the fix (``envs/vulkan_driver.py``) when there is no usable Vulkan
    device."""
    global _render_engine, _engine_pid
    if _render_engine is None:
        try:
            _render_engine = sapien.render.RenderSystem()
        except RuntimeError as exc:
            raise render_failure(exc) from None
        _engine_pid = os.getpid()
    return _render_engine


def held_render_engine() -> sapien.render.RenderSystem | None:
    """The render system that keeps the engine alive, None when it is not held."""
    return _render_engine


def release_render_engine() -> None:
    """Stop holding the render engine: SAPIEN frees it (40 to 60 MiB) once no scene is left, and the next scene's
    first picture compiles the shaders again."""
    global _render_engine
    _render_engine = None


def _release_idle_engine_before_fork() -> None:
    """An engine that only this module holds (no scene is left) is let go before a fork, so that a forked child
    (``gym.make_vec``'s async mode forks after building and closing one env for its spaces) makes its own engine
    instead of inheriting one it cannot use."""
    if not _live_scenes:
        release_render_engine()


os.register_at_fork(before=_release_idle_engine_before_fork)


@dataclass
class LoadedObject:
    """An articulation in the scene plus the bookkeeping the env needs."""

    articulation: physx.PhysxArticulation
    instance: AssetInstance
    joint_types: list[str]  # "revolute" | "prismatic" per active joint
    limits: np.ndarray  # (J, 2)
    link_of_joint: list[int]  # index into links() of each active joint's child link
    movable_joints: list[int]  # active joints eligible as targets
    part_of_link: list[int]  # per link: the nearest ancestor-or-self link with an active joint, -1 if static
    link_index_of_entity: dict[int, int]  # render per_scene_id -> link index

    @property
    def links(self) -> list[physx.PhysxArticulationLinkComponent]:
        return self.articulation.get_links()

    def moves_with(self, link_index: int, part: int) -> bool:
        """Whether link ``link_index`` is carried by the joint of link ``part`` (it is ``part`` or below it)."""
        link = self.links[link_index]
        while link is not None:
            if self.links.index(link) == part:
                return True
            link = link.parent
        return False


class ArticulatedScene:
    """Owns a ``sapien.Scene`` (or runs on ``scene``, one that ManiSkill's ``BaseEnv`` built: ``envs/maniskill_env.py``)
    and swaps articulated objects in and out of it."""

    def __init__(self, lights: bool = True, scene: sapien.Scene | None = None) -> None:
        if _live_scenes or _render_engine is not None:
            check_render_process()
        # the device first: a sapien.Scene() whose render system fails leaves a physics system that may crash the
        # interpreter at exit
        hold_render_engine()
        self.scene = sapien.Scene() if scene is None else scene
        _live_scenes.add(self)
        self.scene.set_timestep(SIM_TIMESTEP)
        if lights:
            self.scene.set_ambient_light([0.45, 0.45, 0.45])
            self.scene.add_directional_light([0.3, 0.6, -1.0], [0.7, 0.7, 0.7])
            self.scene.add_directional_light([-0.5, -0.4, -1.0], [0.3, 0.3, 0.3])
            self._add_visual_floor()
        self.object: LoadedObject | None = None
        self._builders: OrderedDict[tuple, ArticulationBuilder] = OrderedDict()

    def _add_visual_floor(self) -> None:
        builder = self.scene.create_actor_builder()
        material = sapien.render.RenderMaterial(base_color=[0.92, 0.92, 0.9, 1.0])
        builder.add_plane_visual(sapien.Pose(q=[0.7071068, 0, -0.7071068, 0]), [10, 10, 10], material)
        self.floor = builder.build_static(name="floor")

    # ------------------------------------------------------------------ objects
    def load(self, instance: AssetInstance, yaw: float, visuals: bool = True) -> LoadedObject:
        """Replace the current object by ``instance``, rotated by ``yaw`` about z, resting on the floor; without
        ``visuals`` (a scratch scene that only reads joints) its meshes are neither loaded nor rendered."""
        self.unload()
        try:
            with sapien_log_lines() as logged:  # a line per mesh PhysX cannot cook, at every load
                art = self._builder(instance, visuals).build()
        except Exception as exc:  # SAPIEN raises RuntimeError with little context
            raise ValueError(f"{instance.urdf}: SAPIEN could not load the URDF ({exc})") from exc
        warn_once(str(instance.urdf), logged)
        if art is None:
            raise ValueError(f"{instance.urdf}: the URDF holds no articulation")
        for link in art.get_links():
            link.set_disable_gravity(True)
            for shape in link.collision_shapes:
                shape.set_collision_groups([0, 0, 0, 0])
        joints = art.get_active_joints()
        joint_types, link_of_joint = [], []
        links = art.get_links()
        index_of = {id(link): i for i, link in enumerate(links)}
        for j in joints:
            kind = "prismatic" if j.type == "prismatic" else "revolute"
            joint_types.append(kind)
            j.set_drive_properties(0.0, JOINT_DAMPING_PRISMATIC if kind == "prismatic" else JOINT_DAMPING_REVOLUTE)
            j.set_friction(0.0)
            link_of_joint.append(index_of[id(j.child_link)])
        limits = np.asarray(art.get_qlimits(), dtype=np.float64).reshape(-1, 2)
        movable = instance.movable_joint_indices(joints, limits)
        if not movable:
            raise ValueError(f"{instance.urdf}: no movable joint with a finite range (revolute or prismatic)")
        moving_links = set(link_of_joint)
        part_of_link = [_nearest_moving_ancestor(link, index_of, moving_links) for link in links]
        obj = LoadedObject(
            art,
            instance,
            joint_types,
            limits,
            link_of_joint,
            movable,
            part_of_link,
            {link.entity.per_scene_id: i for i, link in enumerate(links)},
        )
        self.object = obj
        self._place(obj, yaw)
        return obj

    def _builder(self, instance: AssetInstance, visuals: bool) -> ArticulationBuilder:
        """The instance's URDF parsed into an articulation builder of this scene, kept for the ``CACHED_BUILDERS``
        latest used: building one twice makes the same articulation, and the parse (XML, mesh paths: 2-3 ms CPU)
        costs as much as the build of an object whose meshes SAPIEN holds already."""
        key = (str(instance.urdf), instance.scale, visuals)
        builder = self._builders.pop(key, None)
        if builder is None:
            loader = self.scene.create_urdf_loader()
            loader.fix_root_link = True
            loader.scale = instance.scale
            loader.set_density(OBJECT_DENSITY)
            builder = loader.load_file_as_articulation_builder(str(instance.urdf))
            if visuals:
                _drop_textures(builder, instance.untextured)
            else:
                for link in builder.link_builders:
                    link.visual_records = []
        self._builders[key] = builder
        while len(self._builders) > CACHED_BUILDERS:
            self._builders.popitem(last=False)
        return builder

    def _place(self, obj: LoadedObject, yaw: float) -> None:
        """Yaw the object about z, then shift it so its q = lower bounding box sits on the floor at the origin."""
        art = obj.articulation
        base_rot = sapien.Pose(q=obj.instance.orientation)
        yaw_rot = sapien.Pose(q=_quat_z(yaw))
        art.set_root_pose(yaw_rot * base_rot)
        self.set_qpos(np.clip(np.zeros(art.dof), obj.limits[:, 0], obj.limits[:, 1]))
        lo, hi = self.object_aabb()
        shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
        art.set_root_pose(sapien.Pose(p=shift) * yaw_rot * base_rot)
        self._refresh()

    @property
    def loaded(self) -> LoadedObject:
        """The object :meth:`load` put in the scene; ``RuntimeError`` when there is none."""
        if self.object is None:
            raise RuntimeError("no object in the scene: load() one first")
        return self.object

    def object_aabb(self) -> tuple[np.ndarray, np.ndarray]:
        los, his = [], []
        for link in self.loaded.links:
            if link.collision_shapes:
                lo, hi = link.compute_global_aabb_tight()
                los.append(lo)
                his.append(hi)
        if not los:
            raise ValueError(f"{self.loaded.instance.urdf}: the object has no geometry")
        return np.min(los, axis=0), np.max(his, axis=0)

    def unload(self) -> None:
        if self.object is not None:
            self.scene.remove_articulation(self.object.articulation)
            self.object = None

    # ------------------------------------------------------------------ state
    def set_qpos(self, qpos: np.ndarray) -> None:
        art = self.loaded.articulation
        art.set_qpos(np.asarray(qpos, dtype=np.float32))
        art.set_qvel(np.zeros(art.dof, dtype=np.float32))
        self._refresh()

    def qpos(self) -> np.ndarray:
        return np.asarray(self.loaded.articulation.get_qpos(), dtype=np.float64)

    def _refresh(self) -> None:
        """Make link poses valid after load or ``set_qpos`` (PhysX updates them only on a step)."""
        self.scene.step()
        art = self.loaded.articulation
        art.set_qvel(np.zeros(art.dof, dtype=np.float32))

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.scene.step()


def read_joints(instance: AssetInstance) -> tuple[np.ndarray, list[int], list[str]]:
    """An instance's joint limits (J, 2), movable joints and active joints' names, read by loading it into a scratch
    scene (at the instance's scale: prismatic limits scaled as its geometry is)."""
    scratch = ArticulatedScene(lights=False)
    obj = scratch.load(instance, 0.0, visuals=False)
    joints = (obj.limits.copy(), list(obj.movable_joints), [j.name for j in obj.articulation.get_active_joints()])
    scratch.unload()
    return joints


def _drop_textures(builder, meshes: tuple[Path, ...]) -> None:
    """Load the visual meshes in ``meshes`` untextured, in a plain colour: SAPIEN reads a mesh's textures when it
    first renders it and raises inside ``take_picture`` for one that does not exist."""
    if not meshes:
        return
    material = sapien.render.RenderMaterial(base_color=list(UNTEXTURED_COLOR))
    for link in builder.link_builders:
        for record in link.visual_records:
            if record.type == "file" and Path(record.filename).resolve() in meshes:
                record.filename = str(untextured_copy(Path(record.filename)))
                record.material = material


def _nearest_moving_ancestor(link, index_of: dict, moving: set[int]) -> int:
    while link is not None:
        if index_of[id(link)] in moving:
            return index_of[id(link)]
        link = link.parent
    return -1


def _quat_z(yaw: float) -> list[float]:
    return [float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))]
