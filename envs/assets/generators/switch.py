"""Switch (scaled up): a wall plate standing upright facing -y (with a back box behind it), or a switch box lying on
the table with its plate facing up, carrying a row of 1-3 toggles, 1-3 rockers or 1-2 slide switches (the varieties
of PartNet-Mobility's Switch: lever toggles and rocker paddles on a plate, a few slide switches).

- toggle: a paddle 6-9 cm long sticking out of the plate, revolute about x through a pivot inside the plate just
  behind it; range +-0.3-0.45 rad about the middle, or 0..0.6-0.9 rad from one end (either sign);
- rocker: a wide paddle in a raised frame, revolute about x through its own centre just behind it, 0.45-0.6 rad in
  all, half each way;
- slide: a knob in a framed track, prismatic along x or along the plate's long side (z on the wall, y on the box),
  2-5 cm from one end of the track.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec

Vec = tuple[float, float, float]


def build(rng: np.random.Generator) -> ArticulationSpec:
    spec = ArticulationSpec("Switch")
    w, hp, t = rng.uniform(0.3, 0.6), rng.uniform(0.3, 0.6), rng.uniform(0.02, 0.035)
    lying = rng.random() < 0.3
    # Plate coordinates: u along x, v along the plate's long side, n out of its face (0 on the face).
    if lying:
        hb = rng.uniform(0.08, 0.15)
        spec.add_box("base", (0.9 * w, 0.9 * hp, hb), (0, 0, hb / 2))
        spec.add_box("base", (w, hp, t), (0, 0, hb + t / 2))

        def at(u: float, v: float, n: float) -> Vec:
            return (u, v, hb + t + n)

        def size(su: float, sv: float, sn: float) -> Vec:
            return (su, sv, sn)

        v_axis: Vec = (0.0, 1.0, 0.0)
    else:
        back = rng.uniform(0.03, 0.06)
        face = -(t + back) / 2
        spec.add_box("base", (w, t, hp), (0, face + t / 2, hp / 2))
        spec.add_box("base", (0.7 * w, back, 0.7 * hp), (0, face + t + back / 2, hp / 2))

        def at(u: float, v: float, n: float) -> Vec:
            return (u, face - n, hp / 2 + v)

        def size(su: float, sv: float, sn: float) -> Vec:
            return (su, sn, sv)

        v_axis = (0.0, 0.0, 1.0)
    for sx in (-1, 1):  # screw heads
        spec.add_box("base", size(0.012, 0.012, 0.004), at(0, sx * (hp / 2 - 0.04), 0.002), role="handle")

    kind = rng.choice(["toggle", "rocker", "slide"], p=[0.45, 0.35, 0.2])
    n = int(rng.integers(1, 3 if kind == "slide" else 4))
    pitch = min(0.15, (w - 0.08) / n)
    us = [(i - (n - 1) / 2) * pitch for i in range(n)]
    if kind == "toggle":
        _toggles(spec, rng, us, at, size)
    elif kind == "rocker":
        _rockers(spec, rng, us, pitch, hp, at, size)
    else:
        _slides(spec, rng, us, pitch, hp, at, size, v_axis)
    return spec


def _toggles(
    spec: ArticulationSpec, rng: np.random.Generator, us: list[float], at: Callable[..., Vec], size: Callable[..., Vec]
) -> None:
    length, a, b = rng.uniform(0.06, 0.09), rng.uniform(0.028, 0.038), rng.uniform(0.018, 0.025)
    r_collar = max(a, b) * 0.8
    style = rng.choice(["middle", "up", "down"])
    swing = rng.uniform(0.3, 0.45) if style == "middle" else rng.uniform(0.6, 0.9)
    limits = {"middle": (-swing, swing), "up": (0.0, swing), "down": (-swing, 0.0)}[style]
    for i, u in enumerate(us):
        spec.add_box("base", size(2 * r_collar + 0.02, 2 * r_collar + 0.03, 0.008), at(u, 0, 0.004))  # escutcheon
        name = spec.add_link(
            f"link_{i}", "base", "revolute", at(u, 0, -0.01), axis=(1, 0, 0), limits=limits, semantic="toggle"
        )
        spec.add_box(name, size(a, b, length + 0.01), at(u, 0, (length - 0.01) / 2), role="handle")
        spec.add_box(name, size(a * 1.15, b * 1.3, 0.012), at(u, 0, length - 0.006), role="handle")  # tip


def _frame(
    spec: ArticulationSpec,
    su: float,
    sv: float,
    height: float,
    u: float,
    at: Callable[..., Vec],
    size: Callable[..., Vec],
) -> None:
    """A raised rim of four bars (1 cm wide) around an su x sv opening at (u, 0) on the plate."""
    bar = 0.01
    for s in (-1, 1):
        spec.add_box("base", size(bar, sv + 2 * bar, height), at(u + s * (su + bar) / 2, 0, height / 2))
        spec.add_box("base", size(su, bar, height), at(u, s * (sv + bar) / 2, height / 2))


def _rockers(
    spec: ArticulationSpec,
    rng: np.random.Generator,
    us: list[float],
    pitch: float,
    hp: float,
    at: Callable[..., Vec],
    size: Callable[..., Vec],
) -> None:
    su = min(rng.uniform(0.05, 0.08), pitch - 0.035)
    sv, sn = min(rng.uniform(0.13, 0.18), hp - 0.12), rng.uniform(0.015, 0.025)
    half = rng.uniform(0.45, 0.6) / 2
    for i, u in enumerate(us):
        _frame(spec, su + 0.006, sv + 0.006, sn * 0.6, u, at, size)
        name = spec.add_link(
            f"link_{i}", "base", "revolute", at(u, 0, -0.005), axis=(1, 0, 0), limits=(-half, half), semantic="rocker"
        )
        spec.add_box(name, size(su, sv, sn + 0.005), at(u, 0, (sn - 0.005) / 2), role="handle")
        spec.add_box(name, size(su * 0.6, 0.006, 0.004), at(u, sv / 4, sn + 0.002))  # "on" mark


def _slides(
    spec: ArticulationSpec,
    rng: np.random.Generator,
    us: list[float],
    pitch: float,
    hp: float,
    at: Callable[..., Vec],
    size: Callable[..., Vec],
    v_axis: Vec,
) -> None:
    travel, k, kn = rng.uniform(0.025, 0.05), rng.uniform(0.03, 0.04), rng.uniform(0.025, 0.035)
    along_u = rng.random() < 0.4 and pitch > travel + k + 0.04
    for i, u in enumerate(us):
        lu, lv = (travel + k, k) if along_u else (k, travel + k)
        _frame(spec, lu + 0.004, lv + 0.004, 0.01, u, at, size)
        spec.add_box("base", size(lu * 0.8, lv * 0.8, 0.002), at(u, 0, 0.001), role="handle")  # track groove
        start = (u - travel / 2, 0.0) if along_u else (u, -travel / 2)
        name = spec.add_link(
            f"link_{i}",
            "base",
            "prismatic",
            at(*start, kn),
            axis=(1, 0, 0) if along_u else v_axis,
            limits=(0.0, travel),
            semantic="slider",
        )
        spec.add_box(name, size(k, k, kn + 0.004), at(*start, (kn - 0.004) / 2), role="handle")
