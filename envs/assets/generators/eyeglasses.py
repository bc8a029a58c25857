"""Eyeglasses (scaled up, the frame 0.5-0.8 m wide): a pair of glasses standing upright on the table, facing -y.

The base is the front frame: two round or rectangular lens rims with lenses, a bridge, nose pads and hinge lugs
reaching back from the frame's outer ends. Two temples (thin bars 1.5-2.5 cm thick, their earpieces bent down to
the table) are hinged on the lugs about vertical axes; q = 0 is open (pointing +y), and folding swings each temple
inward behind the frame, as in PartNet-Mobility's eyeglasses. One temple (chosen per instance) folds flat behind the
frame (0 to pi/2); the other stops at an angle where it lies on the first one's back (about 1.3-1.5 rad), so the
two folded temples lie stacked instead of passing through each other.
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    lw, lh = rng.uniform(0.2, 0.28), rng.uniform(0.12, 0.2)  # lens width and height
    bw, ew = rng.uniform(0.05, 0.09), rng.uniform(0.02, 0.04)  # bridge and end piece widths
    rim, ft = rng.uniform(0.012, 0.02), rng.uniform(0.015, 0.025)  # rim band and frame thickness (y)
    wf = 2 * lw + bw + 2 * ew  # frame width
    t, ht = rng.uniform(0.015, 0.025), rng.uniform(0.02, 0.03)  # temple thickness (x) and height (z)
    gap = 0.005
    spec = ArticulationSpec("Eyeglasses")
    round_rims = rng.random() < 0.5
    fh = lw if round_rims else lh  # frame height; round lenses are lw across, the rims' bottoms on the table
    zc = fh / 2
    z_t = zc + fh * rng.uniform(0.2, 0.35)  # temple height
    for s in (-1, 1):
        xc = s * (bw / 2 + lw / 2)
        if round_rims:  # a rim disc behind a smaller lens disc
            spec.add_cylinder("base", lw / 2, ft, (xc, 0, zc), axis="y", sections=32)
            spec.add_cylinder(
                "base", lw / 2 - rim, 0.006, (xc, -ft / 2 - 0.002, zc), axis="y", role="glass", sections=32
            )
        else:
            for dz in (-1, 1):
                spec.add_box("base", (lw, ft, rim), (xc, 0, zc + dz * (lh - rim) / 2))
            for dx in (-1, 1):
                spec.add_box("base", (rim, ft, lh), (xc + dx * (lw - rim) / 2, 0, zc))
            spec.add_box("base", (lw - 2 * rim, 0.006, lh - 2 * rim), (xc, 0, zc), role="glass")
        spec.add_box("base", (0.015, 0.03, 0.04), (s * (bw / 2 + 0.012), ft / 2 + 0.015, zc - fh * 0.1))  # nose pad
    spec.add_box("base", (bw + 0.15 * fh + 0.02, ft, rim), (0, 0, zc + 0.3 * fh))  # bridge
    # End pieces reach in over the rims' outer edges at the temples' height; lugs carry the hinges behind the frame
    # by a temple's thickness, so a temple folded flat clears the frame.
    inward = (lw / 2 - np.sqrt((lw / 2) ** 2 - (z_t - zc) ** 2) if round_rims else 0.0) + 0.01
    y_h = ft / 2 + t + gap
    for s in (-1, 1):
        spec.add_box("base", (ew + inward + 0.005, ft, ht * 1.5), (s * (wf / 2 - (ew + inward - 0.005) / 2), 0, z_t))
        spec.add_box("base", (0.01, y_h + 0.005 - ft / 2, ht), (s * (wf / 2 - 0.005), (ft / 2 + y_h + 0.005) / 2, z_t))
        spec.add_cylinder("base", 0.008, ht * 1.2, (s * (wf / 2 - 0.005), y_h, z_t), sections=12)  # hinge barrel

    # Temples: about +z (-z) the right (left) temple's tip swings toward -x (+x), inward behind the frame.
    length = wf * rng.uniform(0.62, 0.78)
    drop = z_t - ht / 2 - 0.005  # earpiece reaching down to the table
    ear = rng.uniform(0.03, 0.05)
    flat_side = 1.0 if rng.random() < 0.5 else -1.0  # the temple that folds flat against the frame
    # The other temple stops where it lies behind the first: its front face clears the first one's back at the
    # start of their overlap (distance wf - length from its hinge).
    stop = float(np.arccos(min(1.0, (t + gap) / (wf - length))))
    for i, side in enumerate((-1.0, 1.0)):
        name = f"link_{i}"
        upper = np.pi / 2 if side == flat_side else stop
        spec.add_link(
            name,
            "base",
            "revolute",
            (side * wf / 2, y_h, z_t),
            axis=(0, 0, side),
            limits=(0.0, upper),
            semantic="temple",
        )
        x = side * (wf / 2 - t / 2)
        spec.add_box(name, (t, length, ht), (x, y_h + length / 2, z_t), role="handle")
        spec.add_box(name, (t, ear, drop), (x, y_h + length - ear / 2, z_t - ht / 2 - drop / 2), role="handle")
    return spec
