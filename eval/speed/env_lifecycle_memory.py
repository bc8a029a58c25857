"""Resident memory over build/use/close cycles of ``ArticulatedGoal-v0`` or of bare SAPIEN scenes (docs/robustness.md).

Each cycle builds the subject, uses it and lets it go: ``env`` makes an env, resets it to the same episode (so asset
caches fill once), takes one step and closes it (``--no-reset``: make and close only, nothing rendered;
``--point-source mesh``: observations from the mesh samples, ``envs/mesh_points.py``); ``scene`` is a
bare ``sapien.Scene`` stepped once; ``camera`` a bare scene with one 320x240 camera that takes a picture. Before each
RSS read the garbage collector runs and glibc's ``malloc_trim(0)`` hands free heap pages back, so what grows is held
memory, not allocator slack. Prints RSS per cycle and the growth per cycle after ``--warmup`` cycles (a least-squares
slope); with ``--tracemalloc`` also the Python-side growth. A measurement, not a test: RSS depends on the allocator,
the Vulkan driver and the machine.

Measured on 2 CPU cores with Mesa lavapipe (docs/robustness.md has the table): while the process holds
SAPIEN's render engine, as every scene of ``envs/scene.py`` makes it do, the env, a bare scene and a camera scene stay
flat (0.000 to 0.006 MiB per cycle). With ``--release-render-engine`` (what every cycle did before) each env or camera
scene creates the engine again and compiles the camera shaders, 7.5 to 8.3 s of CPU, and RSS grows by 0.3 (camera)
to 2.7 (env) MiB per cycle inside SAPIEN/Mesa; an env that renders nothing grows by 0.02 MiB per cycle.

    articulated-goal-env-lifecycle-memory --cycles 45 --warmup 5 --resolution 320x240
    articulated-goal-env-lifecycle-memory --cycles 45 --warmup 5 --point-source mesh
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import logging
import os
import tracemalloc
from collections.abc import Callable

import numpy as np
from articulated_goal.common.cli import add_camera_resolution_argument, command_parser

logger = logging.getLogger(__name__)

SUBJECTS = ("env", "scene", "camera")


def held_rss(process) -> float:
    """RSS in MiB after a garbage collection and, on glibc, ``malloc_trim(0)``."""
    gc.collect()
    with contextlib.suppress(OSError, AttributeError):  # not glibc: RSS then includes free heap pages
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    return process.memory_info().rss / 2**20


def cycle_function(
    subject: str, resolution: tuple[int, int], reset: bool, point_source: str = "render"
) -> Callable[[], None]:
    """One build/use/close cycle of ``subject`` (an env's observations from ``point_source``)."""
    import sapien

    if subject == "scene":

        def scene_cycle() -> None:
            sapien.Scene().step()

        return scene_cycle
    if subject == "camera":

        def camera_cycle() -> None:
            scene = sapien.Scene()
            camera = scene.add_camera("probe", *resolution, 1.0, 0.01, 10.0)
            scene.update_render()
            camera.take_picture()
            camera.get_picture("Position")

        return camera_cycle

    import articulated_goal.envs  # noqa: F401  (registers ArticulatedGoal-v0)
    import gymnasium as gym

    action = np.array([0.0, 0.0, 0.5, 0.0, 0.1, 0.0], dtype=np.float32)

    def cycle() -> None:
        env = gym.make(
            "ArticulatedGoal-v0",
            split="test_unseen",
            categories=["Door"],
            camera_resolution=resolution,
            point_source=point_source,
        )
        if reset:
            env.reset(seed=0)
            env.step(action)
        env.close()

    return cycle


def measure(cycle: Callable[[], None], cycles: int, warmup: int, release_engine: bool, trace: bool) -> list[float]:
    """Held RSS (MiB) after each of ``cycles`` cycles; with ``trace``, prints the Python-side growth after
    ``warmup`` cycles."""
    import psutil
    from articulated_goal.envs.scene import hold_render_engine, release_render_engine

    process = psutil.Process(os.getpid())
    if not release_engine:
        hold_render_engine()  # what every scene of the env does; the bare subjects get it here
    if trace:
        tracemalloc.start()
    rss: list[float] = []
    start = tracemalloc.take_snapshot() if trace and not warmup else None  # --warmup 0: from the first cycle on
    for k in range(cycles):
        cycle()
        if release_engine:
            release_render_engine()
        rss.append(held_rss(process))
        logger.info(f"cycle {k + 1:3d}: RSS {rss[-1]:8.2f} MiB")
        if trace and k + 1 == warmup:
            start = tracemalloc.take_snapshot()
    if trace:
        assert start is not None  # taken before the cycles or after the warm-up (main: cycles > warmup + 1)
        diff = tracemalloc.take_snapshot().compare_to(start, "lineno")
        logger.info(f"Python-side growth after warm-up: {sum(d.size_diff for d in diff) / 1024:+.1f} KiB; largest:")
        for d in diff[:5]:
            logger.info(f"  {d}")
    return rss


def main(argv: list[str] | None = None) -> None:
    from articulated_goal.common.cli import count, positive_int
    from articulated_goal.envs.cameras import DEFAULT_CAMERA_RESOLUTION
    from articulated_goal.envs.point_source import add_point_source_argument

    p = command_parser(__doc__, "articulated-goal-env-lifecycle-memory")
    p.add_argument("--subject", choices=SUBJECTS, default="env", help="what each cycle builds (default: %(default)s)")
    p.add_argument("--cycles", type=positive_int, default=45, help="build/use/close cycles (default: %(default)s)")
    p.add_argument(
        "--warmup", type=count(low=0), default=5, help="cycles left out of the growth figure (default: %(default)s)"
    )
    add_camera_resolution_argument(p, "camera WxH (default: 640x480, the env's)", default=DEFAULT_CAMERA_RESOLUTION)
    p.add_argument("--no-reset", action="store_true", help="env: make and close only (nothing is rendered)")
    add_point_source_argument(p)
    p.add_argument(
        "--release-render-engine",
        action="store_true",
        help="do not hold SAPIEN's render engine across cycles (release_render_engine after each)",
    )
    p.add_argument("--tracemalloc", action="store_true", help="also report the Python-side growth (slower)")
    args = p.parse_args(argv)
    if args.cycles <= args.warmup + 1:
        p.error(f"--cycles must exceed --warmup + 1 ({args.warmup + 1}), got {args.cycles}")
    if args.no_reset and args.subject != "env":
        p.error("--no-reset applies to --subject env only")
    if args.point_source != "render" and args.subject != "env":
        p.error("--point-source applies to --subject env only")
    cycle = cycle_function(
        args.subject, args.camera_resolution, reset=not args.no_reset, point_source=args.point_source
    )
    rss = measure(cycle, args.cycles, args.warmup, args.release_render_engine, args.tracemalloc)
    after = rss[args.warmup :]
    per_cycle = np.polyfit(np.arange(len(after)), after, 1)[0]
    subject = f"env ({args.point_source} source)" if args.subject == "env" else args.subject
    logger.info(
        f"{subject}: {args.cycles} cycles: RSS {rss[0]:.1f} -> {rss[-1]:.1f} MiB; after {args.warmup} "
        f"warm-up cycles {per_cycle:+.3f} MiB per cycle"
    )


if __name__ == "__main__":
    main()
