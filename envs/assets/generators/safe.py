"""Safe: a thick-walled hollow box with 0-2 shelves and a front door on a vertical side hinge, with dial and lever."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d, h = rng.uniform(0.45, 0.7), rng.uniform(0.4, 0.6), rng.uniform(0.5, 0.9)
    wall, door_t, gap = rng.uniform(0.04, 0.07), rng.uniform(0.05, 0.08), 0.005
    spec = ArticulationSpec("Safe")
    spec.add_hollow_box("base", (w, d, h), (0, 0, h / 2), wall, open_side="-y")
    n_shelves = int(rng.integers(0, 3))
    for k in range(n_shelves):
        z = wall + (h - 2 * wall) * (k + 1) / (n_shelves + 1)
        spec.add_box("base", (w - 2 * wall, d - 2 * wall, 0.015), (0, 0, z))
    sign = 1.0 if rng.random() < 0.5 else -1.0  # hinge on the +x (-x) edge
    front = -d / 2 - gap - door_t
    # Hinge on the door's back face edge (flush with the body), so the open door stays against the body;
    # about +z (-z) the free edge swings toward -y.
    spec.add_link(
        "link_0",
        "base",
        "revolute",
        (sign * (w / 2 - gap), front + door_t, h / 2),
        axis=(0, 0, sign),
        limits=(0.0, rng.uniform(1.4, 1.9)),
        semantic="door",
    )
    spec.add_box("link_0", (w - 2 * gap, door_t, h - 2 * gap), (0, front + door_t / 2, h / 2))
    # Dial in the upper middle, a hub with a horizontal lever below it toward the free edge.
    r_dial = rng.uniform(0.04, 0.06)
    xd, zd = -sign * rng.uniform(0.0, 0.15) * w, rng.uniform(0.55, 0.7) * h
    spec.add_cylinder("link_0", r_dial, 0.025, (xd, front - 0.0125, zd), axis="y", role="handle")
    spec.add_cylinder("link_0", 0.02, 0.04, (xd, front - 0.02, zd - 0.15 * h), axis="y", role="handle")
    lever = rng.uniform(0.2, 0.3) * w
    spec.add_box("link_0", (lever, 0.02, 0.025), (xd - sign * lever / 2, front - 0.05, zd - 0.15 * h), role="handle")
    return spec
