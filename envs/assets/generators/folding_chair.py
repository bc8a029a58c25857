"""FoldingChair: a fixed tube frame (front legs, rear posts rising into a backrest panel or slats, side rails and
floor stretchers) and a seat hinged at its back edge that folds up against the backrest (about a horizontal x axis)."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    hs, sw, sd = rng.uniform(0.42, 0.5), rng.uniform(0.4, 0.5), rng.uniform(0.36, 0.46)  # seat height, size
    hb, st, gap = rng.uniform(0.8, 1.0), rng.uniform(0.015, 0.03), 0.005  # back height, seat thickness
    r = rng.uniform(0.011, 0.016)  # tube radius (half-side for square tubes)
    round_tube = rng.random() < 0.5
    spec = ArticulationSpec("FoldingChair")
    xl, yr = sw / 2 + gap + r, sd / 2 + 0.03  # leg x; rear post y (behind the folded-up seat)
    y_off = -(yr - sd / 2) / 2  # centre the footprint in y

    def tube(p0: tuple[float, float, float], p1: tuple[float, float, float]) -> None:
        """An axis-aligned frame member from p0 to p1."""
        c = [(a + b) / 2 + (y_off if k == 1 else 0.0) for k, (a, b) in enumerate(zip(p0, p1))]
        k = int(np.argmax(np.abs(np.subtract(p1, p0))))
        length = abs(p1[k] - p0[k])
        if round_tube:
            spec.add_cylinder("base", r, length, c, axis="xyz"[k], sections=12)
        else:
            spec.add_box("base", [length if j == k else 2 * r for j in range(3)], c)

    for s in (-1, 1):
        tube((s * xl, -sd / 2, 0), (s * xl, -sd / 2, hs))  # front leg
        tube((s * xl, yr, 0), (s * xl, yr, hb))  # rear post
        tube((s * xl, -sd / 2 - r, hs - r), (s * xl, yr + r, hs - r))  # side rail
    for k in range(int(rng.integers(0, 3))):  # floor stretchers between the legs
        tube((-xl, (-sd / 2, yr)[k], 0.12), (xl, (-sd / 2, yr)[k], 0.12))
    tube((-xl, -sd / 2, hs - st / 2 - gap - r), (xl, -sd / 2, hs - st / 2 - gap - r))  # crossbar under the seat
    # Backrest between the rear posts: one panel or two or three slats.
    top, bh, pt = hb - 0.02, rng.uniform(0.15, 0.3), rng.uniform(0.015, 0.025)
    slats = 1 if rng.random() < 0.5 else int(rng.integers(2, 4))
    sh = bh / (2 * slats - 1)
    for k in range(slats):
        spec.add_box("base", (2 * xl, pt, sh), (0, yr + y_off, top - sh / 2 - 2 * k * sh))

    # Seat from the front legs back to the hinge at its rear edge (mid-thickness). It extends toward -y from the
    # axis, so rotating about -x folds it up; near pi/2 it stands just in front of the backrest.
    hinge = (0, sd / 2 + y_off, hs)
    spec.add_link(
        "link_0", "base", "revolute", hinge, axis=(-1, 0, 0), limits=(0.0, rng.uniform(1.3, 1.55)), semantic="seat"
    )
    spec.add_box("link_0", (sw, sd + r, st), (0, (hinge[1] - sd / 2 - r + y_off) / 2, hs))
    return spec
