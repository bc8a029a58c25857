"""Where the env's observation clouds come from, and the ``--point-source`` option of the tools that run it (kept
apart from ``envs/task.py`` so that a tool's ``--help`` imports no SAPIEN)."""

from __future__ import annotations

import argparse

POINT_SOURCES = ("render", "mesh")  # the cameras' depth images, or the meshes' samples (envs/mesh_points.py)


def add_point_source_argument(p: argparse.ArgumentParser) -> None:
    """``--point-source``: the env's ``point_source`` (``render``, the default, or ``mesh``; docs/design.md §3.14)."""
    p.add_argument(
        "--point-source",
        choices=POINT_SOURCES,
        default="render",
        help="where observation clouds come from: render (the three depth cameras) or mesh (the visual "
        "meshes' samples the cameras see, several times cheaper; envs/mesh_points.py) (default: "
        "%(default)s)",
    )
