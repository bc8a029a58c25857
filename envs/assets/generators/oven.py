"""Oven: a hollow range on feet with a knob panel on top; one oven door, two stacked ones, or a door over a drawer."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d, h = rng.uniform(0.5, 0.75), rng.uniform(0.5, 0.65), rng.uniform(0.65, 0.95)
    foot, panel = rng.uniform(0.06, 0.1), rng.uniform(0.08, 0.12)
    wall, door_t, gap = 0.02, rng.uniform(0.035, 0.05), 0.005
    foot = max(foot, door_t + 0.045)  # a lower door open flat hangs door_t + its 3 cm handle below the hinge
    spec = ArticulationSpec("Oven")
    spec.add_hollow_box("base", (w, d, h - foot), (0, 0, (h + foot) / 2), wall, open_side="-y")
    for sx in (-1, 1):
        for sy in (-1, 1):
            spec.add_cylinder("base", 0.025, foot, (sx * (w / 2 - 0.05), sy * (d / 2 - 0.05), foot / 2))
    spec.add_box("base", (w, wall, panel), (0, -d / 2 + wall / 2, h - panel / 2))
    n_knobs = int(rng.integers(2, 6))
    for k in range(n_knobs):
        x = (k + 0.5 - n_knobs / 2) * min(0.1, 0.8 * w / n_knobs)
        spec.add_cylinder("base", 0.022, 0.025, (x, -d / 2 - 0.0125, h - panel / 2), axis="y", role="handle")
    layout = ("single", "double", "drawer")[int(rng.integers(0, 3))]
    top = h - panel
    split = foot + rng.uniform(0.42, 0.55) * (top - foot) if layout == "double" else foot + rng.uniform(0.14, 0.2)
    if layout != "single":
        spec.add_box("base", (w - 2 * wall, d - wall, wall), (0, -wall / 2, split))
    doors = {"single": [(foot, top)], "double": [(foot, split), (split, top)], "drawer": [(split, top)]}[layout]
    back = -d / 2 - gap
    front = back - door_t
    for i, (z0, z1) in enumerate(doors):
        name, dh = f"link_{i}", z1 - z0 - 2 * gap
        # Hinge on the door's back bottom edge (against the body); about +x the top edge swings toward -y and down
        # to horizontal.
        spec.add_link(
            name,
            "base",
            "revolute",
            (0, back, z0 + gap),
            axis=(1, 0, 0),
            limits=(0.0, rng.uniform(1.4, 1.57)),
            semantic="door",
        )
        spec.add_box(name, (w - 2 * gap, door_t, dh), (0, back - door_t / 2, z0 + gap + dh / 2))
        spec.add_box(name, (0.6 * w, 0.004, 0.45 * dh), (0, front - 0.002, z0 + gap + 0.45 * dh), role="glass")
        zh = z0 + gap + dh - 0.04
        for sx in (-1, 1):
            spec.add_box(name, (0.02, 0.03, 0.02), (sx * 0.3 * w, front - 0.015, zh), role="handle")
        spec.add_box(name, (0.7 * w, 0.02, 0.025), (0, front - 0.04, zh), role="handle")
    if layout == "drawer":
        # Warming drawer: front plate and an open-topped tray sliding toward -y.
        name, fh = f"link_{len(doors)}", split - foot - 2 * gap
        depth = d - wall - 0.03
        spec.add_link(
            name,
            "base",
            "prismatic",
            (0, back - door_t / 2, foot + gap + fh / 2),
            axis=(0, -1, 0),
            limits=(0.0, rng.uniform(0.6, 0.8) * depth),
            semantic="drawer",
        )
        spec.add_box(name, (w - 2 * gap, door_t, fh), (0, back - door_t / 2, foot + gap + fh / 2))
        tray_h = split - foot - 1.5 * wall - 2 * gap
        tray_c = (0, back + depth / 2, foot + wall + gap + tray_h / 2)
        spec.add_hollow_box(name, (w - 2 * wall - 0.01, depth, tray_h), tray_c, 0.01, open_side="+z")
        spec.add_box(name, (0.5 * w, 0.02, 0.02), (0, front - 0.02, foot + gap + fh / 2), role="handle")
    return spec
