"""StorageFurniture: a hollow cabinet (plinth, legs or none) split by divider plates into compartments holding
drawers (prismatic, open-top drawer boxes sliding out along -y) and/or hinged doors (vertical axes), in layouts that
are drawers-only, doors-only, drawers above doors, or a drawer column beside a door."""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec

WALL, FRONT_T, GAP = 0.018, 0.02, 0.005


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d = rng.uniform(0.5, 1.0), rng.uniform(0.35, 0.55)
    foot = rng.choice(["plinth", "legs", "none"])
    p = 0.0 if foot == "none" else rng.uniform(0.04, 0.1)
    mode = rng.choice(["drawers", "doors", "mixed"])
    # Each column: (x_lo, x_hi, cells) with cells (z fraction of the column's height, kind); "door1"/"door2" are
    # one or two doors side by side. Coordinates are wall centrelines.
    n2 = 2 if w > 0.65 and rng.random() < 0.6 else 1
    if mode == "drawers":
        rows = int(rng.integers(1, 5))
        h = p + rows * rng.uniform(0.18, min(0.3, (1.05 - p) / rows))
        ncol = 2 if rows <= 2 and w > 0.7 and rng.random() < 0.5 else 1
        layout = [(k / ncol, (k + 1) / ncol, [(1 / rows, "drawer")] * rows) for k in range(ncol)]
    elif mode == "doors":
        h = rng.uniform(0.5, 1.05)
        layout = [(0.0, 1.0, [(1.0, f"door{n2}")])]
    elif w > 0.7 and rng.random() < 0.5:  # a drawer column beside a one-door column
        h, rows, f = rng.uniform(0.6, 1.05), int(rng.integers(2, 4)), rng.uniform(0.4, 0.55)
        drawers, door = [(1 / rows, "drawer")] * rows, [(1.0, "door1")]
        layout = (
            [(0.0, f, drawers), (f, 1.0, door)] if rng.random() < 0.5 else [(0.0, 1 - f, door), (1 - f, 1.0, drawers)]
        )
    else:  # drawer rows above doors
        h, rows = rng.uniform(0.6, 1.05), int(rng.integers(1, 3))
        fr = rng.uniform(0.14, 0.2) / (h - p)
        layout = [(0.0, 1.0, [(1 - rows * fr, f"door{n2}")] + [(fr, "drawer")] * rows)]

    spec = ArticulationSpec("StorageFurniture")
    spec.add_hollow_box("base", (w, d, h - p), (0, 0, (h + p) / 2), WALL, open_side="-y")
    if foot == "plinth":
        spec.add_box("base", (w - 0.04, d - 0.04, p), (0, 0.01, p / 2))
    elif foot == "legs":
        for sx in (-1, 1):
            for sy in (-1, 1):
                spec.add_cylinder("base", 0.02, p, (sx * (w / 2 - 0.04), sy * (d / 2 - 0.04), p / 2))
    xl, xr, zb, zt = -w / 2 + WALL / 2, w / 2 - WALL / 2, p + WALL / 2, h - WALL / 2
    y_in, yf = d - WALL, -d / 2 - FRONT_T / 2  # depth from the front edge to the back wall; front-panel plane
    n = 0
    for c0, c1, cells in layout:
        x0, x1 = xl + c0 * (xr - xl), xl + c1 * (xr - xl)
        if c0 > 0:
            spec.add_box("base", (WALL, y_in, zt - zb), (x0, -d / 2 + y_in / 2, (zb + zt) / 2))
        z0 = zb
        for frac, kind in cells:
            z1 = z0 + frac * (zt - zb)
            if z1 < zt - 1e-9:
                spec.add_box("base", (x1 - x0 - WALL, y_in, WALL), ((x0 + x1) / 2, -d / 2 + y_in / 2, z1))
            # Front panels cover the outer walls, and inner dividers up to their middle, less a gap.
            fx0 = x0 + (GAP / 2 if c0 > 0 else GAP - WALL / 2)
            fx1 = x1 - (GAP / 2 if c1 < 1 else GAP - WALL / 2)
            fz0 = z0 + (GAP / 2 if z0 > zb else GAP - WALL / 2)
            fz1 = z1 - (GAP / 2 if z1 < zt - 1e-9 else GAP - WALL / 2)
            if kind == "drawer":
                name, dd = f"link_{n}", y_in * rng.uniform(0.8, 0.95) - GAP
                spec.add_link(
                    name,
                    "base",
                    "prismatic",
                    ((fx0 + fx1) / 2, -d / 2, (fz0 + fz1) / 2),
                    axis=(0, -1, 0),
                    limits=(0.0, dd * rng.uniform(0.7, 0.9)),
                    semantic="drawer",
                )
                spec.add_box(name, (fx1 - fx0, FRONT_T, fz1 - fz0), ((fx0 + fx1) / 2, yf, (fz0 + fz1) / 2))
                bh = z1 - z0 - WALL - 2 * GAP - 0.01
                spec.add_hollow_box(
                    name,
                    (x1 - x0 - WALL - 2 * GAP, dd, bh),
                    ((x0 + x1) / 2, -d / 2 + dd / 2, z0 + WALL / 2 + GAP + bh / 2),
                    0.012,
                    "+z",
                )
                spec.add_box(
                    name,
                    (min(0.25, 0.4 * (fx1 - fx0)), 0.03, 0.02),
                    ((fx0 + fx1) / 2, yf - FRONT_T / 2 - 0.015, fz1 - min(0.06, (fz1 - fz0) / 2)),
                    role="handle",
                )
                n += 1
                z0 = z1
                continue
            if z1 - z0 > 0.4:  # shelf behind the doors
                spec.add_box("base", (x1 - x0 - WALL, y_in, WALL), ((x0 + x1) / 2, -d / 2 + y_in / 2, (z0 + z1) / 2))
            nd = int(kind[-1])
            # A door hinges at the outer front corner of its leaf; opening swings the free edge toward -y: about
            # +z for a hinge on the right (+x), -z on the left. Single doors beside drawers hinge on the outside.
            outer = 1.0 if c1 == 1.0 else -1.0
            sides = [-1.0, 1.0] if nd == 2 else [outer if len(layout) > 1 else float(rng.choice([-1.0, 1.0]))]
            xm = (fx0 + fx1) / 2
            for s in sides:
                edge = fx1 if s > 0 else fx0
                free = (xm + s * GAP / 2) if nd == 2 else (fx0 if s > 0 else fx1)
                name = f"link_{n}"
                spec.add_link(
                    name,
                    "base",
                    "revolute",
                    (edge, -d / 2 - FRONT_T, fz0),
                    axis=(0, 0, s),
                    limits=(0.0, rng.uniform(1.4, 2.0)),
                    semantic="door",
                )
                spec.add_box(name, (abs(edge - free), FRONT_T, fz1 - fz0), ((edge + free) / 2, yf, (fz0 + fz1) / 2))
                hz = (fz0 + fz1) / 2 if fz1 - fz0 < 0.5 else fz0 + 0.6 * (fz1 - fz0)
                spec.add_box(
                    name,
                    (0.02, 0.03, min(0.2, 0.5 * (fz1 - fz0))),
                    (free + s * 0.04, yf - FRONT_T / 2 - 0.015, hz),
                    role="handle",
                )
                n += 1
            z0 = z1
    return spec
