"""Write a procedural articulated object as a PartNet-Mobility-style folder.

Generators describe an object in its own frame (z up, front facing -y, base resting on z = 0) with every joint at
q = 0 and every link frame world-aligned. This module turns that description into ``mobility.urdf`` (one ``<visual>``
and one ``<collision>`` per primitive, each a convex OBJ under ``textured_objs/``, the layout of real PartNet-Mobility
folders) plus ``meta.json``. Geometry is given in object coordinates; the writer expresses it in each link's frame.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

JOINT_TYPES = ("revolute", "prismatic", "fixed")
# A writer's temporary folder untouched this long belongs to a killed process: writing an instance takes seconds.
STALE_TEMP_SECONDS = 600.0

# Colours per semantic role, so a rendered sheet tells body from moving parts at a glance.
_COLOURS = {
    "body": (0.72, 0.72, 0.70, 1.0),
    "door": (0.35, 0.55, 0.80, 1.0),
    "drawer": (0.85, 0.60, 0.30, 1.0),
    "lid": (0.40, 0.70, 0.45, 1.0),
    "handle": (0.20, 0.20, 0.22, 1.0),
    "glass": (0.60, 0.80, 0.90, 1.0),
    "seat": (0.80, 0.45, 0.45, 1.0),
}


@dataclass
class _Primitive:
    mesh: trimesh.Trimesh  # in object coordinates at q = 0
    role: str


@dataclass
class _Link:
    name: str
    origin: np.ndarray  # link frame origin in object coordinates at q = 0 (frames are world-aligned)
    parent: str | None = None
    joint_type: str = "fixed"
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    lower: float = 0.0
    upper: float = 0.0
    semantic: str = ""
    primitives: list[_Primitive] = field(default_factory=list)


class ArticulationSpec:
    """An articulated object under construction: links, joints and primitive geometry."""

    def __init__(self, category: str):
        self.category = category
        self.links: dict[str, _Link] = {"base": _Link("base", np.zeros(3), semantic="body")}

    # ---------------------------------------------------------------- structure
    def add_link(
        self,
        name: str,
        parent: str,
        joint_type: str,
        origin: Sequence[float],
        axis: Sequence[float] = (0.0, 0.0, 1.0),
        limits: tuple[float, float] = (0.0, 0.0),
        semantic: str = "",
    ) -> str:
        """Add a link joined to ``parent``; ``origin`` is the joint position in object coordinates at q = 0."""
        if name in self.links:
            raise ValueError(f"link {name!r} already exists")
        if parent not in self.links:
            raise ValueError(f"parent link {parent!r} does not exist")
        if joint_type not in JOINT_TYPES:
            raise ValueError(f"joint type {joint_type!r} not in {JOINT_TYPES}")
        lower, upper = float(limits[0]), float(limits[1])
        if joint_type != "fixed" and not upper > lower:
            raise ValueError(f"joint of {name!r} needs upper > lower, got {limits}")
        ax = np.asarray(axis, dtype=float)
        ax = ax / np.linalg.norm(ax)
        self.links[name] = _Link(name, np.asarray(origin, float), parent, joint_type, ax, lower, upper, semantic)
        return name

    # ---------------------------------------------------------------- geometry
    def add_box(
        self,
        link: str,
        size: Sequence[float],
        center: Sequence[float],
        role: str | None = None,
        rotation_z: float = 0.0,
    ) -> None:
        """An axis-aligned (optionally yawed) box of ``size`` centred at ``center`` (object coordinates, q = 0)."""
        tf = trimesh.transformations.rotation_matrix(rotation_z, [0, 0, 1])
        tf[:3, 3] = center
        self._add(link, trimesh.creation.box(extents=np.asarray(size, float), transform=tf), role)

    def add_cylinder(
        self,
        link: str,
        radius: float,
        height: float,
        center: Sequence[float],
        axis: str = "z",
        role: str | None = None,
        sections: int = 20,
    ) -> None:
        """A cylinder along a coordinate axis centred at ``center``."""
        tf = {
            "x": trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]),
            "y": trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]),
            "z": np.eye(4),
        }[axis].copy()
        tf[:3, 3] = center
        self._add(link, trimesh.creation.cylinder(radius=radius, height=height, sections=sections, transform=tf), role)

    def add_tube(
        self,
        link: str,
        inner_radius: float,
        outer_radius: float,
        height: float,
        center: Sequence[float],
        role: str | None = None,
        sections: int = 24,
    ) -> None:
        """A vertical open tube (pot, bin, kettle wall) centred at ``center``."""
        tf = np.eye(4)
        tf[:3, 3] = center
        mesh = trimesh.creation.annulus(
            r_min=inner_radius, r_max=outer_radius, height=height, sections=sections, transform=tf
        )
        self._add(link, mesh, role)

    def add_hollow_box(
        self,
        link: str,
        size: Sequence[float],
        center: Sequence[float],
        wall: float,
        open_side: str | None,
        role: str | None = None,
    ) -> None:
        """Five or six wall plates forming a container; ``open_side`` in {'-y','+y','+z','-z','-x','+x', None}."""
        sx, sy, sz = (float(v) for v in size)
        cx, cy, cz = (float(v) for v in center)
        plates = {
            "-x": ((wall, sy, sz), (cx - sx / 2 + wall / 2, cy, cz)),
            "+x": ((wall, sy, sz), (cx + sx / 2 - wall / 2, cy, cz)),
            "-y": ((sx, wall, sz), (cx, cy - sy / 2 + wall / 2, cz)),
            "+y": ((sx, wall, sz), (cx, cy + sy / 2 - wall / 2, cz)),
            "-z": ((sx, sy, wall), (cx, cy, cz - sz / 2 + wall / 2)),
            "+z": ((sx, sy, wall), (cx, cy, cz + sz / 2 - wall / 2)),
        }
        if open_side is not None and open_side not in plates:
            raise ValueError(f"open_side {open_side!r} not in {sorted(plates)}")
        for side, (sz_, c) in plates.items():
            if side != open_side:
                self.add_box(link, sz_, c, role)

    def _add(self, link: str, mesh: trimesh.Trimesh, role: str | None) -> None:
        if link not in self.links:
            raise ValueError(f"link {link!r} does not exist")
        self.links[link].primitives.append(_Primitive(mesh, role or self.links[link].semantic or "body"))

    # ---------------------------------------------------------------- output
    def movable_links(self) -> list[str]:
        return [link.name for link in self.links.values() if link.joint_type in ("revolute", "prismatic")]

    def write(self, folder: str | os.PathLike, meta: dict) -> Path:
        """Write ``mobility.urdf``, ``textured_objs/*.obj`` and ``meta.json`` atomically into ``folder``."""
        folder = Path(folder)
        for link in self.links.values():
            if not link.primitives and link.name != "base":
                raise ValueError(f"link {link.name!r} has no geometry")
        folder.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temp_folders(folder)
        tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
        (tmp / "textured_objs").mkdir()
        lines = [
            '<?xml version="1.0" ?>',
            f'<robot name="{self.category.lower()}">',
            *self._link_lines(tmp),
            *self._joint_lines(),
            "</robot>",
        ]
        (tmp / "mobility.urdf").write_text("\n".join(lines) + "\n")
        semantics = [
            f"{link.name} {link.joint_type} {link.semantic or 'part'}" for link in self.links.values() if link.parent
        ]
        (tmp / "semantics.txt").write_text("\n".join(semantics) + "\n")
        full_meta = {"model_cat": self.category, "source": "procedural", **meta, "movable_links": self.movable_links()}
        (tmp / "meta.json").write_text(json.dumps(full_meta, indent=1) + "\n")
        _publish(tmp, folder)
        return folder

    def _link_lines(self, tmp: Path) -> list[str]:
        """The URDF ``<link>`` elements, one visual and one collision per primitive; exports each primitive, in
        its link's frame, as ``tmp/textured_objs/original-<k>.obj``."""
        lines = []
        count = 0
        for link in self.links.values():
            lines.append(f'  <link name="{link.name}">')
            for prim in link.primitives:
                fname = f"textured_objs/original-{count}.obj"
                count += 1
                local = prim.mesh.copy()
                local.apply_translation(-link.origin)
                local.export(tmp / fname, file_type="obj", include_normals=False, include_texture=False)
                rgba = " ".join(f"{c:.3f}" for c in _COLOURS.get(prim.role, _COLOURS["body"]))
                lines += [
                    f'    <visual name="{prim.role}-{count}">',
                    '      <origin xyz="0 0 0"/>',
                    f'      <geometry><mesh filename="{fname}"/></geometry>',
                    f'      <material name="{prim.role}"><color rgba="{rgba}"/></material>',
                    "    </visual>",
                    "    <collision>",
                    '      <origin xyz="0 0 0"/>',
                    f'      <geometry><mesh filename="{fname}"/></geometry>',
                    "    </collision>",
                ]
            lines.append("  </link>")
        return lines

    def _joint_lines(self) -> list[str]:
        """The URDF ``<joint>`` elements, one per link with a parent, origins relative to the parent's frame."""
        lines = []
        for i, link in enumerate(child for child in self.links.values() if child.parent is not None):
            assert link.parent is not None  # the loop takes the links with a parent
            parent = self.links[link.parent]
            rel = link.origin - parent.origin
            lines += [
                f'  <joint name="joint_{i}" type="{link.joint_type}">',
                f'    <origin xyz="{_fmt(rel)}"/>',
                f'    <axis xyz="{_fmt(link.axis)}"/>',
                f'    <child link="{link.name}"/>',
                f'    <parent link="{link.parent}"/>',
            ]
            if link.joint_type != "fixed":
                lines.append(
                    f'    <limit lower="{link.lower:.6f}" upper="{link.upper:.6f}" effort="100" velocity="10"/>'
                )
            lines.append("  </joint>")
        return lines


def _publish(tmp: Path, folder: Path) -> None:
    """Rename the finished ``tmp`` folder to ``folder``; if another process wrote the same (deterministic) instance
    first, keep its output and drop ``tmp``."""
    try:
        os.replace(tmp, folder)
    except OSError:
        if not (folder / "mobility.urdf").exists():
            raise
        shutil.rmtree(tmp, ignore_errors=True)


def remove_stale_temp_folders(folder: Path, max_age: float = STALE_TEMP_SECONDS) -> list[Path]:
    """Remove the temporary folders of ``folder`` (``.<name>.xxxx``) that a killed writer left; returns them.

    Only folders untouched for ``max_age`` seconds go: a live writer in another process (generation is race-safe,
    docs/design.md §3.3) keeps writing into its own and is never disturbed.
    """
    now = time.time()
    removed = []
    for tmp in folder.parent.glob(f".{folder.name}.*"):
        try:
            stale = tmp.is_dir() and now - max(p.stat().st_mtime for p in [tmp, *tmp.rglob("*")]) > max_age
        except FileNotFoundError:  # its writer just renamed or removed it
            continue
        if stale:
            shutil.rmtree(tmp, ignore_errors=True)
            removed.append(tmp)
    return removed


def _fmt(v: np.ndarray) -> str:
    return " ".join(f"{float(x):.6f}" for x in v)
