"""Faucet (scaled up): a column standing on a deck plate with a spout reaching toward the front (-y), in three
styles after PartNet-Mobility's Faucets:

- single-lever mixer: a hub on top of the column turning about the column's vertical axis (range +-0.8-1.0 rad)
  with a lever pointing forward; in some, the lever is a child link of the hub that also lifts, revolute about -x
  through the hub (0..0.35-0.6 rad);
- two handles: a left and a right handle on risers of the deck, each turning about its own vertical axis (the left
  about -z, the right about +z, so both open outward), 0..1.5-3 rad, shaped as a cross of spokes, a single blade
  or a ridged knob;
- side lever: a tall column with a lever on its +x side, revolute about x through its hub (0..0.8-1.2 rad, tilting
  forward).
In any style the spout may swivel about the column's axis (revolute about z, +-0.8-1.2 rad).
"""

from __future__ import annotations

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec


def build(rng: np.random.Generator) -> ArticulationSpec:
    spec = ArticulationSpec("Faucet")
    style = rng.choice(["mixer", "two_handle", "side_lever"])
    w, d, td = rng.uniform(0.4, 0.6), rng.uniform(0.22, 0.32), rng.uniform(0.03, 0.05)
    rc, yc = rng.uniform(0.035, 0.05), d * rng.uniform(0.15, 0.25)  # column radius, column axis y
    ls = rng.uniform(0.16, 0.26)  # spout reach in front of the column axis
    spec.add_box("base", (w, d, td), (0, 0, td / 2))
    spec.add_cylinder("base", rc + 0.015, 0.015, (0, yc, td + 0.0075), sections=24)  # escutcheon
    links = 0

    def new_link(
        origin: tuple[float, float, float],
        axis: tuple[float, float, float],
        limits: tuple[float, float],
        semantic: str,
        parent: str = "base",
    ) -> str:
        nonlocal links
        links += 1
        return spec.add_link(
            f"link_{links - 1}", parent, "revolute", origin, axis=axis, limits=limits, semantic=semantic
        )

    if style == "two_handle":
        s, zr = rng.uniform(0.13, 0.19), td + rng.uniform(0.03, 0.05)  # handle offset and riser top
        hk = rng.uniform(0.03, 0.045)  # handle hub height
        hc = zr + hk + rng.uniform(0.14, 0.2)  # the swivelling spout's tip clears the handles
        zs = hc - 0.03
    else:
        hc = td + (rng.uniform(0.18, 0.28) if style == "mixer" else rng.uniform(0.3, 0.42))
        zs = hc * rng.uniform(0.6, 0.75) if style == "mixer" else hc - 0.03
    spec.add_cylinder("base", rc, hc - td, (0, yc, (td + hc) / 2), sections=24)

    # Spout: a collar around the column, an arm forward and a tip pointing down.
    spout = "base"
    if rng.random() < (0.4 if style == "mixer" else 0.6):
        swing = rng.uniform(0.8, 1.2)
        spout = new_link((0, yc, zs), (0, 0, 1), (-swing, swing), "spout")
    arm, tip_r, tip_l = rng.uniform(0.03, 0.045), rng.uniform(0.018, 0.025), rng.uniform(0.04, 0.08)
    spec.add_cylinder(spout, rc + 0.008, 0.06, (0, yc, zs), sections=24)
    spec.add_box(spout, (arm, ls, arm), (0, yc - ls / 2, zs))
    spec.add_cylinder(spout, tip_r, tip_l, (0, yc - ls, zs - tip_l / 2), sections=16)

    if style == "mixer":
        hh, ll = rng.uniform(0.035, 0.05), rng.uniform(0.14, 0.2)
        yaw = rng.uniform(0.8, 1.0)
        hub = new_link((0, yc, hc), (0, 0, 1), (-yaw, yaw), "knob")
        spec.add_cylinder(hub, rc * rng.uniform(1.0, 1.15), hh, (0, yc, hc + hh / 2), role="handle", sections=24)
        lever = hub
        if rng.random() < 0.5:
            lever = new_link((0, yc, hc + hh / 2), (-1, 0, 0), (0.0, rng.uniform(0.35, 0.6)), "lever", parent=hub)
        spec.add_box(lever, (rng.uniform(0.025, 0.04), ll, 0.022), (0, yc - ll / 2, hc + hh), role="handle")
    elif style == "two_handle":
        kind = rng.choice(["cross", "blade", "knob"])
        upper = rng.uniform(1.4, 1.6) if kind == "blade" else rng.uniform(1.5, 3.0)
        spokes, rot, rk = rng.uniform(0.05, 0.07), rng.choice([0.0, np.pi / 4]), rng.uniform(0.04, 0.05)
        for sx in (-1, 1):
            x = sx * s
            spec.add_cylinder("base", 0.03, zr - td, (x, yc, (td + zr) / 2), sections=20)  # riser
            name = new_link((x, yc, zr), (0, 0, sx), (0.0, upper), "knob")
            if kind == "knob":
                spec.add_cylinder(name, rk, hk, (x, yc, zr + hk / 2), role="handle", sections=12)
                spec.add_box(name, (0.012, 2 * rk - 0.01, 0.01), (x, yc, zr + hk + 0.005))  # ridge across the top
            else:
                spec.add_cylinder(name, 0.025, hk, (x, yc, zr + hk / 2), role="handle", sections=16)
                if kind == "cross":
                    for r in (rot, rot + np.pi / 2):
                        spec.add_box(
                            name, (2 * spokes, 0.018, 0.018), (x, yc, zr + hk * 0.7), role="handle", rotation_z=r
                        )
                else:
                    spec.add_box(
                        name, (0.03, spokes + 0.04, 0.018), (x, yc - (spokes + 0.04) / 2, zr + hk * 0.7), role="handle"
                    )
    else:
        zl, hub_l, al = td + (hc - td) * rng.uniform(0.35, 0.55), rng.uniform(0.03, 0.04), rng.uniform(0.08, 0.13)
        xl = rc + hub_l / 2
        lever = new_link((xl, yc, zl), (1, 0, 0), (0.0, rng.uniform(0.8, 1.2)), "lever")
        spec.add_cylinder(lever, 0.026, hub_l + 0.01, (xl, yc, zl), axis="x", role="handle", sections=16)
        spec.add_box(lever, (0.024, 0.024, al), (xl, yc, zl + al / 2), role="handle")
    return spec
