"""Dishwasher: a hollow tub on a recessed plinth, a drop-down door hinged at its bottom edge, 0-2 sliding racks."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d, h = rng.uniform(0.5, 0.62), rng.uniform(0.5, 0.62), rng.uniform(0.7, 0.88)
    plinth = rng.uniform(0.07, 0.1)
    wall, door_t, gap = 0.02, rng.uniform(0.035, 0.05), 0.005
    spec = ArticulationSpec("Dishwasher")
    spec.add_box("base", (w - 0.04, d - 0.06, plinth), (0, 0.03, plinth / 2))
    spec.add_hollow_box("base", (w, d, h - plinth), (0, 0, (h + plinth) / 2), wall, open_side="-y")
    # Hinge on the door's back bottom edge (against the tub); about +x the top edge swings toward -y and down to
    # horizontal, the door's thickness ending below the hinge line.
    back = -d / 2 - gap
    z0 = plinth + gap
    dh = h - gap - z0
    spec.add_link(
        "link_0",
        "base",
        "revolute",
        (0, back, z0),
        axis=(1, 0, 0),
        limits=(0.0, rng.uniform(1.5, 1.57)),
        semantic="door",
    )
    spec.add_box("link_0", (w - 2 * gap, door_t, dh), (0, back - door_t / 2, z0 + dh / 2))
    spec.add_box("link_0", (w - 2 * gap, 0.004, 0.07), (0, back - door_t - 0.002, h - gap - 0.035), role="handle")
    spec.add_box("link_0", (0.5 * w, 0.025, 0.02), (0, back - door_t - 0.0125, h - gap - 0.1), role="handle")
    # Racks: trays sliding toward -y; the lower one clears the open door lying at the hinge height.
    n_racks = int(rng.integers(0, 3))
    inner_h = h - plinth - 2 * wall
    rack_d = d - wall - 0.03
    rack_y = -d / 2 + 0.01 + rack_d / 2
    bottoms = [z0 + door_t + 0.04, plinth + wall + 0.55 * inner_h][:n_racks]
    for i, zb in enumerate(bottoms):
        rh = rng.uniform(0.1, 0.14) if i == 0 else min(rng.uniform(0.1, 0.14), h - wall - 0.02 - zb)
        name = f"link_{i + 1}"
        spec.add_link(
            name,
            "base",
            "prismatic",
            (0, rack_y, zb),
            axis=(0, -1, 0),
            limits=(0.0, rng.uniform(0.55, 0.75) * rack_d),
            semantic="drawer",
        )
        spec.add_hollow_box(name, (w - 2 * wall - 0.02, rack_d, rh), (0, rack_y, zb + rh / 2), 0.01, open_side="+z")
    return spec
