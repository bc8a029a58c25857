"""Pen (scaled up, 0.5-0.9 m long, 4-7 cm thick): a round or hexagonal barrel lying on the table along x or y,
with a stepped nose at the writing end and a clip, in one of the three styles PartNet-Mobility's pens show:
- cap: a capped pen; the cap (with the clip) pulls off the nose along the barrel axis, prismatic 4-12 cm;
- click: a ballpoint with a plunger button at the back end, pressed in along the axis, prismatic 2-3 cm (the clip
  is on the barrel);
- slide: a slide-retract pen; a thumb slider on top of the barrel carries the refill, whose point slides out of the
  nose along the axis, prismatic 2-4 cm (q = 0 retracted; the clip is on the barrel).
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    length, r = rng.uniform(0.5, 0.9), rng.uniform(0.02, 0.035)
    u = [(1, 0), (-1, 0), (0, -1), (0, 1)][int(rng.integers(4))]  # direction the writing end points
    ax = "x" if u[0] else "y"
    hexagonal = rng.random() < 0.4
    sections = 6 if hexagonal else 20
    # A hexagon's lowest point: a vertex below the axis along x, a flat face along y (trimesh's section layout).
    zc = r * np.cos(np.pi / 6) if hexagonal and ax == "y" else r
    spec = ArticulationSpec("Pen")

    def at(along: float, z: float = zc) -> tuple[float, float, float]:
        return (u[0] * along, u[1] * along, z)

    def size(along: float, across: float, tall: float) -> tuple[float, float, float]:
        return (along, across, tall) if u[0] else (across, along, tall)

    def rod(link: str, radius: float, a0: float, a1: float, role: str | None = None, n: int = sections) -> None:
        spec.add_cylinder(link, radius, a1 - a0, at((a0 + a1) / 2), axis=ax, role=role, sections=n)

    def clip(link: str, a0: float, a1: float) -> None:
        """A clip along the top of the barrel from a0 (its root, a raised block) to a1."""
        cw, ct, top = rng.uniform(0.012, 0.018), 0.006, 2 * zc
        spec.add_box(link, size(0.025, cw, 0.012), at(a0 + 0.0125 * np.sign(a1 - a0), top + 0.005), role="handle")
        spec.add_box(link, size(abs(a1 - a0), cw, ct), at((a0 + a1) / 2, top + 0.008 + ct / 2), role="handle")

    def nose(link: str, a: float) -> float:
        """A stepped cone from the barrel's front end at ``a``; returns where its opening is."""
        for frac, ln in ((0.75, 0.04), (0.45, 0.03)):
            rod(link, r * frac, a - 0.002, a + ln, n=16)
            a += ln
        return a

    a0, gap = -length / 2, 0.004
    style = rng.choice(["cap", "click", "slide"], p=[0.4, 0.3, 0.3])
    if style == "cap":
        lcap = length * rng.uniform(0.22, 0.3)
        ab = length / 2 - lcap - gap  # the barrel's front end, where the cap's rim rests
        rod("base", r, a0, ab)
        rod("base", r * 0.85, a0 - 0.012, a0, n=16)  # end plug
        tip = nose("base", ab)
        rod("base", r * 0.15, tip - 0.002, tip + 0.012, role="handle", n=8)  # writing point
        spec.add_link(
            "link_0",
            "base",
            "prismatic",
            at(ab + gap),
            axis=(u[0], u[1], 0),
            limits=(0.0, rng.uniform(0.04, 0.12)),
            semantic="lid",
        )
        rod("link_0", r, ab + gap, length / 2)
        clip("link_0", length / 2 - 0.01, length / 2 - lcap * rng.uniform(0.6, 0.8))
        return spec

    ltip = 0.07  # the nose's length
    ab = length / 2 - ltip
    rod("base", r, a0, ab)
    tip = nose("base", ab)
    if style == "click":
        lb, rb = rng.uniform(0.04, 0.06), max(0.016, r * rng.uniform(0.5, 0.65))
        rod("base", r * 0.8, a0 - 0.01, a0 + 0.001, n=16)  # back collar
        rod("base", r * 0.15, tip - 0.002, tip + 0.012, role="handle", n=8)
        clip("base", a0 + 0.01, a0 + length * rng.uniform(0.22, 0.3))
        spec.add_link(
            "link_0",
            "base",
            "prismatic",
            at(a0 - 0.01 - lb),
            axis=(u[0], u[1], 0),
            limits=(0.0, rng.uniform(0.02, 0.03)),
            semantic="button",
        )
        rod("link_0", rb, a0 - 0.01 - lb, a0 + 0.01, role="handle", n=16)
        return spec

    # slide: the slider sits on the barrel's top near the nose; the refill's point starts just inside the nose.
    rod("base", r * 0.85, a0 - 0.012, a0, n=16)
    clip("base", a0 + 0.01, a0 + length * rng.uniform(0.22, 0.3))
    travel, kl = rng.uniform(0.02, 0.04), rng.uniform(0.035, 0.05)
    ak = ab - 0.03 - travel - kl / 2  # the slider's centre at q = 0
    spec.add_box(
        "base", size(kl + travel + 0.01, r * 0.6, 0.004), at(ak + travel / 2, 2 * zc + 0.002), role="handle"
    )  # the slot's dark bed
    spec.add_link("link_0", "base", "prismatic", at(ak), axis=(u[0], u[1], 0), limits=(0.0, travel), semantic="slider")
    spec.add_box("link_0", size(kl, max(0.03, r * 1.1), 0.016), at(ak, 2 * zc + 0.012), role="handle")
    for k in (-1, 0, 1):  # grip ridges on the slider
        spec.add_box("link_0", size(0.004, max(0.03, r * 1.1), 0.004), at(ak + k * kl / 4, 2 * zc + 0.021))
    rod("link_0", r * 0.15, ak, tip - 0.003, role="handle", n=8)  # the refill, hidden in the barrel
    return spec
