"""WashingMachine: a front loader with a porthole door on a vertical side hinge, or a top loader with a back lid."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d, h = rng.uniform(0.55, 0.65), rng.uniform(0.5, 0.62), rng.uniform(0.75, 0.9)
    wall, gap = 0.02, 0.005
    spec = ArticulationSpec("WashingMachine")
    if rng.random() < 0.7:
        _front_loader(spec, rng, w, d, h, wall, gap)
    else:
        _top_loader(spec, rng, w, d, h, wall, gap)
    return spec


def _front_loader(
    spec: ArticulationSpec, rng: np.random.Generator, w: float, d: float, h: float, wall: float, gap: float
) -> None:
    spec.add_hollow_box("base", (w, d, h), (0, 0, h / 2), wall, open_side="-y")
    r, cz = rng.uniform(0.17, 0.21), rng.uniform(0.42, 0.5) * h
    a = 0.68 * r  # half-side of the square opening, hidden behind the round door
    # Front panel: four plates around the opening.
    y = -d / 2 + wall / 2
    side = w / 2 - a
    for sx in (-1, 1):
        spec.add_box("base", (side, wall, h), (sx * (a + side / 2), y, h / 2))
    spec.add_box("base", (2 * a, wall, cz - a), (0, y, (cz - a) / 2))
    spec.add_box("base", (2 * a, wall, h - cz - a), (0, y, (h + cz + a) / 2))
    spec.add_box("base", (0.25 * w, 0.01, 0.06), (-0.2 * w, -d / 2 - 0.005, h - 0.06), role="glass")
    spec.add_cylinder("base", 0.03, 0.025, (0.25 * w, -d / 2 - 0.0125, h - 0.06), axis="y", role="handle")
    t = rng.uniform(0.04, 0.06)
    front = -d / 2 - gap - t
    sign = 1.0 if rng.random() < 0.5 else -1.0  # hinge on the +x (-x) edge of the door
    # Hinge on the door's back face edge, against the front panel; about +z (-z) the free edge swings toward -y.
    spec.add_link(
        "link_0",
        "base",
        "revolute",
        (sign * r, front + t, cz),
        axis=(0, 0, sign),
        limits=(0.0, rng.uniform(1.4, 1.9)),
        semantic="door",
    )
    if rng.random() < 0.7:
        spec.add_cylinder("link_0", r, t, (0, front + t / 2, cz), axis="y", sections=32)
    else:
        spec.add_box("link_0", (2 * r, t, 2 * r), (0, front + t / 2, cz))
    spec.add_cylinder("link_0", 0.72 * r, 0.012, (0, front - 0.005, cz), axis="y", role="glass", sections=32)
    spec.add_box("link_0", (0.03, 0.04, 0.12), (-sign * (r - 0.04), front - 0.02, cz), role="handle")


def _top_loader(
    spec: ArticulationSpec, rng: np.random.Generator, w: float, d: float, h: float, wall: float, gap: float
) -> None:
    spec.add_hollow_box("base", (w, d, h), (0, 0, h / 2), wall, open_side="+z")
    spec.add_tube("base", 0.38 * min(w, d), 0.38 * min(w, d) + 0.01, 0.8 * h, (0, 0, 0.5 * h), sections=32)
    pd, ph = rng.uniform(0.08, 0.12), rng.uniform(0.08, 0.12)
    spec.add_box("base", (w, pd, ph), (0, d / 2 - pd / 2, h + ph / 2))
    for x in (-0.3 * w, 0.3 * w):
        spec.add_cylinder("base", 0.025, 0.02, (x, d / 2 - pd / 2, h + ph + 0.01), role="handle")
    t = rng.uniform(0.02, 0.03)
    hinge_y, top = d / 2 - pd - gap, h + gap + t
    lid_d = hinge_y + d / 2
    # Hinge on the lid's top back edge, in front of the panel; about -x the front edge rises.
    spec.add_link(
        "link_0",
        "base",
        "revolute",
        (0, hinge_y, top),
        axis=(-1, 0, 0),
        limits=(0.0, rng.uniform(1.2, 1.55)),
        semantic="lid",
    )
    spec.add_box("link_0", (w - 2 * gap, lid_d, t), (0, hinge_y - lid_d / 2, top - t / 2))
    spec.add_box("link_0", (0.2 * w, 0.025, 0.015), (0, -d / 2 - 0.0125, top - t / 2), role="handle")
