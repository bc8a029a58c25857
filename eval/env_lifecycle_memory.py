"""Resident memory over make/reset/step/close cycles of ``ArticulatedGoal-v0`` (issue 14, case 11).

Each cycle builds an env, resets it to the same episode (so asset caches fill once), takes one step and closes it;
a closed env must leave nothing behind, so after the first few cycles (shader compilation, allocator warm-up) RSS
should stay flat. Prints RSS per cycle and the mean growth per cycle after ``--warmup`` cycles. A measurement, not a
test: RSS depends on the allocator and the machine.

    python eval/env_lifecycle_memory.py --cycles 30
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script from a checkout


def measure(cycles: int, resolution: tuple[int, int]) -> list[float]:
    """RSS (MiB) after each of ``cycles`` make/reset/step/close cycles."""
    import gymnasium as gym
    import psutil

    import envs  # noqa: F401  (registers ArticulatedGoal-v0)

    proc = psutil.Process(os.getpid())
    action = np.array([0.0, 0.0, 0.5, 0.0, 0.1, 0.0], dtype=np.float32)
    rss = []
    for k in range(cycles):
        env = gym.make("ArticulatedGoal-v0", split="test_unseen", categories=["Door"], camera_resolution=resolution)
        env.reset(seed=0)
        env.step(action)
        env.close()
        del env
        rss.append(proc.memory_info().rss / 2**20)
        print(f"cycle {k + 1:3d}: RSS {rss[-1]:8.1f} MiB", flush=True)
    return rss


def main(argv: list[str] | None = None) -> None:
    from envs.cli import parse_resolution

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cycles", type=int, default=30, help="make/reset/step/close cycles (default: %(default)s)")
    p.add_argument("--warmup", type=int, default=5, help="cycles left out of the growth figure (default: %(default)s)")
    p.add_argument("--camera-resolution", type=parse_resolution, default=(640, 480),
                   help="camera WxH (default: 640x480, the env's)")
    args = p.parse_args(argv)
    if args.cycles <= args.warmup + 1:
        p.error(f"--cycles must exceed --warmup + 1 ({args.warmup + 1}), got {args.cycles}")
    rss = measure(args.cycles, args.camera_resolution)
    after = rss[args.warmup:]
    per_cycle = (after[-1] - after[0]) / (len(after) - 1)
    print(f"{args.cycles} cycles: RSS {rss[0]:.1f} -> {rss[-1]:.1f} MiB; after {args.warmup} warm-up cycles "
          f"{per_cycle:+.2f} MiB per cycle")


if __name__ == "__main__":
    main()
