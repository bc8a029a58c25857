"""Kettle (scaled up): a round hollow body (tube and bottom, optional shoulder and neck), a side handle, a spout
opposite it, optionally an electric base plate, and a lid hinged at its handle-side edge that flips up."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    r, hb, wall, gap = rng.uniform(0.17, 0.26), rng.uniform(0.45, 0.7), 0.012, 0.005
    u = np.array([(0, 1), (1, 0), (-1, 0)][int(rng.integers(3))], float)  # handle direction in xy
    spec = ArticulationSpec("Kettle")

    def at(radial: float, z: float) -> tuple[float, float, float]:
        return (u[0] * radial, u[1] * radial, z)

    def size(along: float, across: float, tall: float) -> tuple[float, float, float]:
        return (along, across, tall) if u[0] else (across, along, tall)

    z0 = 0.0
    if rng.random() < 0.5:  # electric base plate
        z0 = rng.uniform(0.025, 0.04)
        spec.add_cylinder("base", r + 0.02, z0, (0, 0, z0 / 2), sections=24)
    spec.add_tube("base", r - wall, r, hb, (0, 0, z0 + hb / 2))
    spec.add_cylinder("base", r - wall, 0.015, (0, 0, z0 + 0.0075), sections=24)
    top, rn = z0 + hb, r
    if rng.random() < 0.6:  # shoulder ring and a narrower neck
        rn, hn = r * rng.uniform(0.6, 0.8), rng.uniform(0.03, 0.07)
        spec.add_tube("base", rn - wall, r, wall, (0, 0, top + wall / 2))
        spec.add_tube("base", rn - wall, rn, hn, (0, 0, top + hn / 2))
        top += hn
    # Handle on the +u side: a grip joined to the body by two struts, kept below the lid.
    ho, g = rng.uniform(0.07, 0.11), 0.03
    zg0, zg1 = z0 + hb * rng.uniform(0.15, 0.35), z0 + hb - 0.03
    spec.add_box("base", size(g, g, zg1 - zg0 + g), at(r + ho, (zg0 + zg1) / 2), role="handle")
    for zs in (zg0, zg1):
        spec.add_box("base", size(ho + 0.01, g, g), at(r - 0.01 + (ho + 0.01) / 2, zs), role="handle")
    # Spout on the -u side: a horizontal pipe from the body and a rising open tip.
    rs, sl, zs = rng.uniform(0.02, 0.035), rng.uniform(0.08, 0.15), z0 + hb * rng.uniform(0.3, 0.5)
    spec.add_cylinder("base", rs, sl + 0.02, at(-(r + sl / 2 - 0.01), zs), axis="x" if u[0] else "y", sections=12)
    tip_h = top - 0.03 - zs
    spec.add_tube("base", rs - 0.008, rs, tip_h, at(-(r + sl), zs + tip_h / 2), sections=12)

    # Lid on the rim, hinged at its +u edge; rotating about z x u lifts the far edge up toward the handle side.
    rl, lt = rn + 0.008, rng.uniform(0.015, 0.025)
    spec.add_link(
        "link_0",
        "base",
        "revolute",
        at(rl, top + gap),
        axis=tuple(np.cross((0, 0, 1), (*u, 0))),
        limits=(0.0, rng.uniform(1.2, 1.9)),
        semantic="lid",
    )
    spec.add_cylinder("link_0", rl, lt, (0, 0, top + gap + lt / 2), sections=24)
    spec.add_cylinder("link_0", 0.025, 0.03, (0, 0, top + gap + lt + 0.015), role="handle", sections=12)  # knob
    return spec
