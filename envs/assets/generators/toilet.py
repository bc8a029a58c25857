"""Toilet: pedestal, round bowl, rear deck and cistern tank as the body; a seat ring and a lid on top of it, both
hinged about the same horizontal x axis behind the bowl."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    hs, rb, bh = rng.uniform(0.38, 0.45), rng.uniform(0.18, 0.23), rng.uniform(0.15, 0.22)  # rim height, bowl
    tw, td, th = rng.uniform(0.36, 0.48), rng.uniform(0.16, 0.24), rng.uniform(0.3, 0.4)  # tank
    ts, tl, gap = rng.uniform(0.02, 0.03), rng.uniform(0.018, 0.03), 0.005
    y_front = -(2 * rb + 0.06 + td) / 2  # centre the footprint in y
    yb = y_front + rb  # bowl centre
    yh = yb + rb + 0.03  # hinge line
    zh = hs + gap + ts + gap / 2
    yt = yh + rng.uniform(0.02, 0.05)  # tank front
    spec = ArticulationSpec("Toilet")
    spec.add_box(
        "base",
        (rb * 1.1, yt + td * 0.8 - yb + rb * 0.5, hs - bh + 0.01),
        (0, (yb - rb * 0.5 + yt + td * 0.8) / 2, (hs - bh + 0.01) / 2),
    )  # pedestal
    spec.add_tube("base", rb - 0.025, rb, bh, (0, yb, hs - bh / 2))
    spec.add_cylinder("base", rb - 0.025, 0.02, (0, yb, hs - bh * 0.6), role="glass", sections=24)  # water
    spec.add_box("base", (rb * 1.6, yt - yb - rb + 0.02, bh), (0, (yb + rb - 0.02 + yt) / 2, hs - bh / 2))  # deck
    spec.add_box("base", (tw, td, th), (0, yt + td / 2, hs - 0.05 + th / 2))
    spec.add_box("base", (tw + 0.01, td + 0.01, 0.025), (0, yt + td / 2, hs - 0.05 + th + 0.0125))  # tank lid
    spec.add_cylinder("base", 0.025, 0.012, (0, yt + td / 2, hs - 0.05 + th + 0.031), role="handle")  # flush
    for s in (-1, 1):  # hinge knuckles on the axis, outside the seat and lid tails
        spec.add_cylinder("base", 0.012, 0.03, (s * 0.09, yh, zh), axis="x", role="handle")
        spec.add_box("base", (0.03, 0.024, zh - hs), (s * 0.09, yh, (zh + hs) / 2))

    # Both parts extend toward -y from the axis, so rotating about -x lifts them. The lid stops leaning on the tank
    # lid's front-top edge (y, z relative to the axis), where that edge lies on the plane of the lid's back face,
    # which passes c from the axis; the seat stops just in front of the lid.
    ey, ez, c = yt - 0.005 - yh, hs - 0.05 + th + 0.025 - zh, gap / 2 + tl
    lid_up = np.pi / 2 + np.arccos(c / np.hypot(ey, ez)) - np.arctan2(ez, ey)
    for name, z0, t, up, sem in (
        ("link_0", hs + gap, ts, lid_up - 0.03, "seat"),
        ("link_1", zh + gap / 2, tl, lid_up, "lid"),
    ):
        spec.add_link(name, "base", "revolute", (0, yh, zh), axis=(-1, 0, 0), limits=(0.0, up), semantic=sem)
        if sem == "seat":
            spec.add_tube(name, rb - 0.07, rb + 0.01, t, (0, yb, z0 + t / 2))
        else:
            spec.add_cylinder(name, rb + 0.01, t, (0, yb, z0 + t / 2), sections=24)
        spec.add_box(name, (0.12, yh - yb - rb + 0.02, t), (0, (yb + rb - 0.02 + yh) / 2, z0 + t / 2))  # tail
    return spec
