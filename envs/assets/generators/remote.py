"""Remote (scaled up): a remote control lying flat on the table, its length along y, with 2-6 push buttons.

Each button is its own link sliding down into the body (prismatic about -z, 1.5-3 cm, q = 0 up), round or square,
3-7 cm across, laid out as a power button near the far (+y) end and a column or grid of buttons below it, after
PartNet-Mobility's TV and air-conditioner remotes. Some instances also carry a rocker (volume/channel) key turning
about x through its own centre (about -0.2 to +0.2 rad).
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    length, w, t = rng.uniform(0.5, 0.8), rng.uniform(0.14, 0.22), rng.uniform(0.04, 0.065)
    spec = ArticulationSpec("Remote")
    spec.add_box("base", (w, length, t), (0, 0, t / 2))
    if rng.random() < 0.6:  # an IR window at the far end
        spec.add_box("base", (w * 0.5, 0.01, t * 0.4), (0, length / 2 + 0.004, t * 0.55), role="glass")

    n = int(rng.integers(2, 7))
    rocker = rng.random() < 0.4
    rl = rng.uniform(0.14, 0.18)  # rocker length
    round_keys = rng.random() < 0.5
    # Rows from the far (+y) end toward the near end: the power button alone, then rows of one or two keys, then
    # the rocker if any; the pitch shrinks to fit the rows on the remote.
    two_cols = n > 3
    rows = 1 + (int(np.ceil((n - 1) / 2)) if two_cols else n - 1)
    y0 = length / 2 - rng.uniform(0.04, 0.07)
    room = y0 + length / 2 - 0.04 - (rl + 0.02 if rocker else 0.0)
    pitch = min(rng.uniform(0.07, 0.11), room / rows)
    size = min(rng.uniform(0.03, 0.07), pitch - 0.015, (w - 0.045) / 2 if two_cols else w - 0.04)
    slots = [(0.0, y0 - pitch / 2)]
    y = y0 - 1.5 * pitch
    while len(slots) < n:
        if two_cols and n - len(slots) >= 2:
            dx = (size + 0.025) / 2
            slots += [(-dx, y), (dx, y)]
        else:
            slots.append((0.0, y))
        y -= pitch
    y_r = y + pitch / 2 - 0.01 - rl / 2
    for i, (x, yc) in enumerate(slots):
        key = min(size * 1.3, pitch - 0.015, 0.07) if i == 0 else size  # a larger power button
        _button(spec, rng, f"link_{i}", (x, yc), t, key, round_keys)
    if rocker:
        # A long key whose centre sits on the pivot; tilting either way pushes one end into the body.
        rw, rt = rng.uniform(0.04, 0.06), 0.02
        half = rng.uniform(0.2, 0.25)
        zc = t + rt / 2 - 0.004
        name = f"link_{len(slots)}"
        spec.add_link(name, "base", "revolute", (0, y_r, zc), axis=(1, 0, 0), limits=(-half, half), semantic="button")
        spec.add_box(name, (rw, rl, rt), (0, y_r, zc), role="handle")
        for s in (-1, 1):  # raised + / - marks at the two ends
            spec.add_box(name, (rw * 0.5, 0.012, 0.006), (0, y_r + s * rl * 0.32, zc + rt / 2 + 0.003), role="body")
    return spec


def _button(
    spec: ArticulationSpec,
    rng: np.random.Generator,
    name: str,
    xy: tuple[float, float],
    t: float,
    size: float,
    round_key: bool,
) -> None:
    """A key whose top stands ``travel`` + 5 mm above the body; pressing (q up to ``travel``) moves it along -z."""
    travel = rng.uniform(0.015, 0.03)
    hk = travel + 0.005 + 0.01  # the bottom 1 cm stays inside the body
    zc = t + travel + 0.005 - hk / 2
    spec.add_link(
        name, "base", "prismatic", (xy[0], xy[1], t), axis=(0, 0, -1), limits=(0.0, travel), semantic="button"
    )
    if round_key:
        spec.add_cylinder(name, size / 2, hk, (xy[0], xy[1], zc), role="handle", sections=20)
    else:
        spec.add_box(name, (size, size, hk), (xy[0], xy[1], zc), role="handle")
