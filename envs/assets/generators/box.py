"""Box: an open-topped hollow box closed by one lid hinged at the back top edge, or by two flaps on the side edges."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d, h = rng.uniform(0.5, 0.9), rng.uniform(0.35, 0.6), rng.uniform(0.3, 0.55)
    wall, gap = rng.uniform(0.015, 0.025), 0.005
    spec = ArticulationSpec("Box")
    spec.add_hollow_box("base", (w, d, h), (0, 0, h / 2), wall, open_side="+z")
    if rng.random() < 0.6:
        t = rng.uniform(0.02, 0.03)
        top = h + gap + t
        # Hinge along the lid's bottom back edge (on the rim); about -x the front edge rises.
        spec.add_link(
            "link_0",
            "base",
            "revolute",
            (0, d / 2, top - t),
            axis=(-1, 0, 0),
            limits=(0.0, rng.uniform(1.5, 2.0)),
            semantic="lid",
        )
        spec.add_box("link_0", (w, d, t), (0, 0, top - t / 2))
        spec.add_box("link_0", (min(0.12, 0.3 * w), 0.02, 0.015), (0, -d / 2 - 0.01, top - t / 2), role="handle")
    else:
        t = rng.uniform(0.008, 0.015)
        top = h + gap + t
        fw = w / 2 - gap / 2
        for i, sign in enumerate((-1.0, 1.0)):
            # Flap hinged on the top edge of the -x (+x) wall; about -y (+y) its free edge rises and folds outward.
            name = f"link_{i}"
            spec.add_link(
                name,
                "base",
                "revolute",
                (sign * w / 2, 0, top),
                axis=(0, sign, 0),
                limits=(0.0, rng.uniform(1.6, 2.4)),
                semantic="lid",
            )
            spec.add_box(name, (fw, d, t), (sign * (w / 2 - fw / 2), 0, top - t / 2))
    return spec
