"""Check that SAPIEN can render here: ``articulated-goal-render-check`` exits 0 if a camera frame renders.

SAPIEN 3 needs a Vulkan device. Without a GPU that is Mesa's lavapipe, which works from Mesa 24.3 on (older ones
fail with ``ErrorFeatureNotPresent``). ``make setup`` runs this check and installs the driver when it fails.
"""
from __future__ import annotations

import logging
import sys

from articulated_goal.envs.cli import command_parser

logger = logging.getLogger(__name__)


def check() -> str:
    """Render one small frame; return a one-line description of the device, raise on failure."""
    import numpy as np
    import sapien

    scene = sapien.Scene()
    builder = scene.create_actor_builder()
    builder.add_box_visual(half_size=[0.1, 0.1, 0.1])
    builder.build_static()
    cam = scene.add_camera("check", 32, 32, 1.0, 0.01, 10.0)
    cam.entity.set_pose(sapien.Pose([-1.0, 0.0, 0.0]))
    scene.update_render()
    cam.take_picture()
    depth = cam.get_picture("Position")[..., 3]
    if not np.any(depth < 1.0):
        raise RuntimeError("the test frame rendered but shows nothing")
    return sapien.render.get_device_summary().strip().splitlines()[0]


def main(argv: list[str] | None = None) -> int:
    command_parser(__doc__, "articulated-goal-render-check").parse_args(argv)
    try:
        device = check()
    except Exception as exc:  # any failure means: no usable Vulkan device
        logger.error(f"render check FAILED: {type(exc).__name__}: {exc}")
        return 1
    logger.info(f"render check ok: {device}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
