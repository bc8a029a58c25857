"""Laptop: a base slab with a keyboard and touchpad, and a screen lid hinged at the back edge of the base."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w = rng.uniform(0.6, 0.95)
    d = w * rng.uniform(0.62, 0.75)
    tb, tl, gap = rng.uniform(0.025, 0.045), rng.uniform(0.012, 0.025), 0.005
    spec = ArticulationSpec("Laptop")
    spec.add_box("base", (w, d, tb), (0, 0, tb / 2))
    # Keyboard and touchpad: thin dark plates on the top face of the base.
    kb_w, kb_d = w * rng.uniform(0.8, 0.9), d * rng.uniform(0.4, 0.5)
    kb_y = d / 2 - 0.03 - kb_d / 2
    spec.add_box("base", (kb_w, kb_d, 0.002), (0, kb_y, tb + 0.001), role="handle")
    pad_d = min(d * rng.uniform(0.2, 0.3), kb_y - kb_d / 2 - 0.04 + d / 2)
    spec.add_box(
        "base",
        (w * rng.uniform(0.25, 0.35), pad_d, 0.002),
        (0, kb_y - kb_d / 2 - 0.02 - pad_d / 2, tb + 0.001),
        role="handle",
    )
    # Hinge barrel along the back edge of the base.
    spec.add_cylinder("base", 0.006, w * rng.uniform(0.5, 0.9), (0, d / 2, tb), axis="x")

    # Lid lying on the base at q = 0; the hinge is at its back edge, mid-thickness. The lid extends toward -y from
    # the hinge, so rotating about -x lifts its free (front) edge up and back.
    z0 = tb + 0.002 + gap
    hinge = (0.0, d / 2, z0 + tl / 2)
    spec.add_link(
        "link_0", "base", "revolute", hinge, axis=(-1, 0, 0), limits=(0.0, rng.uniform(1.6, 2.0)), semantic="lid"
    )
    spec.add_box("link_0", (w, d, tl), (0, 0, z0 + tl / 2))
    bezel = rng.uniform(0.015, 0.035)
    spec.add_box("link_0", (w - 2 * bezel, d - 2 * bezel, 0.002), (0, 0, z0 - 0.0005), role="glass")  # screen face
    return spec
