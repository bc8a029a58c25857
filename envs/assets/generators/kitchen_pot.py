"""KitchenPot: a pot (wall tube, bottom disc, side or long handles) with a lid that lifts straight up."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    r, h = rng.uniform(0.2, 0.3), rng.uniform(0.18, 0.32)
    wall, bottom, gap = rng.uniform(0.01, 0.015), 0.015, 0.005
    spec = ArticulationSpec("KitchenPot")
    spec.add_cylinder("base", r, bottom, (0, 0, bottom / 2), sections=32)
    spec.add_tube("base", r - wall, r, h - bottom, (0, 0, (h + bottom) / 2), sections=32)
    if rng.random() < 0.7:  # two loop handles on the sides
        hl = rng.uniform(0.05, 0.08)
        for sx in (-1, 1):
            spec.add_box("base", (hl, 0.1, 0.02), (sx * (r + hl / 2 - 0.003), 0, h - 0.04), role="handle")
    else:  # one long saucepan handle
        hl = rng.uniform(0.22, 0.32)
        spec.add_box("base", (hl, 0.04, 0.03), (r + hl / 2 - 0.003, 0, h - 0.04), role="handle")
    # Lid: a disc resting on the rim with a centring lip inside the wall; slides up along +z.
    lid_t = rng.uniform(0.012, 0.02)
    z0 = h + gap
    spec.add_link(
        "link_0", "base", "prismatic", (0, 0, z0), axis=(0, 0, 1), limits=(0.0, rng.uniform(0.12, 0.25)), semantic="lid"
    )
    spec.add_cylinder("link_0", r + 0.01, lid_t, (0, 0, z0 + lid_t / 2), sections=32)
    spec.add_tube("link_0", r - wall - 0.025, r - wall - 0.008, 0.02, (0, 0, z0 - 0.01), sections=32)
    if rng.random() < 0.7:
        spec.add_cylinder("link_0", 0.03, 0.035, (0, 0, z0 + lid_t + 0.0175), role="handle")
    else:
        spec.add_box("link_0", (0.14, 0.025, 0.03), (0, 0, z0 + lid_t + 0.015), role="handle")
    return spec
