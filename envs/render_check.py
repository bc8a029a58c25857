"""Check that SAPIEN can render here: ``articulated-goal-render-check`` exits 0 if a camera frame renders.

SAPIEN 3 needs a Vulkan device. Without a GPU that is Mesa's lavapipe, which works from Mesa 24.3 on (older ones
fail with ``ErrorFeatureNotPresent``). A failure is one line naming the cause and the fix for this machine
(``envs/vulkan_driver.py``); ``make setup`` runs this check and, when it fails, the driver installer
``articulated-goal-install-vulkan-driver``.
"""

from __future__ import annotations

import logging
import sys

from articulated_goal.common.cli import command_parser
from articulated_goal.envs.vulkan_driver import RenderDeviceError, is_render_failure, render_failure

logger = logging.getLogger(__name__)


def check() -> str:
    """Render one small frame; return a one-line description of the device, ``RenderDeviceError`` (naming the cause
    and the fix) when SAPIEN finds no usable Vulkan device."""
    import numpy as np
    import sapien
    from articulated_goal.envs.scene import hold_render_engine

    hold_render_engine()  # the device first, as the env finds it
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
    except RenderDeviceError as exc:
        logger.error(f"render check FAILED: {exc}")
        return 1
    except Exception as exc:  # the device was found, but the frame did not render
        message = render_failure(exc) if is_render_failure(exc) else f"{type(exc).__name__}: {exc}"
        logger.error(f"render check FAILED: {message}")
        return 1
    logger.info(f"render check ok: {device}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
