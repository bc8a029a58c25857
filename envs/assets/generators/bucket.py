"""Bucket (scaled up): a round pail open at the top, tapered (3-5 stacked tubes of growing radius) with a rim bead,
or a square pail (hollow box), and a bail handle: a U of thin bars (1.6-2.4 cm) with an optional round grip,
pivoting on pins in two ears on opposite sides (+-x) of the rim. Some have a lid hinged at the back of the rim.
PartNet-Mobility's Buckets are mostly round pails with a wire bail, a few square ones and a few with lids.

- bail standing up over the top at q = 0: revolute about x through the two pivots, range +-1.2-1.45 rad (down to
  either side);
- bail lying on the front side (toward -y) at q = 0: revolute about -x, range 0..2.6-2.9 rad, over the top to the
  back side, or 0..1.5-1.7 rad (to upright) when there is a lid;
- lid: revolute about -x at the back edge of the rim, 0..1.3-1.8 rad (its front rises).
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    h, wall, gap = rng.uniform(0.35, 0.6), 0.012, 0.005
    spec = ArticulationSpec("Bucket")
    if rng.random() < 0.3:
        a = rng.uniform(0.3, 0.45)
        half = a / 2  # half extent in x and y at the rim
        spec.add_hollow_box("base", (a, a, h), (0, 0, h / 2), wall, open_side="+z")
        for s in (-1, 1):  # rim band
            spec.add_box("base", (a + 0.02, 0.02, 0.03), (0, s * (half + 0.005), h - 0.015))
            spec.add_box("base", (0.02, a + 0.02, 0.03), (s * (half + 0.005), 0, h - 0.015))
        round_pail = False
    else:
        r_top = rng.uniform(0.17, 0.28)
        r_bot, n = r_top * rng.uniform(0.72, 0.92), int(rng.integers(3, 6))
        step, seg = (r_top - r_bot) / n, h / n
        for i in range(n):  # each tube overlaps the one below so no slit shows between them
            r = r_bot + step * (i + 1)
            spec.add_tube("base", r - step - wall, r, seg, (0, 0, seg * (i + 0.5)), sections=32)
        spec.add_cylinder("base", r_bot, 0.015, (0, 0, 0.0075), sections=32)
        spec.add_tube("base", r_top - wall, r_top + 0.012, 0.025, (0, 0, h - 0.0125), sections=32)  # rim bead
        half = r_top + 0.01
        round_pail = True

    # Ears on +-x just under the rim, a pin through each; the bail's side bars turn outside the ears.
    g = rng.uniform(0.016, 0.024)  # bail bar thickness
    zp = h - rng.uniform(0.03, 0.06)
    x_ear, x_bar = half + 0.012, half + 0.024 + g / 2
    for s in (-1, 1):
        spec.add_box("base", (0.024, 0.05, 0.07), (s * half, 0, zp))
        spec.add_cylinder(
            "base", 0.008, x_bar - x_ear + g, (s * (x_ear + x_bar) / 2, 0, zp), axis="x", role="handle", sections=12
        )
    reach = np.hypot(half + 0.02, h - zp + 0.04)  # the bail clears the rim as it swings over
    ls = reach * rng.uniform(1.1, 1.35)
    lid = rng.random() < 0.3
    upright = not lid and rng.random() < 0.5
    if upright:
        swing = rng.uniform(1.2, 1.45)
        spec.add_link(
            "link_0", "base", "revolute", (0, 0, zp), axis=(1, 0, 0), limits=(-swing, swing), semantic="handle"
        )
        for s in (-1, 1):
            spec.add_box("link_0", (g, g, ls), (s * x_bar, 0, zp + ls / 2), role="handle")
        spec.add_box("link_0", (2 * x_bar + g, g, g), (0, 0, zp + ls), role="handle")
        grip_at = (0.0, 0.0, zp + ls)
    else:
        upper = rng.uniform(1.5, 1.7) if lid else rng.uniform(2.6, 2.9)
        spec.add_link("link_0", "base", "revolute", (0, 0, zp), axis=(-1, 0, 0), limits=(0.0, upper), semantic="handle")
        for s in (-1, 1):
            spec.add_box("link_0", (g, ls, g), (s * x_bar, -ls / 2, zp), role="handle")
        spec.add_box("link_0", (2 * x_bar + g, g, g), (0, -ls, zp), role="handle")
        grip_at = (0.0, -ls, zp)
    if rng.random() < 0.6:  # a round grip on the middle of the bail
        spec.add_cylinder(
            "link_0", g * rng.uniform(0.9, 1.2), rng.uniform(0.1, 0.16), grip_at, axis="x", role="handle", sections=16
        )

    if lid:
        lt = rng.uniform(0.015, 0.025)
        z0 = h + gap
        spec.add_box("base", (0.08, 0.02, 0.03), (0, half + 0.005, h - 0.01))  # hinge block
        spec.add_link(
            "link_1",
            "base",
            "revolute",
            (0, half + 0.01, z0),
            axis=(-1, 0, 0),
            limits=(0.0, rng.uniform(1.3, 1.8)),
            semantic="lid",
        )
        if round_pail:
            spec.add_cylinder("link_1", half + 0.005, lt, (0, 0, z0 + lt / 2), sections=32)
        else:
            spec.add_box("link_1", (2 * half + 0.03, 2 * half + 0.03, lt), (0, 0, z0 + lt / 2))
        spec.add_box("link_1", (0.1, 0.03, 0.02), (0, -half + 0.03, z0 + lt + 0.01), role="handle")
    return spec
