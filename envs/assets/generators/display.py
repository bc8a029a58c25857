"""Display: a flat-panel monitor (PartNet-Mobility's Display) on a stand: a rectangular or round foot, a neck at its
back, and a screen (a thin panel 0.4-0.8 m wide, a back housing, a glass face) in front of the neck's top.

Joints, a chain from the foot up: in height-adjustable stands the upper neck slides up out of the lower one
(prismatic along z, 5-15 cm); optionally a head on the neck swivels (revolute about z through the neck,
-0.5..0.6 rad or so); the screen tilts about a horizontal x axis through the neck's top (revolute, from -0.05..-0.15
to 0.3..0.45 rad, positive tips its top back); some adjustable instances also pivot the screen to portrait
(revolute about y through the screen's centre, 0..pi/2), their screen high enough to clear the foot.
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    spec = ArticulationSpec("Display")
    adjustable = rng.random() < 0.6
    swivel = rng.random() < 0.5
    pivot = adjustable and rng.random() < 0.5
    w = rng.uniform(0.4, 0.6) if pivot else rng.uniform(0.45, 0.8)
    h, ts = w * rng.uniform(0.56, 0.65), rng.uniform(0.02, 0.035)
    bd = rng.uniform(0.02, 0.04)  # depth of the housing bump behind the panel

    # Foot and neck (the neck at the foot's back; the screen hangs in front of its top).
    ft = rng.uniform(0.015, 0.025)
    if rng.random() < 0.5:
        fw, fd = rng.uniform(0.22, 0.32), rng.uniform(0.16, 0.22)
        spec.add_box("base", (fw, fd, ft), (0, 0, ft / 2))
    else:
        fd = 2 * rng.uniform(0.1, 0.14)
        spec.add_cylinder("base", fd / 2, ft, (0, 0, ft / 2), sections=32)
    nw, nd = rng.uniform(0.05, 0.07), rng.uniform(0.03, 0.045)
    y_n = fd * rng.uniform(0.15, 0.3)  # neck centre
    y_nf = y_n - nd / 2  # neck front face
    z_t = max(h / 2 + rng.uniform(0.1, 0.2), w / 2 + 0.07 if pivot else 0.0)  # tilt axis height at q = 0
    parent = "base"
    if adjustable:
        travel = rng.uniform(0.05, 0.15)
        z_s = z_t - rng.uniform(0.06, 0.1)  # top of the lower neck (a sleeve)
        spec.add_box("base", (nw, nd, z_s - ft), (0, y_n, (ft + z_s) / 2))
        parent = spec.add_link(
            "link_slide", "base", "prismatic", (0, y_n, z_s), axis=(0, 0, 1), limits=(0.0, travel), semantic="slider"
        )
        lo = z_s - 0.12  # the upper neck reaches down inside the sleeve
        spec.add_box(parent, (nw * 0.75, nd * 0.75, z_t - lo), (0, y_n, (lo + z_t) / 2))
    else:
        spec.add_box("base", (nw, nd, z_t - ft), (0, y_n, (ft + z_t) / 2))
    head = (nw + 0.01, nd + 0.02, 0.05), (0, y_n - 0.01, z_t)  # the hinge head on the neck's top
    if swivel:
        parent = spec.add_link(
            "link_swivel",
            parent,
            "revolute",
            (0, y_n, z_t),
            axis=(0, 0, 1),
            limits=(-rng.uniform(0.4, 0.6), rng.uniform(0.4, 0.6)),
            semantic="stand",
        )
    spec.add_box(parent, *head)

    # Tilt about the hinge at the head's front; about -x a positive angle moves the screen's top back (+y).
    y_hinge = y_nf - 0.012
    tilt = spec.add_link(
        "link_tilt",
        parent,
        "revolute",
        (0, y_hinge, z_t),
        axis=(-1, 0, 0),
        limits=(-rng.uniform(0.05, 0.15), rng.uniform(0.3, 0.45)),
        semantic="screen",
    )
    spec.add_cylinder(tilt, 0.014, nw + 0.03, (0, y_hinge, z_t), axis="x", role="handle")
    y_bump = y_hinge - 0.02  # back face of the housing bump
    spec.add_box(tilt, (0.1, y_hinge - y_bump + 0.005, 0.1), (0, (y_hinge + y_bump) / 2, z_t))  # mount plate
    y_back = y_bump - bd  # back face of the panel
    zc = z_t + (0.0 if pivot else rng.uniform(0.0, 0.06))
    screen = tilt
    if pivot:
        screen = spec.add_link(
            "link_pivot",
            tilt,
            "revolute",
            (0, y_back - ts / 2, zc),
            axis=(0, rng.choice([-1.0, 1.0]), 0),
            limits=(0.0, np.pi / 2),
            semantic="screen",
        )
    spec.add_box(
        screen, (w * rng.uniform(0.45, 0.65), bd + 0.002, h * rng.uniform(0.45, 0.65)), (0, y_back + bd / 2, zc)
    )
    spec.add_box(screen, (w, ts, h), (0, y_back - ts / 2, zc))
    bezel = rng.uniform(0.01, 0.025)
    spec.add_box(
        screen, (w - 2 * bezel, 0.003, h - 2 * bezel - 0.015), (0, y_back - ts - 0.0015, zc + 0.0075), role="glass"
    )
    return spec
