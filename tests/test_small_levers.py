"""A development probe of small levers (toggles and lever handles of 4-12 cm that turn about a pivot inside or at
the end of the part), procedural, written as a user tree under a ``val_novel`` category's name: where keypoint+'s
settling search and region drags were studied on thin revolute parts (docs/results.md, "Small parts in
keypoint+"). The probe's objects are in no category of the suite."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.asset_tools import validate as V
from articulated_goal.envs.assets.loader import list_instances
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec
from articulated_goal.envs.scene import ArticulatedScene


def levers(root, n: int = 12, seed: int = 0) -> None:
    """``n`` boxes with one lever each, in turn: a rocker on the front face (pivot at its middle, about x, range
    0.3-1 rad centred on upright), a lever lying on the top face (pivot at one end, lifting 0.5-1.4 rad) and a lever
    on a side face swinging in that face's plane (pivot at its lower end, 0.5-1.4 rad). Written under ``Remote``."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        spec = ArticulationSpec("Remote")
        w, d, h = rng.uniform(0.25, 0.45), rng.uniform(0.15, 0.3), rng.uniform(0.12, 0.3)
        spec.add_box("base", (w, d, h), (0, 0, h / 2))
        x = rng.uniform(-0.25, 0.25) * w
        if i % 3 == 0:
            length, width, thick = rng.uniform(0.04, 0.10), rng.uniform(0.02, 0.04), rng.uniform(0.008, 0.015)
            z, turn = h * rng.uniform(0.4, 0.6), rng.uniform(0.3, 1.0)
            y = -d / 2 - (length / 2) * np.sin(turn) - thick / 2 - 0.003  # clear of the face at either end
            spec.add_link(
                "link_0", "base", "revolute", (x, y, z), axis=(1, 0, 0), limits=(-turn / 2, turn / 2), semantic="toggle"
            )
            spec.add_box("link_0", (width, thick, length), (x, y, z), role="handle")
        elif i % 3 == 1:
            length, width, thick = rng.uniform(0.05, 0.12), rng.uniform(0.015, 0.03), rng.uniform(0.008, 0.015)
            y = rng.uniform(-0.2, 0.0) * d
            spec.add_link(
                "link_0",
                "base",
                "revolute",
                (x, y, h),
                axis=(1, 0, 0),
                limits=(0.0, rng.uniform(0.5, 1.4)),
                semantic="lever",
            )
            spec.add_box("link_0", (width, length, thick), (x, y + length / 2, h + thick / 2 + 0.001), role="handle")
        else:
            length, width, thick = rng.uniform(0.05, 0.12), rng.uniform(0.015, 0.03), rng.uniform(0.01, 0.02)
            z = h * rng.uniform(0.3, 0.5)
            spec.add_link(
                "link_0",
                "base",
                "revolute",
                (w / 2, 0.0, z),
                axis=(1, 0, 0),
                limits=(0.0, rng.uniform(0.5, 1.4)),
                semantic="lever",
            )
            spec.add_box(
                "link_0",
                (thick, width, length),
                (w / 2 + thick / 2 + 0.001, 0.0, z + length / 2 - width / 2),
                role="handle",
            )
        spec.write(root / "Remote" / f"lever{i}", {"source": "procedural", "instance": f"lever{i}"})


def test_the_lever_probe_validates(tmp_path):
    levers(tmp_path, n=3)
    instances = list_instances(str(tmp_path), "val_novel")
    assert len(instances) == 3
    scene = ArticulatedScene(lights=False)
    for instance in instances:
        report = V.validate_instance(instance, scene=scene)
        assert report.ok, report.problems
