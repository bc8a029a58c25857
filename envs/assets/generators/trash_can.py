"""TrashCan: a round (tube) or square (hollow box) bin with a back-hinged lid, or (square only) a two-flap
butterfly lid or a fixed hood with a front swing flap."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    h, wall, gap, lt = rng.uniform(0.55, 0.95), 0.012, 0.005, rng.uniform(0.02, 0.035)
    spec = ArticulationSpec("TrashCan")
    round_bin = rng.random() < 0.5
    style = "back" if round_bin else rng.choice(["back", "back", "butterfly", "swing"])
    hh = rng.uniform(0.18, 0.3) if style == "swing" else 0.0  # hood height on top of the bin
    hb = h - hh  # bin wall height
    if round_bin:
        r = rng.uniform(0.17, 0.3)
        w = d = 2 * r
        spec.add_tube("base", r - wall, r, hb, (0, 0, hb / 2))
        spec.add_cylinder("base", r - wall, 0.015, (0, 0, 0.0075), sections=24)
    else:
        w, d = rng.uniform(0.3, 0.5), rng.uniform(0.28, 0.45)
        spec.add_hollow_box("base", (w, d, hb), (0, 0, hb / 2), wall, open_side="+z")
    if rng.random() < 0.4:  # foot pedal at the front (decorative)
        spec.add_box("base", (0.12, 0.07, 0.025), (0, -d / 2 - 0.035, 0.0125), role="handle")
    z0 = h + gap  # underside of a lid resting on the rim

    if style == "back":
        # Hinge at the lid's bottom back edge; the lid extends toward -y, so rotating about -x lifts it.
        spec.add_box("base", (0.08, 0.02, 0.04), (0, d / 2 + 0.005, h - 0.02))  # hinge block
        spec.add_link(
            "link_0",
            "base",
            "revolute",
            (0, d / 2 + 0.01, z0),
            axis=(-1, 0, 0),
            limits=(0.0, rng.uniform(1.2, 1.9)),
            semantic="lid",
        )
        if round_bin:
            spec.add_cylinder("link_0", d / 2 + 0.01, lt, (0, 0, z0 + lt / 2), sections=24)
        else:
            spec.add_box("link_0", (w + 0.01, d + 0.01, lt), (0, 0, z0 + lt / 2))
        spec.add_box("link_0", (0.1, 0.03, 0.02), (0, -d / 2 + 0.01, z0 + lt + 0.01), role="handle")
    elif style == "butterfly":
        # Two halves hinged at the side edges (axes along y); the left half turns about -y, the right about +y.
        for i, s in enumerate((-1, 1)):
            spec.add_link(
                f"link_{i}",
                "base",
                "revolute",
                (s * (w / 2 + 0.005), 0, z0),
                axis=(0, s, 0),
                limits=(0.0, rng.uniform(1.2, 1.8)),
                semantic="lid",
            )
            spec.add_box(f"link_{i}", (w / 2 + 0.005 - gap / 2, d + 0.01, lt), (s * (w / 4 + gap / 2), 0, z0 + lt / 2))
            spec.add_box(f"link_{i}", (0.03, 0.1, 0.02), (s * 0.03, 0, z0 + lt + 0.01), role="handle")
    else:
        # A fixed hood (top, back, sides, a front band); the flap below the band hangs from a hinge under it and
        # swings out toward -y (about -x).
        band = rng.uniform(0.03, 0.06)
        spec.add_box("base", (w, d, wall), (0, 0, h - wall / 2))
        spec.add_box("base", (w, wall, hh - wall), (0, d / 2 - wall / 2, hb + (hh - wall) / 2))
        for s in (-1, 1):
            spec.add_box("base", (wall, d - 2 * wall, hh - wall), (s * (w - wall) / 2, 0, hb + (hh - wall) / 2))
        spec.add_box("base", (w, wall, band), (0, -d / 2 + wall / 2, h - wall - band / 2))
        hinge = (0, -d / 2 + wall / 2, h - wall - band - gap)
        spec.add_link(
            "link_0", "base", "revolute", hinge, axis=(-1, 0, 0), limits=(0.0, rng.uniform(1.0, 1.4)), semantic="lid"
        )
        spec.add_box(
            "link_0", (w - 2 * wall - 2 * gap, wall, hinge[2] - hb - 2 * gap), (0, hinge[1], (hb + hinge[2]) / 2 + gap)
        )
        spec.add_box("link_0", (0.1, 0.02, 0.025), (0, hinge[1] - wall / 2 - 0.01, hb + 0.05), role="handle")
    return spec
