"""Suitcase: an upright hard-shell trolley case with a telescoping handle at the top back and a folding carry handle.

The trolley handle (two rods and a grip) slides up along z, 0.15-0.45 m, in one stage (PartNet-Mobility also has
two nested stages, which look alike however their travel is split). The carry handle on top is a bail:
a thin grip on two short arms, lying flat toward the front at q = 0 and swinging up about a horizontal axis through
its two end pivots (0 to 1.3-1.5 rad). Some instances also have a side carry handle hanging against the +x or -x side,
swinging out about its own pivot axis. Decorative wheels (two or four) under the base, after PartNet-Mobility's
suitcases.
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d, h = rng.uniform(0.38, 0.55), rng.uniform(0.2, 0.3), rng.uniform(0.5, 0.75)
    rw, gap = rng.uniform(0.025, 0.04), 0.005
    spec = ArticulationSpec("Suitcase")
    z0 = 2 * rw + 0.01  # body bottom, above the wheels
    top = z0 + h
    spec.add_box("base", (w, d, h), (0, 0, z0 + h / 2))
    spec.add_box("base", (w + 0.01, d * 0.08, h + 0.01), (0, -d * 0.05, z0 + h / 2), role="handle")  # zip seam band
    four = rng.random() < 0.6  # four spinner wheels, else two wheels at the back with feet at the front
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (w / 2 - rw - 0.01), sy * (d / 2 - rw - 0.01)
            if four or sy > 0:
                spec.add_box("base", (rw, 2 * rw, 0.02), (x, y, z0 - 0.01), role="handle")  # wheel housing
                spec.add_cylinder("base", rw, rw * 0.8, (x, y, rw), axis="x", role="handle", sections=16)
            else:
                spec.add_box("base", (0.04, 0.04, z0), (x, y, z0 / 2), role="handle")  # foot

    # Telescoping trolley handle behind the top, its rods inside the back wall (hidden while retracted).
    y_t, span = d / 2 - rng.uniform(0.03, 0.05), w * rng.uniform(0.5, 0.7)
    rod, grip = rng.uniform(0.015, 0.022), rng.uniform(0.025, 0.035)
    spec.add_box("base", (span + 2 * rod + 0.03, 0.05, 0.015), (0, y_t, top + 0.0075))  # housing plate
    # One stage: two nested stages in a chain look alike however their travel is split, so a goal of one of them
    # would be a goal no cloud could tell apart.
    z2, parent, travel = top + 0.015 + gap, "base", rng.uniform(0.15, 0.45)
    inner = _next(spec)
    spec.add_link(inner, parent, "prismatic", (0, y_t, z2), axis=(0, 0, 1), limits=(0.0, travel), semantic="handle")
    for s in (-1, 1):  # rods reaching down into the body so they stay engaged at full extension
        spec.add_box(
            inner, (rod, rod, travel + 0.06), (s * span / 2, y_t, z2 + 0.04 - (travel + 0.06) / 2), role="handle"
        )
    spec.add_box(inner, (span + rod + 0.03, grip * 1.4, grip), (0, y_t, z2 + 0.04 + grip / 2), role="handle")
    for s in (-1, 1):  # grip end blocks over the rods
        spec.add_box(inner, (rod + 0.012, rod + 0.012, 0.04), (s * span / 2, y_t, z2 + 0.02), role="handle")

    # Carry handle on top: pivots at x = +-a, the grip lies toward -y at q = 0; about -x it swings up.
    a, arm, g = w * rng.uniform(0.18, 0.28), rng.uniform(0.06, 0.09), rng.uniform(0.02, 0.03)
    y_p, z_p = rng.uniform(-0.02, 0.03), top + g / 2 + gap
    for s in (-1, 1):
        spec.add_box("base", (0.025, 0.04, g + gap), (s * (a + 0.02), y_p, top + (g + gap) / 2))  # pivot mounts
    name = _next(spec)
    spec.add_link(
        name, "base", "revolute", (0, y_p, z_p), axis=(-1, 0, 0), limits=(0.0, rng.uniform(1.3, 1.5)), semantic="handle"
    )
    _bail(spec, name, (2 * a, arm, g), (0, y_p - arm / 2, z_p), "x")

    if rng.random() < 0.5:  # side handle on the +x (-x) face, hanging down; about -y (+y) it swings outward
        side = 1.0 if rng.random() < 0.5 else -1.0
        a_s, arm_s = d * rng.uniform(0.25, 0.32), rng.uniform(0.05, 0.08)
        x_p, z_s = side * (w / 2 + g / 2 + gap), z0 + h * rng.uniform(0.55, 0.7)
        for s in (-1, 1):
            spec.add_box("base", (g + gap, 0.025, 0.04), (side * (w / 2 + (g + gap) / 2), s * (a_s + 0.02), z_s))
        name = _next(spec)
        spec.add_link(
            name,
            "base",
            "revolute",
            (x_p, 0, z_s),
            axis=(0, -side, 0),
            limits=(0.0, rng.uniform(1.3, 1.5)),
            semantic="handle",
        )
        _bail(spec, name, (2 * a_s, arm_s, g), (x_p, 0, z_s - arm_s / 2), "y")
    return spec


def _next(spec: ArticulationSpec) -> str:
    """The next free link name, link_0, link_1, ... in the order the links are added."""
    return f"link_{len(spec.links) - 1}"


def _bail(
    spec: ArticulationSpec, link: str, dims: tuple[float, float, float], center: tuple[float, float, float], along: str
) -> None:
    """A flat U of ``dims`` (span, arm length, thickness) centred at ``center``: two arms from the pivots at the
    back and a grip bar ``g`` thick at the far end. The span runs along ``along``; the arms along -y (top handle)
    or -z (side handle)."""
    span, arm, g = dims
    cx, cy, cz = center
    if along == "x":
        for s in (-1, 1):
            spec.add_box(link, (g, arm, g), (cx + s * (span / 2 - g / 2), cy, cz), role="handle")
        spec.add_box(link, (span, g, g), (cx, cy - arm / 2 + g / 2, cz), role="handle")
    else:
        for s in (-1, 1):
            spec.add_box(link, (g, g, arm), (cx, cy + s * (span / 2 - g / 2), cz), role="handle")
        spec.add_box(link, (g, span, g), (cx, cy, cz - arm / 2 + g / 2), role="handle")
