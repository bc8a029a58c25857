"""Speed and endurance of ``ArticulatedGoal-v0``, beside ManiSkill3's ``PushCube-v1`` at the same camera size.

Prints median reset and step times, points per observation, the ratio to PushCube-v1 (pointcloud mode, CPU sim and
render, one camera of the same resolution), and, with ``--endurance N``, the resident-memory growth over N
reset+step cycles in one process. Steps are the oracle's actions, so they attach and drag under physics.

    python eval/bench_env.py --resolutions 320x240,640x480 --episodes 20 --endurance 500
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import psutil
from tqdm import tqdm

import envs  # noqa: F401  (registers ArticulatedGoal-v0)
from envs.categories import ALL_CATEGORIES, TRAIN_CATEGORIES
from envs.cli import count, parse_resolution, positive_int
from policies.oracle import OraclePolicy


def bench_suite(resolution: tuple[int, int], episodes: int, seed: int) -> dict:
    """Median reset/step time over ``episodes`` episodes cycling through every category."""
    resets, steps, full_points = [], [], []
    handles = {}
    for split in ("test_seen", "test_unseen"):
        env = gym.make("ArticulatedGoal-v0", split=split, privileged=True, camera_resolution=resolution)
        env.reset(seed=seed)  # first render compiles shaders; not counted
        handles[split] = env
    for k in tqdm(range(episodes), desc=f"ArticulatedGoal {resolution[0]}x{resolution[1]}"):
        cat = ALL_CATEGORIES[k % len(ALL_CATEGORIES)]
        env = handles["test_seen" if cat in TRAIN_CATEGORIES else "test_unseen"]
        spec = env.unwrapped.benchmark_episodes(cat, 1, base_seed=seed + k)[0]
        t = time.perf_counter()
        obs, info = env.reset(options={"episode": spec})
        resets.append(time.perf_counter() - t)
        full_points.append(len(env.unwrapped.surface_points))
        policy = OraclePolicy(env)
        for _ in range(3):
            action = policy.act(obs)
            t = time.perf_counter()
            obs, _, terminated, truncated, info = env.step(action)
            steps.append(time.perf_counter() - t)
            if terminated or truncated:
                break
    for env in handles.values():
        env.close()
    return {"resolution": f"{resolution[0]}x{resolution[1]}", "reset_median_s": float(np.median(resets)),
            "step_median_s": float(np.median(steps)), "fused_points_median": int(np.median(full_points)),
            "points_per_observation": int(obs["pointcloud"].shape[0]), "episodes": episodes, "steps": len(steps)}


def bench_push_cube(resolution: tuple[int, int], episodes: int, seed: int) -> dict:
    """ManiSkill3's PushCube-v1 in pointcloud mode on the CPU, one camera at ``resolution``."""
    import mani_skill.envs  # noqa: F401  (registers PushCube-v1)

    env = gym.make("PushCube-v1", obs_mode="pointcloud", sim_backend="physx_cpu", render_backend="cpu",
                   sensor_configs=dict(width=resolution[0], height=resolution[1]))
    env.reset(seed=seed)
    resets, steps = [], []
    for k in tqdm(range(episodes), desc=f"PushCube-v1 {resolution[0]}x{resolution[1]}"):
        t = time.perf_counter()
        env.reset(seed=seed + k)
        resets.append(time.perf_counter() - t)
        for _ in range(3):
            t = time.perf_counter()
            env.step(env.action_space.sample())
            steps.append(time.perf_counter() - t)
    env.close()
    return {"reset_median_s": float(np.median(resets)), "step_median_s": float(np.median(steps))}


def bench_endurance(cycles: int, resolution: tuple[int, int], seed: int) -> dict:
    """Resident memory before and after ``cycles`` reset+step cycles in one env."""
    env = gym.make("ArticulatedGoal-v0", split="test_unseen", privileged=True, camera_resolution=resolution)
    policy = OraclePolicy(env)
    proc = psutil.Process(os.getpid())
    obs, _ = env.reset(seed=seed)
    env.step(policy.act(obs))
    rss0 = proc.memory_info().rss
    for k in tqdm(range(cycles), desc="endurance"):
        obs, _ = env.reset(seed=seed + k)
        env.step(policy.act(obs))
    rss1 = proc.memory_info().rss
    env.close()
    return {"cycles": cycles, "rss_start_mb": rss0 / 2**20, "rss_end_mb": rss1 / 2**20,
            "rss_growth_mb": (rss1 - rss0) / 2**20}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--resolutions", default="320x240,640x480",
                        help="comma-separated camera resolutions WxH to time (default: %(default)s)")
    parser.add_argument("--episodes", type=positive_int, default=19, help="episodes per resolution (default: %(default)s)")
    parser.add_argument("--endurance", type=count(low=0), default=0,
                        help="also run this many reset+step cycles and report memory growth (default: off)")
    parser.add_argument("--no-maniskill", action="store_true", help="skip the PushCube-v1 comparison")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="results/bench_env.json", help="where to write the figures as JSON")
    args = parser.parse_args()

    results = {"cpu_count": os.cpu_count(), "suite": [], "push_cube": []}
    resolutions = [parse_resolution(r) for r in args.resolutions.split(",")]
    for res in resolutions:
        row = bench_suite(res, args.episodes, args.seed)
        results["suite"].append(row)
        if not args.no_maniskill:
            ms = bench_push_cube(res, args.episodes, args.seed)
            ms["resolution"] = row["resolution"]
            row["step_ratio_vs_push_cube"] = row["step_median_s"] / ms["step_median_s"]
            row["reset_ratio_vs_push_cube"] = row["reset_median_s"] / ms["reset_median_s"]
            results["push_cube"].append(ms)
    if args.endurance:
        results["endurance"] = bench_endurance(args.endurance, resolutions[0], args.seed)

    print(f"\nArticulatedGoal-v0 on {results['cpu_count']} CPU cores (3 depth cameras, oracle actions)")
    print("| resolution | reset (median s) | step (median s) | fused points | obs points | step / PushCube | "
          "reset / PushCube |")
    print("|---|---|---|---|---|---|---|")
    for row in results["suite"]:
        print(f"| {row['resolution']} | {row['reset_median_s']:.3f} | {row['step_median_s']:.3f} | "
              f"{row['fused_points_median']} | {row['points_per_observation']} | "
              f"{row.get('step_ratio_vs_push_cube', float('nan')):.1f} | "
              f"{row.get('reset_ratio_vs_push_cube', float('nan')):.1f} |")
    for ms in results["push_cube"]:
        print(f"PushCube-v1 {ms['resolution']} (1 camera): reset {ms['reset_median_s']:.3f} s, "
              f"step {ms['step_median_s']:.3f} s")
    if "endurance" in results:
        e = results["endurance"]
        print(f"endurance: {e['cycles']} reset+step cycles, RSS {e['rss_start_mb']:.0f} -> {e['rss_end_mb']:.0f} MB "
              f"(growth {e['rss_growth_mb']:.1f} MB)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
