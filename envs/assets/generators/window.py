"""Window: a frame standing on a sill block with a sliding pair of sashes (vertical double/single-hung or
horizontal slider, in front and rear tracks), one or two side-hinged casements, or a top-hung awning sash."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def _sash(
    spec: ArticulationSpec, link: str, x0: float, x1: float, z0: float, z1: float, y: float, bar: float, t: float
) -> None:
    """A glazed sash: four bars around a glass pane, in the plane y (thickness t along y)."""
    cx, cz = (x0 + x1) / 2, (z0 + z1) / 2
    for zc in (z0 + bar / 2, z1 - bar / 2):
        spec.add_box(link, (x1 - x0, t, bar), (cx, y, zc), role="door")
    for xc in (x0 + bar / 2, x1 - bar / 2):
        spec.add_box(link, (bar, t, z1 - z0 - 2 * bar), (xc, y, cz), role="door")
    spec.add_box(link, (x1 - x0 - 2 * bar, 0.006, z1 - z0 - 2 * bar), (cx, y, cz), role="glass")


def build(rng: np.random.Generator) -> ArticulationSpec:
    sill_h, w = rng.uniform(0.02, 0.06), rng.uniform(0.5, 1.0)
    h, fd, fw = rng.uniform(0.6, 1.05 - sill_h), rng.uniform(0.07, 0.12), rng.uniform(0.04, 0.07)
    bar, gap = rng.uniform(0.03, 0.05), 0.005
    t = rng.uniform(0.022, fd / 2 - 0.01)  # sash thickness; two tracks fit in the frame depth
    spec = ArticulationSpec("Window")
    spec.add_box("base", (w + 0.06, fd + 0.04, sill_h), (0, -0.02, sill_h / 2))
    z_top = sill_h + h
    for s in (-1, 1):
        spec.add_box("base", (fw, fd, h), (s * (w - fw) / 2, 0, sill_h + h / 2))
    for zc in (sill_h + fw / 2, z_top - fw / 2):
        spec.add_box("base", (w - 2 * fw, fd, fw), (0, 0, zc))
    x0, x1, z0, z1 = -w / 2 + fw + gap, w / 2 - fw - gap, sill_h + fw + gap, z_top - fw - gap  # sash bounds
    yf, yr = -(t + gap) / 2, (t + gap) / 2  # front and rear tracks
    kind = rng.choice(["vertical", "horizontal", "casement", "awning"])

    if kind in ("vertical", "horizontal"):
        # Sash 0 in the front track opens up (+z) or right (+x); sash 1 in the rear track opens down or left.
        # They overlap by one bar at the meeting rails. Single-hung/one-slider instances fix sash 1.
        both = rng.random() < 0.5
        v = kind == "vertical"
        mid0, mid1 = ((z0 + z1) / 2, (x0 + x1) / 2) if v else ((x0 + x1) / 2, (z0 + z1) / 2)
        travel = (z1 - z0 if v else x1 - x0) / 2 - bar / 2
        for i, (sign, y) in enumerate(((1.0, yf), (-1.0, yr))):
            lo, hi = (
                ((z0, mid0 + bar / 2) if sign > 0 else (mid0 - bar / 2, z1))
                if v
                else ((x0, mid0 + bar / 2) if sign > 0 else (mid0 - bar / 2, x1))
            )
            link = "base"
            if i == 0 or both:
                axis = (0, 0, sign) if v else (sign, 0, 0)
                link = spec.add_link(
                    f"link_{i}",
                    "base",
                    "prismatic",
                    (0, y, mid1),
                    axis=axis,
                    limits=(0.0, travel * rng.uniform(0.8, 1.0)),
                    semantic="window",
                )
            if v:
                _sash(spec, link, x0, x1, lo, hi, y, bar, t)
            else:
                _sash(spec, link, lo, hi, z0, z1, y, bar, t)
        # A pull on the front sash's meeting rail (the rear sash's would be in the front sash's way).
        if v:
            spec.add_box("link_0", (0.1, 0.02, 0.015), (0, yf - t / 2 - 0.01, mid0), role="handle")
        else:
            spec.add_box("link_0", (0.015, 0.02, 0.1), (mid0, yf - t / 2 - 0.01, mid1), role="handle")
    elif kind == "casement":
        # Hinged at the sash's outer front corner; opening swings it out toward -y: about -z for a hinge on the
        # left, +z on the right. Two casements meet in the middle.
        sides = [-1.0, 1.0] if rng.random() < 0.4 else [float(rng.choice([-1.0, 1.0]))]
        for i, side in enumerate(sides):
            edge = x0 if side < 0 else x1
            free = side * gap / 2 if len(sides) == 2 else (x1 if side < 0 else x0)
            spec.add_link(
                f"link_{i}",
                "base",
                "revolute",
                (edge, -t / 2, z0),
                axis=(0, 0, side),
                limits=(0.0, rng.uniform(1.0, 1.6)),
                semantic="window",
            )
            _sash(spec, f"link_{i}", min(edge, free), max(edge, free), z0, z1, 0.0, bar, t)
            spec.add_box(
                f"link_{i}", (0.015, 0.02, 0.12), (free + side * bar / 2, -t / 2 - 0.01, (z0 + z1) / 2), role="handle"
            )
    else:
        # Awning: hung from its top front edge, the bottom swings out toward -y (about -x).
        spec.add_link(
            "link_0",
            "base",
            "revolute",
            (0, -t / 2, z1),
            axis=(-1, 0, 0),
            limits=(0.0, rng.uniform(0.8, 1.3)),
            semantic="window",
        )
        _sash(spec, "link_0", x0, x1, z0, z1, 0.0, bar, t)
        spec.add_box("link_0", (0.12, 0.02, 0.015), (0, -t / 2 - 0.01, z0 + bar / 2), role="handle")
    return spec
