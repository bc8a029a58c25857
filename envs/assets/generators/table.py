"""Table: a tabletop on four legs with a drawer housing under the top holding 1-3 side-by-side drawers."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d, h = rng.uniform(0.8, 1.1), rng.uniform(0.5, 0.7), rng.uniform(0.55, 0.75)
    top_t, leg, inset = rng.uniform(0.03, 0.045), rng.uniform(0.04, 0.06), 0.03
    wall, gap, front_t = 0.015, 0.005, 0.02
    spec = ArticulationSpec("Table")
    spec.add_box("base", (w, d, top_t), (0, 0, h - top_t / 2))
    for sx in (-1, 1):
        for sy in (-1, 1):
            spec.add_box(
                "base",
                (leg, leg, h - top_t),
                (sx * (w / 2 - inset - leg / 2), sy * (d / 2 - inset - leg / 2), (h - top_t) / 2),
            )
    # Drawer housing between the legs, open at the front, with vertical dividers.
    hw, hd, hh = w - 2 * (inset + leg), d - 2 * inset, rng.uniform(0.1, 0.16)
    hz = h - top_t - hh / 2
    spec.add_hollow_box("base", (hw, hd, hh), (0, 0, hz), wall, open_side="-y")
    n = int(rng.integers(1, 4))
    cell = (hw - 2 * wall - (n - 1) * wall) / n
    depth = hd - wall - 0.02
    back = -hd / 2 - gap  # back face of the drawer fronts
    for i in range(n):
        x = -hw / 2 + wall + cell / 2 + i * (cell + wall)
        if i:
            spec.add_box("base", (wall, hd - wall, hh - 2 * wall), (x - cell / 2 - wall / 2, -wall / 2, hz))
        name = f"link_{i}"
        spec.add_link(
            name,
            "base",
            "prismatic",
            (x, back - front_t / 2, hz),
            axis=(0, -1, 0),
            limits=(0.0, rng.uniform(0.6, 0.85) * depth),
            semantic="drawer",
        )
        spec.add_box(name, (cell + wall - 2 * gap, front_t, hh - 2 * gap), (x, back - front_t / 2, hz))
        bh = hh - 2 * wall - 2 * gap
        spec.add_hollow_box(name, (cell - 2 * gap, depth, bh), (x, back + depth / 2, hz), 0.01, open_side="+z")
        spec.add_box(name, (min(0.12, 0.4 * cell), 0.02, 0.02), (x, back - front_t - 0.01, hz), role="handle")
    return spec
