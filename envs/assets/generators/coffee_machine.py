"""CoffeeMachine: PartNet-Mobility's two varieties, each a back column with a head overhanging the front, with 2-4
movable parts drawn from its kind's set.

- espresso: a drip tray at the foot between side cheeks, a group head under the head. Parts: a portafilter under the
  group head turning about its vertical axis (revolute z, 0..0.5-0.9 rad, the lock twist); the drip tray sliding
  out (prismatic along -y, 5-15 cm); a steam wand hanging from the head's underside that swings forward (revolute
  about x, 0..0.5-0.9 rad); controls on the head's front.
- drip: a warming plate with a glass carafe, a reservoir in the column. Parts: a filter drawer sliding out of the
  head (prismatic along -y, 5-15 cm); controls on the warming plate's front.
- both: a water-tank lid on top, hinged at its back edge (revolute about -x, 0..1.1-1.5 rad); a knob with a pointer
  (revolute about its own y axis, 0..1.5-2.6 rad); one or two push buttons (prismatic along +y, 1.5-2.5 cm).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec

LinkFn = Callable[..., str]  # adds a link with the next free name: (parent, joint type, origin, axis, limits, semantic)


def build(rng: np.random.Generator) -> ArticulationSpec:
    w, d, h = rng.uniform(0.28, 0.42), rng.uniform(0.3, 0.4), rng.uniform(0.4, 0.55)
    dc, hh = d * rng.uniform(0.5, 0.6), rng.uniform(0.12, 0.16)  # column depth, head height
    spec = ArticulationSpec("CoffeeMachine")
    espresso = rng.random() < 0.5
    candidates = (
        ["portafilter", "tray", "wand", "lid", "knob", "buttons"] if espresso else ["filter", "lid", "knob", "buttons"]
    )
    k = int(rng.integers(2, 5))
    parts = [str(p) for p in rng.choice(candidates, size=min(k, len(candidates)), replace=False)]
    n_buttons = 0
    if "buttons" in parts:
        n_buttons = 2 if len(parts) < 4 and rng.random() < 0.5 else 1
    y_col = d / 2 - dc  # the column's front face
    spec.add_box("base", (w, dc, h), (0, d / 2 - dc / 2, h / 2))
    spec.add_box("base", (w, d - dc, hh), (0, (y_col - d / 2) / 2, h - hh / 2))  # head
    counter = iter(range(8))

    def link(
        parent: str,
        joint: str,
        origin: tuple[float, ...],
        axis: tuple[float, ...],
        limits: tuple[float, float],
        semantic: str,
    ) -> str:
        return spec.add_link(
            f"link_{next(counter)}", parent, joint, origin, axis=axis, limits=limits, semantic=semantic
        )

    if espresso:
        zc = h - hh / 2  # controls on the head's front
        _espresso(spec, rng, parts, link, w, d, h, hh, y_col)
    else:
        zc = _drip(spec, rng, parts, link, w, d, h, hh, y_col)
    # Controls on the front face (y = -d/2): the knob on the right, buttons from the left.
    if "knob" in parts:
        rk, tk = min(rng.uniform(0.025, 0.035), zc - 0.008), rng.uniform(0.02, 0.03)
        xk = w / 2 - rk - 0.03
        kn = link("base", "revolute", (xk, -d / 2, zc), (0, -1, 0), (0.0, rng.uniform(1.5, 2.6)), "knob")
        spec.add_cylinder(kn, rk, tk, (xk, -d / 2 - tk / 2, zc), axis="y", role="handle", sections=20)
        # A pointer fin from the hub to the rim, 2 cm proud of the face: the turn shows in a point cloud.
        spec.add_box(kn, (0.01, 0.02, rk * 0.95), (xk, -d / 2 - tk - 0.01, zc + rk * 0.475), role="body")
    for i in range(n_buttons):
        bw, bh = rng.uniform(0.035, 0.045), rng.uniform(0.03, 0.035)
        bd, travel = rng.uniform(0.028, 0.035), rng.uniform(0.015, 0.025)
        xb = -w / 2 + 0.03 + bw / 2 + i * (bw + 0.015)
        b = link("base", "prismatic", (xb, -d / 2 - bd, zc), (0, 1, 0), (0.0, travel), "button")
        spec.add_box(b, (bw, bd + 0.005, bh), (xb, -d / 2 - bd / 2 + 0.0025, zc), role="handle")
    return spec


def _espresso(
    spec: ArticulationSpec,
    rng: np.random.Generator,
    parts: list[str],
    link: LinkFn,
    w: float,
    d: float,
    h: float,
    hh: float,
    y_col: float,
) -> None:
    ht, cheek, gap = rng.uniform(0.04, 0.06), 0.015, 0.004
    depth = y_col + d / 2  # the free depth in front of the column
    for s in (-1, 1):  # side cheeks flanking the tray
        spec.add_box("base", (cheek, depth, ht + 0.01), (s * (w - cheek) / 2, (y_col - d / 2) / 2, (ht + 0.01) / 2))
    tray = "base"
    yt0 = -d / 2 - 0.01  # the tray's front, a little proud of the cheeks
    if "tray" in parts:
        tray = link(
            "base",
            "prismatic",
            (0, yt0, ht / 2),
            (0, -1, 0),
            (0.0, rng.uniform(0.05, min(0.15, 0.8 * depth))),
            "drawer",
        )
    tw = w - 2 * cheek - 2 * gap
    spec.add_box(tray, (tw, depth + 0.01 - gap, ht), (0, (yt0 + y_col - gap) / 2, ht / 2))
    spec.add_box(tray, (tw * 0.85, depth * 0.7, 0.004), (0, y_col - gap - depth * 0.4, ht + 0.002), role="handle")
    # Group head under the head; the portafilter's basket hangs below it, its handle toward the front.
    yg, zh = (y_col - d / 2) / 2 + 0.01, h - hh
    rg = rng.uniform(0.04, 0.05)
    spec.add_cylinder("base", rg + 0.01, 0.02, (0, yg, zh - 0.01), sections=20)
    pf = "base"
    if "portafilter" in parts:
        pf = link(
            "base",
            "revolute",
            (0, yg, zh - 0.02),
            (0, 0, rng.choice([-1.0, 1.0])),
            (0.0, rng.uniform(0.5, 0.9)),
            "lever",
        )
    hb_ = rng.uniform(0.04, 0.05)
    spec.add_cylinder(pf, rg, hb_, (0, yg, zh - 0.02 - hb_ / 2), sections=20)
    lh = rng.uniform(0.12, 0.17)
    spec.add_box(pf, (0.032, lh, 0.03), (0, yg - rg - lh / 2 + 0.01, zh - 0.02 - hb_ / 2), role="handle")
    # Steam wand on the left of the underside, hanging down; about -x its tip swings forward (-y).
    xw, yw, lw = -w / 2 + 0.045, yg - 0.01, rng.uniform(0.1, 0.14)
    spec.add_cylinder("base", 0.018, 0.02, (xw, yw, zh - 0.01), sections=12)
    wand = "base"
    if "wand" in parts:
        wand = link("base", "revolute", (xw, yw, zh - 0.02), (-1, 0, 0), (0.0, rng.uniform(0.5, 0.9)), "wand")
    spec.add_cylinder(wand, 0.012, lw, (xw, yw, zh - 0.02 - lw / 2), sections=12)
    spec.add_cylinder(wand, 0.018, lw * 0.4, (xw, yw, zh - 0.02 - lw * 0.25), role="handle", sections=12)
    _lid(spec, rng, parts, link, w, d, h, y_col)


def _drip(
    spec: ArticulationSpec,
    rng: np.random.Generator,
    parts: list[str],
    link: LinkFn,
    w: float,
    d: float,
    h: float,
    hh: float,
    y_col: float,
) -> float:
    """Builds the drip machine's parts; returns the height of its controls."""
    hb = rng.uniform(0.06, 0.09)
    spec.add_box("base", (w, y_col + d / 2, hb), (0, (y_col - d / 2) / 2, hb / 2))  # warming plate
    # Glass carafe on the plate, its handle on the right.
    depth = y_col + d / 2
    rc = min(0.42 * depth, 0.3 * w)
    yc, hc = (y_col - d / 2) / 2, h - hh - hb - rng.uniform(0.02, 0.04)
    spec.add_cylinder("base", rc + 0.01, 0.008, (0, yc, hb + 0.004), role="handle", sections=24)  # hot plate
    spec.add_cylinder("base", rc, hc, (0, yc, hb + hc / 2), role="glass", sections=24)
    spec.add_cylinder("base", rc * 0.9, 0.02, (0, yc, hb + hc - 0.01), role="handle", sections=24)
    spec.add_box("base", (0.025, 0.03, hc * 0.6), (-rc - 0.03, yc, hb + hc * 0.5), role="handle")
    for z in (hb + hc * 0.25, hb + hc * 0.75):
        spec.add_box("base", (0.04, 0.025, 0.02), (-rc - 0.012, yc, z), role="handle")
    # Filter drawer in the head: a front panel flush with the head's face and a basket behind it.
    if "filter" in parts:
        travel = rng.uniform(0.05, min(0.15, 0.8 * depth))
        fw, fh = w * rng.uniform(0.55, 0.7), hh * rng.uniform(0.55, 0.7)
        zf = h - hh + fh / 2 + 0.01
        dr = link("base", "prismatic", (0, -d / 2, zf), (0, -1, 0), (0.0, travel), "drawer")
        spec.add_box(dr, (fw, 0.015, fh), (0, -d / 2 - 0.0075, zf))
        spec.add_box(dr, (fw * 0.9, travel + 0.02, fh * 0.8), (0, -d / 2 + (travel + 0.02) / 2, zf))
        spec.add_box(dr, (0.1, 0.025, 0.02), (0, -d / 2 - 0.0275, zf), role="handle")
    _lid(spec, rng, parts, link, w, d, h, y_col)
    return hb / 2


def _lid(
    spec: ArticulationSpec,
    rng: np.random.Generator,
    parts: list[str],
    link: LinkFn,
    w: float,
    d: float,
    h: float,
    y_col: float,
) -> None:
    """The water tank's lid on the column's top (a fixed plate when the lid is not a movable part)."""
    lt, y1 = rng.uniform(0.015, 0.025), d / 2 - 0.015
    y0 = y_col + 0.02
    lid = "base"
    if "lid" in parts:
        # Hinge along the lid's back edge; the lid extends toward -y, so about -x its front edge lifts.
        lid = link("base", "revolute", (0, y1, h), (-1, 0, 0), (0.0, rng.uniform(1.1, 1.5)), "lid")
    spec.add_box(lid, (w - 0.04, y1 - y0, lt), (0, (y0 + y1) / 2, h + lt / 2))
    spec.add_box(lid, (0.08, 0.02, 0.015), (0, y0 + 0.015, h + lt + 0.0075), role="handle")
