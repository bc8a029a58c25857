"""Door: a free-standing frame (feet, threshold, two posts, lintel) with a leaf on a vertical hinge at one side."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, h = rng.uniform(0.45, 0.6), rng.uniform(0.85, 0.97)  # clear opening
    post, depth, lintel = rng.uniform(0.05, 0.08), rng.uniform(0.08, 0.12), rng.uniform(0.05, 0.08)
    plate, t, gap = 0.02, rng.uniform(0.035, 0.05), 0.005
    spec = ArticulationSpec("Door")
    spec.add_box("base", (w, depth, plate), (0, 0, plate / 2))
    for sx in (-1, 1):
        x = sx * (w / 2 + post / 2)
        spec.add_box("base", (post + 0.04, 0.35, plate), (x, 0, plate / 2))
        spec.add_box("base", (post, depth, h), (x, 0, plate + h / 2))
    spec.add_box("base", (w + 2 * post, depth, lintel), (0, 0, plate + h + lintel / 2))
    sign = 1.0 if rng.random() < 0.5 else -1.0  # hinge on the +x (-x) post
    front = -t / 2
    z0, lh = plate + gap, h - 2 * gap
    # Hinge on the leaf's front face edge; about +z (-z) the free edge swings toward -y.
    spec.add_link(
        "link_0",
        "base",
        "revolute",
        (sign * (w / 2 - gap), front, z0),
        axis=(0, 0, sign),
        limits=(0.0, rng.uniform(1.2, 1.7)),
        semantic="door",
    )
    lw = w - 2 * gap
    spec.add_box("link_0", (lw, t, lh), (0, 0, z0 + lh / 2))
    n_panels = int(rng.integers(0, 3))  # raised panels on the front face
    for k in range(n_panels):
        zc = z0 + (k + 0.5) / n_panels * lh
        spec.add_box("link_0", (0.6 * lw, 0.006, 0.8 * lh / n_panels), (0, front - 0.003, zc))
    # Lever handles on both faces near the free edge.
    xh, zh = -sign * (w / 2 - 0.07), z0 + rng.uniform(0.45, 0.52) * lh
    for face in (-1, 1):
        y = face * (t / 2 + 0.02)
        spec.add_cylinder("link_0", 0.02, 0.04, (xh, y, zh), axis="y", role="handle")
        spec.add_box("link_0", (0.1, 0.02, 0.02), (xh + sign * 0.04, y + face * 0.02, zh), role="handle")
    return spec
