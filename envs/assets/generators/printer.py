"""Printer (scaled up): a desktop printer box with a scanner cover on top, a front output-tray flap and extras.

Joints, after PartNet-Mobility's printers: the scanner cover (lid) is hinged at the top back edge and lifts its front
(0 to 1.0-1.5 rad); the output tray flap covers a slot on the front face, hinged at its bottom edge, and folds down
and out (0 to 1.2-1.6 rad). Optional: a rear manual-feed flap on the back face that tilts back (0 to 0.5-0.8 rad),
and 1-4 push buttons on a control strip in front of the cover (prismatic along -z, 1.5-2.5 cm).
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d, h = rng.uniform(0.45, 0.65), rng.uniform(0.35, 0.5), rng.uniform(0.2, 0.35)
    gap = 0.005
    spec = ArticulationSpec("Printer")
    spec.add_box("base", (w, d, h), (0, 0, h / 2))
    links = iter(f"link_{i}" for i in range(8))

    # Control strip along the front of the top; the cover lies behind it.
    strip = rng.uniform(0.07, 0.1) if rng.random() < 0.7 else 0.0
    lt = rng.uniform(0.025, 0.045)
    lid_d = d - strip - gap
    name = next(links)
    # Hinge on the cover's bottom back edge; about -x the front edge rises.
    spec.add_link(
        name,
        "base",
        "revolute",
        (0, d / 2, h + gap),
        axis=(-1, 0, 0),
        limits=(0.0, rng.uniform(1.0, 1.5)),
        semantic="lid",
    )
    spec.add_box(name, (w, lid_d, lt), (0, d / 2 - lid_d / 2, h + gap + lt / 2))
    spec.add_box(name, (0.12, 0.02, 0.012), (0, d / 2 - lid_d - 0.008, h + gap + lt * 0.6), role="handle")  # lip
    spec.add_box("base", (w * 0.85, lid_d * 0.85, 0.004), (0, d / 2 - lid_d / 2, h + 0.002), role="glass")  # platen

    if strip:
        size, travel = min(0.045, strip - 0.025), rng.uniform(0.015, 0.025)
        n = min(int(rng.integers(1, 5)), int((0.6 * w - 0.03) / (size + 0.025)))
        y_b = -d / 2 + strip / 2
        spec.add_box("base", (w * 0.25, strip * 0.6, 0.006), (-w * 0.3, y_b, h + 0.003), role="glass")  # display
        for k in range(n):
            name = next(links)
            x = -w * 0.1 + size / 2 + k * (size + 0.025)
            # A key standing travel + 5 mm above the strip, its foot inside the body; pressing moves it along -z.
            hk = travel + 0.015
            spec.add_link(
                name, "base", "prismatic", (x, y_b, h), axis=(0, 0, -1), limits=(0.0, travel), semantic="button"
            )
            if rng.random() < 0.5:
                spec.add_cylinder(name, size / 2, hk, (x, y_b, h + travel + 0.005 - hk / 2), role="handle", sections=16)
            else:
                spec.add_box(name, (size, size, hk), (x, y_b, h + travel + 0.005 - hk / 2), role="handle")

    # Output tray flap on the front face over the paper slot; hinged at its bottom inner edge, about +x its top
    # edge falls forward (-y).
    fw, ft = w * rng.uniform(0.55, 0.8), rng.uniform(0.015, 0.025)
    zb = rng.uniform(0.04, 0.35 * h)
    fh = min(rng.uniform(0.5, 0.7) * h, h - zb - 0.03)
    spec.add_box("base", (fw - 0.02, 0.01, fh - 0.02), (0, -d / 2 - 0.001, zb + fh / 2), role="handle")  # slot shadow
    name = next(links)
    spec.add_link(
        name,
        "base",
        "revolute",
        (0, -d / 2 - 0.002, zb),
        axis=(1, 0, 0),
        limits=(0.0, rng.uniform(1.2, 1.6)),
        semantic="door",
    )
    spec.add_box(name, (fw, ft, fh), (0, -d / 2 - 0.002 - ft / 2, zb + fh / 2))
    spec.add_box(name, (0.1, 0.012, 0.015), (0, -d / 2 - 0.002 - ft - 0.006, zb + fh - 0.025), role="handle")  # pull

    if rng.random() < 0.5:
        # Rear manual-feed flap on the back face below the cover's hinge; about -x its top edge tilts back (+y).
        rw_, rh = w * rng.uniform(0.5, 0.75), h * rng.uniform(0.35, 0.55)
        zr = h - 0.02 - rh
        name = next(links)
        spec.add_link(
            name,
            "base",
            "revolute",
            (0, d / 2 + 0.002, zr),
            axis=(-1, 0, 0),
            limits=(0.0, rng.uniform(0.5, 0.8)),
            semantic="door",
        )
        spec.add_box(name, (rw_, 0.015, rh), (0, d / 2 + 0.002 + 0.0075, zr + rh / 2))
        spec.add_box(name, (0.08, 0.012, 0.012), (0, d / 2 + 0.002 + 0.021, zr + rh - 0.02), role="handle")
    return spec
