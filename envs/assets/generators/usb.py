"""USB (scaled up, 0.4-0.8 m long): a flash drive lying flat on the table, its long axis along x or y, with one of
the three movable parts PartNet-Mobility's USB sticks show:
- swivel: a U-shaped metal cover (a plate above and one below the stick, joined by a band past the connector tip)
  turning about the vertical axis of a pin near the body's back end, range 0..~pi (the cover swings around the
  stick from over the connector to behind the body);
- cap: a pull-off cap over the connector, prismatic along the long axis, 5-12 cm;
- slide: a sleeve body with a thumb slider in a slot on top; the slider carries the connector, which slides out of
  the front end along the long axis, 4-8 cm (q = 0 retracted).
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec

_OPEN_SIDE = {(1, 0): "-x", (-1, 0): "+x", (0, -1): "+y", (0, 1): "-y"}  # the side facing -u


def build(rng: np.random.Generator) -> ArticulationSpec:
    length = rng.uniform(0.4, 0.8)
    w, t = length * rng.uniform(0.28, 0.38), length * rng.uniform(0.09, 0.13)
    u = [(1, 0), (-1, 0), (0, -1), (0, 1)][int(rng.integers(4))]  # direction the connector points
    spec = ArticulationSpec("USB")

    def at(along: float, across: float, z: float) -> tuple[float, float, float]:
        return (u[0] * along - u[1] * across, u[1] * along + u[0] * across, z)

    def size(along: float, across: float, tall: float) -> tuple[float, float, float]:
        return (along, across, tall) if u[0] else (across, along, tall)

    def box(
        link: str, along: tuple[float, float], across: float, zs: tuple[float, float], role: str | None = None
    ) -> None:
        spec.add_box(
            link,
            size(along[1] - along[0], across, zs[1] - zs[0]),
            at((along[0] + along[1]) / 2, 0.0, (zs[0] + zs[1]) / 2),
            role,
        )

    style = rng.choice(["swivel", "cap", "slide"])
    gap = 0.004
    wc, tcn = w * rng.uniform(0.6, 0.72), t * rng.uniform(0.4, 0.55)  # connector width and thickness
    lc = length * rng.uniform(0.18, 0.24)
    if style == "swivel":
        tc = rng.uniform(0.006, 0.01)  # cover sheet thickness
        z0, z1 = tc + gap, tc + gap + t  # the body sits between the cover's plates
        a0, a1 = -length / 2, length / 2 - lc - gap - tc
        box("base", (a0, a1), w, (z0, z1))
        zc = (z0 + z1) / 2
        box("base", (a1, a1 + lc), wc, (zc - tcn / 2, zc + tcn / 2), role="handle")
        # Pin near the back end, through the body and both plates, standing on the table.
        ap, pr = a0 + w * rng.uniform(0.5, 0.6), rng.uniform(0.012, 0.018)
        spec.add_cylinder("base", pr, z1 + 2 * gap + 2 * tc, at(ap, 0, (z1 + 2 * gap + 2 * tc) / 2), role="handle")
        top = z1 + gap + tc
        spec.add_link(
            "link_0",
            "base",
            "revolute",
            at(ap, 0, top / 2),
            axis=(0, 0, rng.choice([-1.0, 1.0])),
            limits=(0.0, rng.uniform(2.8, np.pi)),
            semantic="lid",
        )
        wp, tip = w * rng.uniform(0.85, 1.0), a1 + lc + gap
        for zs in ((0.0, tc), (top - tc, top)):
            box("link_0", (ap, tip), wp, zs)
            spec.add_cylinder("link_0", wp / 2, tc, at(ap, 0, (zs[0] + zs[1]) / 2), sections=24)
        box("link_0", (tip, tip + tc), wp, (0.0, top))  # the band joining the plates past the connector tip
        return spec

    a0 = -length / 2
    if style == "cap":
        lcap, wall = lc + rng.uniform(0.02, 0.05), rng.uniform(0.008, 0.012)
        a1 = length / 2 - lcap - gap
        box("base", (a0, a1), w, (0.0, t))
        box("base", (a1 - 0.001, a1 + lc), wc, (t / 2 - tcn / 2, t / 2 + tcn / 2), role="handle")
        if rng.random() < 0.5:  # lanyard loop at the back end
            lw = w * 0.4
            box("base", (a0 - 0.04, a0 - 0.03), lw, (t * 0.3, t * 0.7))
            for s in (-1, 1):
                spec.add_box("base", size(0.04, 0.01, t * 0.4), at(a0 - 0.02, s * (lw - 0.01) / 2, t / 2))
        spec.add_link(
            "link_0",
            "base",
            "prismatic",
            at(a1 + gap, 0, t / 2),
            axis=(u[0], u[1], 0),
            limits=(0.0, rng.uniform(0.05, 0.12)),
            semantic="lid",
        )
        wcap = w * rng.uniform(0.9, 1.0)
        spec.add_hollow_box(
            "link_0", size(lcap, wcap, t), at(a1 + gap + lcap / 2, 0, t / 2), wall, open_side=_OPEN_SIDE[u]
        )
        for k in range(3):  # grip ridges on the cap's top
            ak = a1 + gap + lcap * (0.3 + 0.2 * k)
            spec.add_box("link_0", size(0.008, wcap * 0.6, 0.006), at(ak, 0, t + 0.003), role="handle")
        return spec

    # slide: a sleeve (bottom, sides, back end, a top split by a slot) open at the front end.
    wall, ws = rng.uniform(0.008, 0.012), rng.uniform(0.035, 0.05)
    a1 = length / 2
    travel = rng.uniform(0.04, 0.08)
    e = rng.uniform(0.01, 0.02)  # how far the retracted connector's tip shows
    lc = max(lc, travel + e + 0.025)
    box("base", (a0, a1), w, (0.0, wall))
    for s in (-1, 1):
        spec.add_box("base", size(a1 - a0, wall, t - 2 * wall), at((a0 + a1) / 2, s * (w - wall) / 2, t / 2))
    box("base", (a0, a0 + wall), w, (wall, t - wall))
    strip = (w - ws) / 2
    for s in (-1, 1):
        spec.add_box("base", size(a1 - a0, strip, wall), at((a0 + a1) / 2, s * (w - strip) / 2, t - wall / 2))
    ca1 = a1 - lc + e  # the carriage's front end at q = 0
    lcar = min((a1 - a0) * 0.3, ca1 - a0 - wall - gap)
    spec.add_link(
        "link_0", "base", "prismatic", at(ca1, 0, t / 2), axis=(u[0], u[1], 0), limits=(0.0, travel), semantic="slider"
    )
    inner_w, inner_t = w - 2 * wall - 2 * gap, t - 2 * wall - 2 * gap
    box("link_0", (ca1 - lcar, ca1), inner_w, (t / 2 - inner_t / 2, t / 2 + inner_t / 2))
    box("link_0", (ca1, ca1 + lc), wc, (t / 2 - tcn / 2, t / 2 + tcn / 2), role="handle")
    kl, ak = rng.uniform(0.04, 0.06), ca1 - lcar / 2
    for seg in ((a0, ak - kl / 2 - 0.005), (ak + travel + kl / 2 + 0.005, a1)):  # the top around the slot
        box("base", seg, ws, (t - wall, t))
    spec.add_box("link_0", size(kl * 0.6, ws - 2 * gap, wall + gap), at(ak, 0, t - wall / 2))  # stem in the slot
    spec.add_box("link_0", size(kl, ws + 0.01, 0.015), at(ak, 0, t + gap + 0.0075), role="handle")  # thumb grip
    return spec
