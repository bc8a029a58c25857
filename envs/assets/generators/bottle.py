"""Bottle (scaled up): a round (tube and bottom) or square body, a stepped shoulder and a round neck, closed by a cap.

Styles, after PartNet-Mobility's bottles: a screw cap turning about the neck's own vertical axis (0 to 1.5-1.9 pi:
PartNet-Mobility's caps turn without a limit, but a range past a full turn would give one look to two joint values,
and a goal no cloud could tell from another; in about half the instances the cap is a plain round cylinder, so its turn
cannot be seen, in the rest it carries a flip spout, a side tab or a carry loop); a pull-off cap or the spout of a
push-pull sport cap sliding up along z (2-5 cm); a flip-top cap, a fixed cap ring with a small lid hinged at its back
rim edge (0 to 1.7-2.2 rad).
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    spec = ArticulationSpec("Bottle")
    wall, gap = 0.01, 0.004
    hb = rng.uniform(0.35, 0.6)  # body height
    rn = rng.uniform(0.04, 0.065)  # neck outer radius
    if rng.random() < 0.6:
        r = rng.uniform(0.1, 0.16)
        spec.add_tube("base", r - wall, r, hb, (0, 0, hb / 2), sections=32)
        spec.add_cylinder("base", r - wall, 0.015, (0, 0, 0.0075), sections=32)
    else:
        r = rng.uniform(0.09, 0.14)  # half side
        d = r * rng.uniform(0.6, 1.0)  # half depth: flat bottles are thinner front to back
        spec.add_box("base", (2 * r, 2 * d, hb), (0, 0, hb / 2))
        r = min(r, d)
    # Stepped shoulder: rings shrinking from the body radius to the neck, then the neck tube.
    steps, hs = int(rng.integers(2, 5)), rng.uniform(0.04, 0.1)
    top = hb
    for k in range(steps):
        rk = r - (r - rn) * (k + 1) / (steps + 1)
        spec.add_tube("base", rn - wall, rk, hs / steps, (0, 0, top + hs / (2 * steps)), sections=32)
        top += hs / steps
    hn = rng.uniform(0.04, 0.09)
    spec.add_tube("base", rn - wall, rn, hn, (0, 0, top + hn / 2), sections=24)
    top += hn
    spec.add_tube("base", rn, rn + 0.008, 0.01, (0, 0, top - hn + 0.005), sections=24)  # neck collar

    style = rng.choice(["screw", "screw", "pull", "flip"])
    rc, hc = rn + 0.008, rng.uniform(0.04, 0.07)  # cap radius and height
    zc = top - hc * 0.6  # the cap's skirt covers the neck's top
    if style == "screw":
        spec.add_link(
            "link_0",
            "base",
            "revolute",
            (0, 0, zc),
            axis=(0, 0, 1),
            limits=(0.0, rng.uniform(1.5, 1.9) * np.pi),
            semantic="lid",
        )
        spec.add_cylinder("link_0", rc, hc, (0, 0, zc + hc / 2), sections=32)
        _cap_feature(spec, rng, rc, zc + hc)
    elif style == "pull":
        travel = rng.uniform(0.02, 0.05)
        if rng.random() < 0.5:  # pull-off cap: the whole cap slides up off the neck
            spec.add_link(
                "link_0", "base", "prismatic", (0, 0, zc), axis=(0, 0, 1), limits=(0.0, travel), semantic="lid"
            )
            spec.add_cylinder("link_0", rc, hc, (0, 0, zc + hc / 2), sections=32)
            spec.add_tube("link_0", rc, rc + 0.006, 0.012, (0, 0, zc + 0.006), sections=32)  # grip rim
        else:  # push-pull sport cap: a fixed cap with a spout sleeve that slides up
            spec.add_cylinder("base", rc, hc, (0, 0, zc + hc / 2), sections=32)
            rs, hsl = rng.uniform(0.022, 0.035), travel + rng.uniform(0.02, 0.03)
            spec.add_tube("base", rs, rs + 0.008, 0.015, (0, 0, zc + hc + 0.0075), sections=24)  # spout collar
            z_s = zc + hc + 0.015 - hsl + 0.012  # the sleeve's foot, hidden inside the cap
            spec.add_link(
                "link_0", "base", "prismatic", (0, 0, z_s), axis=(0, 0, 1), limits=(0.0, travel), semantic="lid"
            )
            spec.add_cylinder("link_0", rs, hsl, (0, 0, z_s + hsl / 2), role="handle", sections=24)
            spec.add_cylinder("link_0", rs * 0.4, 0.006, (0, 0, z_s + hsl + 0.003), sections=12)  # nozzle tip
    else:
        # Flip-top: a fixed cap ring with a lid hinged at its back (+y) rim edge; about -x the front edge rises.
        hl = rng.uniform(0.015, 0.025)
        spec.add_cylinder("base", rc, hc - hl, (0, 0, zc + (hc - hl) / 2), sections=32)
        spec.add_box("base", (0.03, 0.012, 0.015), (0, rc + 0.004, zc + hc - hl - 0.006))  # hinge block
        z_l = zc + hc - hl + gap
        spec.add_link(
            "link_0",
            "base",
            "revolute",
            (0, rc, z_l),
            axis=(-1, 0, 0),
            limits=(0.0, rng.uniform(1.7, 2.2)),
            semantic="lid",
        )
        spec.add_cylinder("link_0", rc, hl, (0, 0, z_l + hl / 2), sections=32)
        spec.add_box("link_0", (0.03, 0.015, hl * 0.7), (0, -rc - 0.006, z_l + hl * 0.35), role="handle")  # thumb tab
    return spec


def _cap_feature(spec: ArticulationSpec, rng: np.random.Generator, rc: float, z_top: float) -> None:
    """Nothing (a plain round cap, about half the time) or an off-axis feature that makes the cap's turn visible."""
    kind = rng.choice(["none", "none", "spout", "tab", "loop"])
    if kind == "spout":  # a flip spout lying on the cap top toward +x
        spec.add_box("link_0", (rc * 0.9, 0.03, 0.018), (rc * 0.4, 0, z_top + 0.009), role="handle")
        spec.add_cylinder("link_0", 0.014, 0.025, (rc * 0.75, 0, z_top + 0.0125), role="handle", sections=12)
    elif kind == "tab":  # a grip tab sticking out of the cap's side
        ln = rng.uniform(0.03, 0.05)
        spec.add_box("link_0", (ln + 0.01, 0.02, 0.025), (rc + ln / 2 - 0.005, 0, z_top - 0.02), role="handle")
    elif kind == "loop":  # a carry loop standing on the cap top: two posts and a bar, offset toward +x
        hl, t = rng.uniform(0.04, 0.06), 0.012
        for y in (-rc * 0.6, rc * 0.6):
            spec.add_box("link_0", (t, t, hl), (rc * 0.3, y, z_top + hl / 2), role="handle")
        spec.add_box("link_0", (t, rc * 1.2 + t, t), (rc * 0.3, 0, z_top + hl + t / 2), role="handle")
