"""Refrigerator: a hollow cabinet with one door, or a fridge door above a freezer door; vertical hinges."""

from __future__ import annotations

import itertools

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d, h = rng.uniform(0.45, 0.65), rng.uniform(0.45, 0.6), rng.uniform(0.8, 1.05)
    wall, door_t = 0.03, 0.04
    spec = ArticulationSpec("Refrigerator")
    spec.add_hollow_box("base", (w, d, h), (0, 0, h / 2), wall, open_side="-y")
    two_doors = rng.random() < 0.5
    splits = [0.0, rng.uniform(0.3, 0.4) * h, h] if two_doors else [0.0, h]
    hinge_right = rng.random() < 0.5  # hinge on +x edge, handle on -x edge
    sign = 1.0 if hinge_right else -1.0
    for i, (z0, z1) in enumerate(itertools.pairwise(splits)):
        name = f"link_{i}"
        hinge = (sign * w / 2, -d / 2 - door_t / 2, 0.0)
        # Opening swings the free edge toward -y (outward): about +z for a right hinge, -z for a left one.
        spec.add_link(
            name, "base", "revolute", hinge, axis=(0, 0, sign), limits=(0.0, rng.uniform(1.5, 2.0)), semantic="door"
        )
        gap = 0.005
        spec.add_box(name, (w, door_t, z1 - z0 - 2 * gap), (0, hinge[1], (z0 + z1) / 2))
        hz = (z0 + z1) / 2 if two_doors and i == 0 else z0 + 0.6 * (z1 - z0)
        hl = min(0.25, 0.5 * (z1 - z0))
        spec.add_box(name, (0.025, 0.04, hl), (-sign * (w / 2 - 0.05), hinge[1] - door_t / 2 - 0.02, hz), role="handle")
    return spec
