"""Microwave: a hollow box with a cooking cavity and a control-panel strip, and a door hinged on a vertical side edge
(the side away from the panel); optional handle, turntable and feet."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d, h = rng.uniform(0.5, 0.75), rng.uniform(0.35, 0.5), rng.uniform(0.3, 0.45)
    wall, door_t, gap = 0.015, rng.uniform(0.025, 0.04), 0.005
    feet = rng.uniform(0.01, 0.025) if rng.random() < 0.6 else 0.0
    pw = w * rng.uniform(0.2, 0.3)  # control panel width
    ps = 1.0 if rng.random() < 0.75 else -1.0  # panel on the +x (right) or -x side; the door hinges on the other
    z0, z1 = feet, feet + h
    spec = ArticulationSpec("Microwave")
    spec.add_hollow_box("base", (w, d, h), (0, 0, (z0 + z1) / 2), wall, open_side="-y")
    if feet:
        for sx in (-1, 1):
            for sy in (-1, 1):
                spec.add_box("base", (0.04, 0.04, feet), (sx * (w / 2 - 0.05), sy * (d / 2 - 0.05), feet / 2))
    # Partition between cavity and electronics, and the panel face in the door's plane.
    xp = ps * (w / 2 - pw)
    spec.add_box("base", (wall, d - wall, h - 2 * wall), (xp, wall / 2, (z0 + z1) / 2))
    yf = -d / 2 - door_t / 2
    spec.add_box("base", (pw, door_t, h), (ps * (w - pw) / 2, yf, (z0 + z1) / 2))
    spec.add_box(
        "base", (pw * 0.7, 0.004, h * 0.12), (ps * (w - pw) / 2, yf - door_t / 2 - 0.002, z1 - h * 0.15), role="glass"
    )  # display
    for k in range(int(rng.integers(2, 7))):  # buttons
        spec.add_box(
            "base",
            (pw * 0.5, 0.008, h * 0.06),
            (ps * (w - pw) / 2, yf - door_t / 2 - 0.004, z1 - h * (0.32 + 0.1 * k)),
            role="handle",
        )
    cavity_c = -ps * pw / 2
    if rng.random() < 0.7:  # turntable
        spec.add_cylinder("base", min(w - pw, d) * 0.35, 0.01, (cavity_c, 0, z0 + wall + 0.015), role="glass")

    # Door over the cavity, hinged at its outer front corner; opening swings the free edge toward -y:
    # about -z for a hinge on the -x side, +z for the +x side.
    hinge = (-ps * w / 2, -d / 2 - door_t, z0)
    dw = w - pw - gap
    spec.add_link(
        "link_0", "base", "revolute", hinge, axis=(0, 0, -ps), limits=(0.0, rng.uniform(1.3, 1.8)), semantic="door"
    )
    dc = -ps * (w / 2 - dw / 2)
    spec.add_box("link_0", (dw, door_t, h - 2 * gap), (dc, yf, (z0 + z1) / 2))
    spec.add_box(
        "link_0",
        (dw * 0.65, 0.004, h * 0.6),
        (dc + ps * dw * 0.05, yf - door_t / 2 - 0.002, (z0 + z1) / 2),
        role="glass",
    )
    if rng.random() < 0.6:
        spec.add_box(
            "link_0", (0.02, 0.035, h * 0.6), (xp - ps * 0.04, yf - door_t / 2 - 0.0175, (z0 + z1) / 2), role="handle"
        )
    return spec
