"""Stapler (scaled up): a base plate with an anvil and rear hinge cheeks, and a top arm hinged at the back.

Some instances are two-piece: the arm is a staple magazine with a cover hinged on the same axis as a child link, so
lifting the magazine carries the cover, and the cover can also be lifted alone to load staples.
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    length = rng.uniform(0.6, 0.9)
    wb, hb = length * rng.uniform(0.17, 0.24), length * rng.uniform(0.03, 0.05)
    wa, ta = wb * rng.uniform(0.65, 0.8), length * rng.uniform(0.07, 0.1)
    gap = 0.005
    spec = ArticulationSpec("Stapler")
    spec.add_box("base", (wb, length, hb), (0, 0, hb / 2))
    # Anvil plate near the front, under the arm's nose.
    spec.add_box("base", (wa * 0.6, length * 0.12, 0.004), (0, -length * 0.38, hb + 0.002), role="handle")

    # Hinge axis near the back, at the arm's mid-thickness; the arm's back end is a cylinder around the axis, so it
    # turns in place. Cheeks on the base flank the arm's back end.
    r = ta / 2
    y_h = length / 2 - r - length * rng.uniform(0.02, 0.06)
    z_h = hb + 0.004 + length * rng.uniform(0.01, 0.03) + r
    cheek_t = (wb - wa) / 2 - gap
    for s in (-1, 1):
        spec.add_box("base", (cheek_t, 2.4 * r, z_h - hb), (s * (wb - cheek_t) / 2, y_h, (z_h + hb) / 2))
        spec.add_cylinder("base", r * 0.5, 0.008, (s * (wb / 2 + 0.004), y_h, z_h), axis="x", role="handle")  # pin
    y_front = -length / 2 + length * rng.uniform(0.0, 0.04)
    two_piece = rng.random() < 0.4
    # Opening lifts the arm's front: the arm extends toward -y from the axis, so rotate about -x.
    spec.add_link(
        "link_0",
        "base",
        "revolute",
        (0, y_h, z_h),
        axis=(-1, 0, 0),
        limits=(0.0, rng.uniform(0.9, 1.2 if two_piece else 1.5)),
        semantic="lid",
    )
    if not two_piece:
        spec.add_box("link_0", (wa, y_h - y_front, ta), (0, (y_h + y_front) / 2, z_h))
        spec.add_cylinder("link_0", r, wa, (0, y_h, z_h), axis="x")
        pad_l = (y_h - y_front) * rng.uniform(0.3, 0.5)
        spec.add_box(
            "link_0", (wa * 0.7, pad_l, 0.006), (0, y_front + 0.04 + pad_l / 2, z_h + r + 0.003), role="handle"
        )
        return spec
    # Magazine (lower part, a channel open at the top) and the cover above it, both about the same axis.
    tm, wm = ta * 0.45, wa - 0.024
    mag_front = y_front + length * 0.03
    spec.add_hollow_box(
        "link_0", (wm, y_h - mag_front, tm), (0, (y_h + mag_front) / 2, z_h - r + tm / 2), 0.006, open_side="+z"
    )
    spec.add_cylinder("link_0", r, wm, (0, y_h, z_h), axis="x")
    spec.add_link(
        "link_1",
        "link_0",
        "revolute",
        (0, y_h, z_h),
        axis=(-1, 0, 0),
        limits=(0.0, rng.uniform(0.9, 1.2)),
        semantic="lid",
    )
    tc = ta - tm - gap
    spec.add_box("link_1", (wa, y_h - y_front - r, tc), (0, (y_h - r + y_front) / 2, z_h + r - tc / 2))
    for s in (-1, 1):  # cover side plates reaching down to the axis, outside the magazine cylinder
        spec.add_box("link_1", (0.006, 2 * r, 2 * r), (s * (wa / 2 - 0.003), y_h, z_h), role="lid")
    return spec
