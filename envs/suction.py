"""A floating suction gripper: attach to a surface point, drag it under physics with a force-limited drive, release.

The tip is a kinematic body with no collision shape moved along the straight drag path; it pulls the held point of
the link through a spring-damper drive (``scene.create_drive``) whose force is capped, so the part follows only as
far as its joint allows (docs/paper_notes.md §10: the floating-gripper PD of ManiSkill is too weak, a strong
force-limited drive works). One drive per link is created when an object is loaded and toggled on for the link
being held, since PhysX scenes are cheapest to keep with a fixed topology.
"""

from __future__ import annotations

import numpy as np
import sapien
import sapien.physx as physx
from articulated_goal.envs.scene import SIM_TIMESTEP, LoadedObject

MAX_DISPLACEMENT = 0.3  # m; |u| is clipped to this (UMPNet drags 0.18 m per direction step)
ATTACH_RADIUS = 0.03  # m; no attachment when no surface point is this close to the requested point
DRAG_SPEED = 0.5  # m/s of the tip along the drag path
HOLD_TIME = 0.3  # s the tip rests at the end of the path before release
SETTLE_TIME = 0.3  # s of free motion after release (joint damping stops the part)
DRIVE_STIFFNESS = 4000.0  # N/m
DRIVE_DAMPING = 150.0  # N·s/m
DRIVE_FORCE_LIMIT = 400.0  # N (UMPNet's point constraint: 2000 N)


class SuctionGripper:
    """Kinematic suction tip plus one disabled drive per link of the loaded object."""

    def __init__(self, scene: sapien.Scene):
        self.scene = scene
        entity = sapien.Entity()
        entity.set_name("suction_tip")
        self.tip = physx.PhysxRigidDynamicComponent()
        entity.add_component(self.tip)
        self.tip.set_kinematic(True)
        entity.set_pose(sapien.Pose([0.0, -2.0, 2.0]))  # parked at the main camera, like UMPNet's mount
        scene.add_entity(entity)
        self.tip_entity = entity
        self.drives: list[physx.PhysxDriveComponent] = []

    def bind(self, obj: LoadedObject) -> None:
        """Create the (disabled) drives for a newly loaded object."""
        self.drives = []
        for link in obj.links:
            drive = self.scene.create_drive(self.tip, sapien.Pose(), link, sapien.Pose())
            for axis in ("x", "y", "z"):
                getattr(drive, f"set_drive_property_{axis}")(DRIVE_STIFFNESS, DRIVE_DAMPING, DRIVE_FORCE_LIMIT)
            drive.disable()
            self.drives.append(drive)

    def drag(self, obj: LoadedObject, link_index: int, point: np.ndarray, displacement: np.ndarray) -> None:
        """Hold ``point`` (world) on link ``link_index``, move it toward ``point + displacement``, release, settle."""
        link = obj.links[link_index]
        local = link.entity_pose.inv() * sapien.Pose(np.asarray(point, float))
        drive = self.drives[link_index]
        drive.set_pose_in_child(sapien.Pose(local.p))
        self.tip_entity.set_pose(sapien.Pose(point))
        self.tip.set_kinematic_target(sapien.Pose(point))
        drive.enable()
        length = float(np.linalg.norm(displacement))
        drag_steps = max(1, int(np.ceil(length / DRAG_SPEED / SIM_TIMESTEP)))
        hold_steps = round(HOLD_TIME / SIM_TIMESTEP)
        for k in range(1, drag_steps + hold_steps + 1):
            frac = min(1.0, k / drag_steps)
            self.tip.set_kinematic_target(sapien.Pose(point + frac * displacement))
            self.scene.step()
        drive.disable()
        self.park()
        for _ in range(round(SETTLE_TIME / SIM_TIMESTEP)):
            self.scene.step()

    def park(self) -> None:
        self.tip_entity.set_pose(sapien.Pose([0.0, -2.0, 2.0]))


def clip_displacement(u: np.ndarray, max_norm: float = MAX_DISPLACEMENT) -> np.ndarray:
    """Scale ``u`` down to ``max_norm`` if it is longer. A finite but huge drag (1e200 m) is clipped like any other:
    its squares would overflow the norm to inf and the drag to nothing, so it is first shortened (to a length of
    2-3.5 times ``max_norm``, still clipped)."""
    largest = float(np.max(np.abs(u)))
    if largest > 1e100 * max_norm:
        u = u * (2.0 * max_norm / largest)
    norm = float(np.linalg.norm(u))
    return u if norm <= max_norm else u * (max_norm / norm)
