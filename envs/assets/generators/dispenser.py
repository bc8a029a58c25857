"""Dispenser: the two varieties of PartNet-Mobility's soap and lotion dispensers.

- pump: a round or square bottle with a neck and a screw collar; a pump stem carries a head with a nozzle sticking
  out sideways. The pump presses down (prismatic along -z, 2-5 cm); in some instances the head also turns about the
  stem's vertical axis (revolute z, 0..1.2-1.6 rad, a child of the pump, the lock twist), so the nozzle swings round.
- wall: a wall-mounted box standing upright, its back at +y: the upper housing's front cover is hinged at its top or
  bottom edge and swings out (revolute about x, 0..0.9-1.2 rad); below it, in a recess over the nozzle, a push bar
  hinged at its top whose bottom swings in (revolute about x, 0..0.2-0.4 rad) or a push button (prismatic along +y,
  2-3 cm).
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    spec = ArticulationSpec("Dispenser")
    if rng.random() < 0.65:
        _pump(spec, rng)
    else:
        _wall(spec, rng)
    return spec


def _pump(spec: ArticulationSpec, rng: np.random.Generator) -> None:
    hb = rng.uniform(0.22, 0.36)
    if rng.random() < 0.55:
        rb = rng.uniform(0.08, 0.12)
        spec.add_cylinder("base", rb, hb, (0, 0, hb / 2), sections=28)
    else:
        w, d = rng.uniform(0.14, 0.22), rng.uniform(0.09, 0.14)
        spec.add_box("base", (w, d, hb), (0, 0, hb / 2))
        rb = d / 2
    rn, hn = rng.uniform(0.025, 0.035), rng.uniform(0.025, 0.045)
    spec.add_cylinder("base", rb * 0.7, 0.02, (0, 0, hb + 0.01), sections=24)  # shoulder
    spec.add_cylinder("base", rn, hn, (0, 0, hb + 0.02 + hn / 2), sections=16)
    rc, hc = rn + 0.012, rng.uniform(0.025, 0.035)
    top = hb + 0.02 + hn
    spec.add_cylinder("base", rc, hc, (0, 0, top + hc / 2), sections=20)  # screw collar
    top += hc
    travel = rng.uniform(0.02, 0.05)
    rs, hs = rng.uniform(0.012, 0.018), travel + rng.uniform(0.015, 0.03)  # stem radius, exposed length
    zh = top + hs  # the head's underside
    spec.add_link("link_0", "base", "prismatic", (0, 0, zh), axis=(0, 0, -1), limits=(0.0, travel), semantic="pump")
    spec.add_cylinder("link_0", rs, hs + 0.03, (0, 0, zh - (hs + 0.03) / 2), sections=16)
    head = "link_0"
    if rng.random() < 0.6:  # the head turns about the stem (lock twist)
        head = spec.add_link(
            "link_1",
            "link_0",
            "revolute",
            (0, 0, zh),
            axis=(0, 0, rng.choice([-1.0, 1.0])),
            limits=(0.0, rng.uniform(1.2, 1.6)),
            semantic="pump",
        )
    rh, th = rng.uniform(0.03, 0.045), rng.uniform(0.03, 0.045)
    spec.add_cylinder(head, rh, th, (0, 0, zh + th / 2), sections=20, role="handle")
    # Nozzle: a horizontal spout from the head toward direction v, its open end bent down.
    v = np.array([(0, -1), (1, 0), (-1, 0)][int(rng.integers(3))], float)
    ln, rnz = rng.uniform(0.06, 0.1), rng.uniform(0.01, 0.014)
    zn = zh + th * 0.6
    mid = v * (rh + ln / 2 - 0.01)
    spec.add_cylinder(head, rnz, ln + 0.02, (mid[0], mid[1], zn), axis="x" if v[0] else "y", role="handle", sections=12)
    tip = v * (rh + ln - 0.01)
    spec.add_cylinder(head, rnz, 0.025, (tip[0], tip[1], zn - 0.0125), role="handle", sections=12)


def _wall(spec: ArticulationSpec, rng: np.random.Generator) -> None:
    w, d, h = rng.uniform(0.22, 0.32), rng.uniform(0.1, 0.16), rng.uniform(0.3, 0.42)
    zb, rec, gap = rng.uniform(0.08, 0.12), rng.uniform(0.04, 0.06), 0.005
    spec.add_box("base", (w, d, h - zb), (0, 0, (zb + h) / 2))  # upper housing (the reservoir)
    spec.add_box("base", (w, d - rec, zb), (0, rec / 2, zb / 2))  # recessed lower part
    spec.add_cylinder("base", 0.012, 0.03, (0, -d / 2 + rec / 2, zb - 0.015), role="handle", sections=12)  # nozzle
    # Front cover over the housing's front face.
    t, y_back = rng.uniform(0.015, 0.025), -d / 2 - gap
    z0, z1 = zb + gap, h
    top_hinge = rng.random() < 0.5
    # Hinge along the cover's back edge; about -x (top hinge) or +x (bottom hinge) the free edge swings out (-y).
    spec.add_link(
        "link_0",
        "base",
        "revolute",
        (0, y_back, z1 if top_hinge else z0),
        axis=(-1 if top_hinge else 1, 0, 0),
        limits=(0.0, rng.uniform(0.9, 1.2)),
        semantic="lid",
    )
    spec.add_box("link_0", (w, t, z1 - z0), (0, y_back - t / 2, (z0 + z1) / 2))
    zw = (z0 + z1) / 2
    spec.add_box("link_0", (w * 0.35, 0.004, (z1 - z0) * 0.3), (0, y_back - t - 0.002, zw), role="glass")  # window
    z_free = z0 + 0.04 if top_hinge else z1 - 0.04
    spec.add_box("link_0", (0.06, 0.02, 0.03), (0, y_back - t - 0.01, z_free), role="handle")  # latch grip
    front = y_back - t  # the cover's front face; the push part sits flush with it
    if rng.random() < 0.6:
        hbar, tb = zb * rng.uniform(0.6, 0.75), 0.02
        zt = zb - gap
        for s in (-1, 1):  # hinge brackets under the housing
            spec.add_box(
                "base", (0.015, tb + gap + t + 0.01, 0.02), (s * (w * 0.36 + 0.01), front + tb / 2 + 0.005, zt)
            )
        # Hinge along the bar's top edge; about +x its bottom swings in (+y) toward the recessed face.
        spec.add_link(
            "link_1",
            "base",
            "revolute",
            (0, front + tb / 2, zt),
            axis=(1, 0, 0),
            limits=(0.0, rng.uniform(0.2, 0.4)),
            semantic="handle",
        )
        spec.add_box("link_1", (w * 0.7, tb, hbar), (0, front + tb / 2, zt - hbar / 2), role="handle")
    else:
        bw, bh, bd = rng.uniform(0.06, 0.1), rng.uniform(0.04, 0.06), rng.uniform(0.035, 0.045)
        y_face = -d / 2 + rec  # the recessed face
        travel = rng.uniform(0.02, 0.03)
        spec.add_link(
            "link_1",
            "base",
            "prismatic",
            (0, y_face - bd, zb / 2),
            axis=(0, 1, 0),
            limits=(0.0, travel),
            semantic="button",
        )
        spec.add_box("link_1", (bw, bd, bh), (0, y_face - bd / 2 + 0.005, zb / 2), role="handle")
