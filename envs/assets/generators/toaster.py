"""Toaster (scaled up): a box body with 1-2 bread slots recessed in its top, either wide (slots along x, the long
side facing front) or deep (slots along y, the short end facing front), with the controls of PartNet-Mobility's
Toasters:

- a slide lever: a grip on a stem in a vertical slot, prismatic down (axis -z) 5-10 cm; on the front face, or on
  the +-x end face of a wide toaster;
- a browning knob on the front face with a pointer fin, revolute about -y (its own axis) 0..3-4.5 rad;
- 0-2 push buttons (cancel, bagel) beside the knob, prismatic into the body (axis +y) 1.8-2.5 cm.
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    spec = ArticulationSpec("Toaster")
    wide = rng.random() < 0.6
    w, d = (
        (rng.uniform(0.45, 0.6), rng.uniform(0.24, 0.32))
        if wide
        else (rng.uniform(0.27, 0.34), rng.uniform(0.42, 0.55))
    )
    h, sd = rng.uniform(0.28, 0.38), rng.uniform(0.025, 0.035)  # height and slot depth
    _body(spec, rng, w, d, h, sd, wide)
    front = -d / 2
    sgn = float(rng.choice([-1.0, 1.0]))  # the controls' side of the front face
    x_l = sgn * (w / 2 - rng.uniform(0.07, 0.09))
    x_k = x_l - sgn * rng.uniform(0.095, 0.11)

    # Slide lever: its q = 0 is the top of the slot; pushing it down is along -z.
    travel, gh = rng.uniform(0.05, 0.1), rng.uniform(0.025, 0.035)
    gw, go = rng.uniform(0.04, 0.06), rng.uniform(0.03, 0.045)
    z_top = h - sd - rng.uniform(0.025, 0.04)
    slot_len = travel + gh
    if wide and rng.random() < 0.35:  # on the end face, sticking out along +-x
        xf = sgn * w / 2
        y_l = rng.uniform(-0.3, 0.1) * d
        x_k = sgn * (w / 2 - rng.uniform(0.08, 0.1))
        spec.add_box(
            "base", (0.004, 0.014, slot_len), (xf + sgn * 0.002, y_l, z_top - slot_len / 2 + gh / 2), role="handle"
        )
        origin = (xf, y_l, z_top)
        stem, grip = (
            ((0.03, 0.012, 0.012), (xf + sgn * 0.013, y_l, z_top)),
            ((go, gw, gh), (xf + sgn * (0.02 + go / 2), y_l, z_top)),
        )
    else:
        spec.add_box(
            "base", (0.014, 0.004, slot_len), (x_l, front - 0.002, z_top - slot_len / 2 + gh / 2), role="handle"
        )
        origin = (x_l, front, z_top)
        stem, grip = (
            ((0.012, 0.03, 0.012), (x_l, front - 0.013, z_top)),
            ((gw, go, gh), (x_l, front - 0.02 - go / 2, z_top)),
        )
    spec.add_link("link_0", "base", "prismatic", origin, axis=(0, 0, -1), limits=(0.0, travel), semantic="slider")
    spec.add_box("link_0", *stem, role="handle")
    spec.add_box("link_0", *grip, role="handle")

    # Browning knob with a pointer fin on its face, beside the lever's slot.
    rk, kt = rng.uniform(0.03, 0.042), rng.uniform(0.025, 0.035)
    z_k = h * rng.uniform(0.42, 0.55)
    spec.add_cylinder("base", rk + 0.012, 0.003, (x_k, front - 0.0015, z_k), axis="y", sections=24)  # dial plate
    spec.add_link(
        "link_1",
        "base",
        "revolute",
        (x_k, front, z_k),
        axis=(0, -1, 0),
        limits=(0.0, rng.uniform(3.0, 4.5)),
        semantic="knob",
    )
    spec.add_cylinder("link_1", rk, kt, (x_k, front - kt / 2, z_k), axis="y", role="handle", sections=24)
    # A pointer fin from the hub to the rim standing 2 cm proud of the face, so the turn shows in a point cloud.
    spec.add_box("link_1", (0.012, 0.02, rk * 0.95), (x_k, front - kt - 0.01, z_k + rk * 0.475))

    # Push buttons in a row under the knob, pushed into the body along +y.
    nb = int(rng.choice([0, 1, 2], p=[0.3, 0.4, 0.3]))
    bw, bh, bt = rng.uniform(0.03, 0.04), rng.uniform(0.025, 0.03), rng.uniform(0.018, 0.025)
    z_b = z_k - rk - 0.012 - bh / 2 - 0.02
    for i in range(nb):
        x = x_k + (i - (nb - 1) / 2) * (bw + 0.012)
        name = spec.add_link(
            f"link_{2 + i}",
            "base",
            "prismatic",
            (x, front - bt - 0.008, z_b),
            axis=(0, 1, 0),
            limits=(0.0, bt),
            semantic="button",
        )
        spec.add_box(name, (bw, bt + 0.01, bh), (x, front - (bt + 0.008) / 2 + 0.001, z_b), role="handle")
    return spec


def _body(
    spec: ArticulationSpec, rng: np.random.Generator, w: float, d: float, h: float, sd: float, wide: bool
) -> None:
    """The body below the slots, and the top layer around 1-2 slots running along the longer side."""
    spec.add_box("base", (w, d, h - sd), (0, 0, (h - sd) / 2))
    along, across = (w, d) if wide else (d, w)
    n = 2 if rng.random() < 0.5 else 1
    sl, sw = along * rng.uniform(0.65, 0.78), rng.uniform(0.035, 0.05)
    pitch = min(across * 0.4, sw + rng.uniform(0.04, 0.07))
    centres = [(i - (n - 1) / 2) * pitch for i in range(n)]
    edges = [-across / 2] + [e for c in centres for e in (c - sw / 2, c + sw / 2)] + [across / 2]

    def put(a_len: float, c_len: float, a_c: float, c_c: float) -> None:
        size, centre = (
            ((a_len, c_len, sd), (a_c, c_c, h - sd / 2)) if wide else ((c_len, a_len, sd), (c_c, a_c, h - sd / 2))
        )
        spec.add_box("base", size, centre)

    for s in (-1, 1):  # end caps beyond the slots' ends
        put((along - sl) / 2, across, s * (along + sl) / 4, 0.0)
    for lo, hi in zip(edges[::2], edges[1::2]):  # strips between and beside the slots
        put(sl, hi - lo, 0.0, (lo + hi) / 2)
