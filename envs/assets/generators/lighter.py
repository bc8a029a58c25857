"""Lighter (scaled up to 0.3-0.5 m tall), the two varieties of PartNet-Mobility's Lighters:

- Zippo style: a box case with a chimney (wind guard) on top and a hollow flip lid covering it, hinged at one side
  edge of the case on a knuckle; revolute about +-y (its free side rises), 0..1.8-2.6 rad. About half have a spark
  wheel beside the chimney, under the lid, revolute about y through its centre, 0..5-6.2 rad.
- Disposable: an oval body (a box between two half-round ends) with a spark wheel at the back of the top between two
  cheeks (revolute about x through its own centre, 0..5-6.2 rad, with cross ridges so the turn shows) and in front
  of it a press lever over the nozzle: either prismatic down (axis -z) 2-3 cm, or revolute about x at its back end
  (its front goes down), 0..0.32-0.42 rad, raised on a post.
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    spec = ArticulationSpec("Lighter")
    if rng.random() < 0.45:
        _zippo(spec, rng)
    else:
        _disposable(spec, rng)
    return spec


def _zippo(spec: ArticulationSpec, rng: np.random.Generator) -> None:
    w, d, total = rng.uniform(0.2, 0.28), rng.uniform(0.1, 0.14), rng.uniform(0.34, 0.48)
    hc, gap, wall = total * rng.uniform(0.6, 0.65), 0.004, 0.008
    hl = total - hc - gap
    s = float(rng.choice([-1.0, 1.0]))  # hinge side
    spec.add_box("base", (w, d, hc), (0, 0, hc / 2))
    # Chimney on the side away from the hinge: a hollow box open at the top with two rows of holes on its faces.
    cw, cd, ch = w * rng.uniform(0.4, 0.5), d - 2 * wall - 0.01, hl - wall - 0.015
    cx = -s * (w / 2 - wall - 0.005 - cw / 2)
    spec.add_hollow_box("base", (cw, cd, ch), (cx, 0, hc + ch / 2), 0.005, open_side="+z")
    for row in (0.35, 0.7):
        for k in (-1, 0, 1):
            for y in (-cd / 2 - 0.001, cd / 2 + 0.001):
                spec.add_box("base", (0.016, 0.003, 0.016), (cx + k * cw / 3.5, y, hc + row * ch), role="handle")
    # Lid over the top, hinged just outside its bottom edge on the s side; the free side (-s) lifts about s*y.
    hinge, z0 = (s * (w / 2 + 0.006), 0.0, hc + gap / 2), hc + gap
    spec.add_cylinder("base", 0.012, d * 0.3, hinge, axis="y", role="handle", sections=12)
    spec.add_link(
        "link_0", "base", "revolute", hinge, axis=(0, s, 0), limits=(0.0, rng.uniform(1.8, 2.6)), semantic="lid"
    )
    spec.add_hollow_box("link_0", (w, d, hl), (0, 0, z0 + hl / 2), wall, open_side="-z")
    for y in (-1, 1):  # the lid's two hinge knuckles either side of the case's one
        spec.add_cylinder("link_0", 0.012, d * 0.3, (hinge[0], y * d * 0.33, hinge[2]), axis="y", sections=12)
    if rng.random() < 0.5:  # spark wheel between two cheeks, between the chimney and the hinge
        rw = min(rng.uniform(0.03, 0.038), (hl - 0.03) / 2)
        ww = cd * 0.45
        xw = cx + s * (cw / 2 + rw + 0.008)
        zw = hc + rw + 0.01
        for y in (-1, 1):
            spec.add_box("base", (2 * rw + 0.01, 0.006, rw + 0.01), (xw, y * (ww / 2 + 0.005), hc + (rw + 0.01) / 2))
        spec.add_link(
            "link_1",
            "base",
            "revolute",
            (xw, 0, zw),
            axis=(0, 1, 0),
            limits=(0.0, rng.uniform(5.0, 6.2)),
            semantic="wheel",
        )
        spec.add_cylinder("link_1", rw, ww, (xw, 0, zw), axis="y", role="handle", sections=24)
        spec.add_box("link_1", (2.1 * rw, ww * 0.9, 0.008), (xw, 0, zw))
        spec.add_box("link_1", (0.008, ww * 0.9, 2.1 * rw), (xw, 0, zw))


def _disposable(spec: ArticulationSpec, rng: np.random.Generator) -> None:
    wx, ly, hb = rng.uniform(0.07, 0.1), rng.uniform(0.2, 0.26), rng.uniform(0.28, 0.42)
    spec.add_box("base", (wx, ly - wx, hb), (0, 0, hb / 2))
    for y in (-1, 1):
        spec.add_cylinder("base", wx / 2, hb, (0, y * (ly - wx) / 2, hb / 2), sections=20)
    # Spark wheel at the back of the top between two cheek plates (flush with the body's sides).
    rw = rng.uniform(0.026, 0.034)
    ww = wx - 0.018
    yw, zw = ly / 2 - rw - 0.012, hb + rw + 0.006
    for x in (-1, 1):
        spec.add_box("base", (0.008, 2 * rw + 0.02, rw + 0.01), (x * (wx / 2 - 0.004), yw, hb + (rw + 0.01) / 2))
    spec.add_link(
        "link_0", "base", "revolute", (0, yw, zw), axis=(1, 0, 0), limits=(0.0, rng.uniform(5.0, 6.2)), semantic="wheel"
    )
    spec.add_cylinder("link_0", rw, ww, (0, yw, zw), axis="x", role="handle", sections=24)
    spec.add_box("link_0", (ww * 0.9, 2.1 * rw, 0.008), (0, yw, zw))
    spec.add_box("link_0", (ww * 0.9, 0.008, 2.1 * rw), (0, yw, zw))
    # Nozzle at the front under the lever, and the lever from just in front of the wheel to the nozzle.
    y_back, y_front = yw - rw - 0.008, -ly / 2 + 0.015
    spec.add_cylinder("base", 0.01, 0.02, (0, y_front + 0.025, hb + 0.01), sections=12)
    lt = rng.uniform(0.02, 0.03)
    ll = y_back - y_front
    if rng.random() < 0.5:
        travel = rng.uniform(0.02, 0.03)
        z_bot = hb + travel + 0.004
        spec.add_link(
            "link_1",
            "base",
            "prismatic",
            (0, (y_back + y_front) / 2, z_bot + lt),
            axis=(0, 0, -1),
            limits=(0.0, travel),
            semantic="button",
        )
        spec.add_box("link_1", (0.02, 0.02, travel + 0.01), (0, y_back - 0.02, hb + travel / 2))  # stem into the body
    else:  # raised on a post at its back so its front can go down by ll * sin(upper)
        upper = rng.uniform(0.32, 0.42)
        z_bot = hb + 0.004 + ll * np.sin(upper)
        spec.add_box("base", (wx - 0.02, 0.016, z_bot - hb), (0, y_back - 0.008, (hb + z_bot) / 2))
        spec.add_link(
            "link_1",
            "base",
            "revolute",
            (0, y_back, z_bot + lt / 2),
            axis=(1, 0, 0),
            limits=(0.0, upper),
            semantic="lever",
        )
    spec.add_box("link_1", (wx - 0.01, ll, lt), (0, (y_back + y_front) / 2, z_bot + lt / 2), role="handle")
