"""Phone: a flip phone lying on its back; the keypad half is the base, the screen half is hinged at its back edge."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    length, w = rng.uniform(0.5, 0.65), rng.uniform(0.25, 0.33)
    tb = rng.uniform(0.05, 0.07)
    tt = rng.uniform(0.7, 0.9) * tb  # thinner screen half, so it clears the floor when flipped far back
    gap = 0.008
    spec = ArticulationSpec("Phone")
    spec.add_box("base", (w, length, tb), (0, 0, tb / 2))
    # Keypad: a grid of low keys on the front part, a round navigation button behind it.
    rows, cols = int(rng.integers(4, 6)), 3
    kx, ky = 0.7 * w / cols, 0.5 * length / rows
    for r in range(rows):
        for c in range(cols):
            centre = (-0.35 * w + (c + 0.5) * kx, -0.45 * length + (r + 0.5) * ky, tb + 0.0015)
            spec.add_box("base", (0.75 * kx, 0.7 * ky, 0.003), centre, role="handle")
    spec.add_cylinder("base", 0.12 * w, 0.003, (0, 0.15 * length, tb + 0.0015), role="handle")
    # Hinge on the back edge at the seam; about -x the screen half's front edge rises and folds over backwards.
    seam = tb + gap / 2
    spec.add_link(
        "link_0",
        "base",
        "revolute",
        (0, length / 2, seam),
        axis=(-1, 0, 0),
        limits=(0.0, rng.uniform(2.5, 2.9)),
        semantic="lid",
    )
    spec.add_box("link_0", (w, length, tt), (0, 0, tb + gap + tt / 2))
    spec.add_box("link_0", (0.8 * w, 0.55 * length, 0.002), (0, -0.05 * length, tb + gap - 0.001), role="glass")
    return spec
