"""Speed and endurance of ``ArticulatedGoal-v0``, beside ManiSkill3's ``PushCube-v1`` at the same camera size.

Prints, per camera resolution, the median capture (render and fuse the three cameras), reset (with the episode's
instance new to the process, and again with it cached: "warm") and step times and the points per observation; the
ratio to PushCube-v1 (pointcloud mode, CPU sim and render, one camera of the same resolution); with
``--endurance N`` the resident-memory growth over N reset+step cycles in one process. Steps are the oracle's
actions, so they attach and drag under physics.

``--point-source render,mesh`` times both observation sources in one run (the mesh source's step as a share of the
rendered one's); ``--decisions`` the median ``act`` CPU time of every policy of the README's table
(``--decision-policies``: some) on the mesh source's observations (the Transporter policies' goal side cached, and
``keypoint``/``keypoint+`` again with every k-d tree built anew); ``--sb3-steps N`` SB3 PPO's training throughput
(env steps per second, one env in one process, so per core) with each source, at ``--resolution``'s first size,
and where its step's time goes.

``--profile`` prints where a capture's time goes (render, read-back, masking, transform, concatenation, sampling),
for the suite's shader pack and for SAPIEN's default pack on the same scenes. ``--code DIR ...`` measures other
checkouts of the project (e.g. a ``git worktree`` of an older commit) with this same script, each round in fresh
processes interleaved over ``--rounds`` (the decisions and SB3's training too), and prints each one's ratio to the
first.

    articulated-goal-bench-env --resolution 320x240,640x480 --episodes-per-resolution 20 --endurance 500
    articulated-goal-bench-env --profile --no-maniskill
    articulated-goal-bench-env --resolution 640x480 --point-source render,mesh --decisions --sb3-steps 512 \
        --no-maniskill
    git worktree add /tmp/old <commit> && articulated-goal-bench-env --code /tmp/old . --rounds 3 --no-maniskill
"""

from __future__ import annotations

import argparse
import json
import logging
import multiprocessing as mp
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil
from articulated_goal.common.cli import CommandParser, command_parser, count, old_spelling, parse_list, positive_int
from articulated_goal.common.progress import progress
from articulated_goal.eval.speed.checkouts import THIS_CHECKOUT, commit_of, run_in_checkout

logger = logging.getLogger(__name__)

CAPTURES_PER_EPISODE = 3  # timed captures of each episode's start state
UNCACHED = " (goal side uncached)"  # the row suffix of a policy timed with every k-d tree built anew


def _benchmark_envs(resolution: tuple[int, int], seed: int, **kwargs) -> dict:
    """One env per test split, reset once (its first render compiles the shaders: not timed). Imports the project
    here, not at the top: under ``--code`` this runs in a process importing another checkout."""
    import articulated_goal.envs  # noqa: F401  (registers ArticulatedGoal-v0)
    import gymnasium as gym

    handles = {}
    for split in ("test_seen", "test_unseen"):
        handles[split] = gym.make("ArticulatedGoal-v0", split=split, camera_resolution=resolution, **kwargs)
        handles[split].reset(seed=seed)
    return handles


def _episode(handles: dict, k: int, seed: int) -> tuple:
    """(env, its split, the spec) of the ``k``-th timed episode: the categories in turn, each from its split."""
    from articulated_goal.envs.categories import PAPER_CATEGORIES, evaluation_split

    cat = PAPER_CATEGORIES[k % len(PAPER_CATEGORIES)]  # the paper's 19, as every speed figure before
    split = evaluation_split(cat)
    env = handles[split]
    return env, split, env.unwrapped.benchmark_episodes(cat, 1, base_seed=seed + k)[0]


def bench_suite(resolution: tuple[int, int], episodes: int, seed: int, point_source: str = "render") -> dict:
    """Median capture/reset/step time over ``episodes`` episodes cycling through every category; each episode is
    reset twice, first with its instance new to the process (cold: the meshes loaded and sampled), then again
    (warm: what a run that meets an instance again pays)."""
    from articulated_goal.policies.oracle import OraclePolicy

    captures, resets, warm_resets, steps, full_points = [], [], [], [], []
    handles = _benchmark_envs(
        resolution, seed, privileged=True, **({} if point_source == "render" else {"point_source": point_source})
    )
    for k in progress(range(episodes), desc=f"ArticulatedGoal {resolution[0]}x{resolution[1]}", leave=False):
        env, _, spec = _episode(handles, k, seed)
        t = time.perf_counter()
        obs, info = env.reset(options={"episode": spec})
        resets.append(time.perf_counter() - t)
        t = time.perf_counter()
        obs, info = env.reset(options={"episode": spec})  # the instance again: its assets and samples cached
        warm_resets.append(time.perf_counter() - t)
        full_points.append(len(env.unwrapped.surface_points))
        for _ in range(CAPTURES_PER_EPISODE):
            t = time.perf_counter()
            env.unwrapped.capture()
            captures.append(time.perf_counter() - t)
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
    return {
        "resolution": f"{resolution[0]}x{resolution[1]}",
        "point_source": point_source,
        "capture_median_s": float(np.median(captures)),
        "reset_median_s": float(np.median(resets)),
        "warm_reset_median_s": float(np.median(warm_resets)),
        "step_median_s": float(np.median(steps)),
        "fused_points_median": int(np.median(full_points)),
        "points_per_observation": int(obs["pointcloud"].shape[0]),
        "episodes": episodes,
        "steps": len(steps),
    }


def bench_decisions(resolution: tuple[int, int], episodes: int, seed: int, policies: tuple[str, ...]) -> dict:
    """Median CPU seconds of each policy's ``act`` (this process's time, which other processes on a busy machine
    inflate less than the wall clock's) over ``episodes`` episodes (the categories in turn) on the mesh source's
    observations; ``keypoint`` and ``keypoint+`` also with every k-d tree built anew, each episode run both
    ways in turn so that both see the same load. A policy that cannot be built here (a missing extra or checkpoint)
    gets the reason instead."""
    import torch
    from articulated_goal.common.geometry import kd_tree
    from articulated_goal.eval.benchmark.registry import build_policy, policy_entry

    torch.set_num_threads(1)  # as the benchmark's workers
    out: dict[str, float | str] = {}
    for name in progress(policies, desc="decisions", leave=False):
        entry = policy_entry(name)
        try:
            handles = _benchmark_envs(resolution, seed, point_source="mesh", **entry.env_kwargs)
            built = {split: build_policy(entry, env, None, seed) for split, env in handles.items()}
        except (ImportError, FileNotFoundError, ValueError, RuntimeError) as exc:
            out[name] = f"not built: {str(exc).splitlines()[0]}"
            continue
        ways = {name: kd_tree.size, **({name + UNCACHED: 0} if name in ("keypoint", "keypoint+") else {})}
        times: dict[str, list[float]] = {row: [] for row in ways}
        size = kd_tree.size
        try:
            for k in range(episodes):
                env, split, spec = _episode(handles, k, seed)
                for row, tree_cache in ways.items():
                    kd_tree.size = tree_cache
                    obs, info = env.reset(seed=seed + k, options={"episode": spec})  # the same clouds both ways
                    policy = built[split]
                    policy.seed(seed + k)
                    policy.reset(obs, info)
                    done = False
                    while not done:
                        t = time.process_time()
                        action = policy.act(obs)
                        times[row].append(time.process_time() - t)
                        obs, _, terminated, truncated, _ = env.step(action)
                        done = terminated or truncated
        finally:
            kd_tree.size = size
            for env in handles.values():
                env.close()
        out.update({row: float(np.median(t)) for row, t in times.items()})
    return out


def bench_sb3(resolution: tuple[int, int], steps: int, seed: int, point_source: str) -> dict:
    """SB3 PPO's training throughput on one env (the trainer's settings, ``baselines/sb3_agent/train.py``):
    env steps per second over ``steps`` steps after a first rollout (not timed), and where a step's time goes: the
    env (its step, reset and action adapter), the policy in the rollout (the rest of collecting it) and PPO's
    training epochs, whose share alone bounds the rate however fast the env."""
    import torch
    from articulated_goal.baselines.sb3_agent.agent import make_train_env
    from articulated_goal.baselines.sb3_agent.train import PPO_KWARGS, build_model
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(1)
    venv = DummyVecEnv([lambda: make_train_env("pointcloud", resolution=resolution, point_source=point_source)])
    model = build_model("pointcloud", venv, seed)
    model.learn(PPO_KWARGS["n_steps"])  # the shaders compile, the first instances are sampled
    spent = {"env": 0.0, "train": 0.0}

    def timed(part: str, run):
        def timed_run(*args, **kwargs):
            t = time.perf_counter()
            try:
                return run(*args, **kwargs)
            finally:
                spent[part] += time.perf_counter() - t

        return timed_run

    # timed in place, as PPO calls them
    venv.step_wait, model.train = timed("env", venv.step_wait), timed("train", model.train)  # type: ignore[method-assign]
    t = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    elapsed = time.perf_counter() - t
    venv.close()
    return {
        "point_source": point_source,
        "steps": steps,
        "steps_per_s": steps / elapsed,
        "env_s_per_step": spent["env"] / steps,
        "train_s_per_step": spent["train"] / steps,
        "rollout_policy_s_per_step": (elapsed - spent["env"] - spent["train"]) / steps,
    }


def profile_capture(resolution: tuple[int, int], episodes: int, seed: int) -> dict:
    """Seconds per capture in each stage (median over ``episodes`` start states, ``CAPTURES_PER_EPISODE`` each), for
    the suite's shader pack and SAPIEN's default pack; sampling is the env's draw of its N observation points."""
    from articulated_goal.envs.cameras import DepthCameraRig, sample_points

    handles = _benchmark_envs(resolution, seed)
    rigs = {}
    for split, env in handles.items():
        u = env.unwrapped
        rigs[split] = {"suite": u.cameras, "default": DepthCameraRig(u.world.scene, resolution, shader_dir="default")}
        for rig in rigs[split].values():  # compile both packs' shaders before timing
            rig.capture(u.episode.object.link_index_of_entity)
    rows: dict[str, list[dict[str, float]]] = {"suite": [], "default": []}
    rng = np.random.default_rng(seed)
    for k in progress(range(episodes), desc=f"profile {resolution[0]}x{resolution[1]}", leave=False):
        env, split, spec = _episode(handles, k, seed)
        env.reset(options={"episode": spec})
        links = env.unwrapped.episode.object.link_index_of_entity
        for pack, rig in rigs[split].items():
            for _ in range(CAPTURES_PER_EPISODE):
                timings: dict[str, float] = {}
                t = time.perf_counter()
                cloud = rig.capture(links, timings)
                timings["total capture"] = time.perf_counter() - t
                t = time.perf_counter()
                sample_points(cloud, env.unwrapped.num_points, rng)
                timings["sampling (per observation)"] = time.perf_counter() - t
                rows[pack].append(timings)
    for env in handles.values():
        env.close()
    return {pack: {name: float(np.median([r[name] for r in rs])) for name in rs[0]} for pack, rs in rows.items()}


def bench_push_cube(resolution: tuple[int, int], episodes: int, seed: int) -> dict:
    """ManiSkill3's PushCube-v1 in pointcloud mode on the CPU, one camera at ``resolution``."""
    import gymnasium as gym
    from articulated_goal.common.extras import require

    require("mani_skill.envs", "the PushCube-v1 comparison", "or pass --no-maniskill")  # registers PushCube-v1

    env = gym.make(
        "PushCube-v1",
        obs_mode="pointcloud",
        sim_backend="physx_cpu",
        render_backend="cpu",
        sensor_configs=dict(width=resolution[0], height=resolution[1]),
    )
    env.reset(seed=seed)
    resets, steps = [], []
    for k in progress(range(episodes), desc=f"PushCube-v1 {resolution[0]}x{resolution[1]}", leave=False):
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
    import articulated_goal.envs  # noqa: F401
    import gymnasium as gym
    from articulated_goal.policies.oracle import OraclePolicy

    env = gym.make("ArticulatedGoal-v0", split="test_unseen", privileged=True, camera_resolution=resolution)
    policy = OraclePolicy(env)
    proc = psutil.Process(os.getpid())
    obs, _ = env.reset(seed=seed)
    env.step(policy.act(obs))
    rss0 = proc.memory_info().rss
    for k in progress(range(cycles), desc="endurance"):
        obs, _ = env.reset(seed=seed + k)
        env.step(policy.act(obs))
    rss1 = proc.memory_info().rss
    env.close()
    return {
        "cycles": cycles,
        "rss_start_mb": rss0 / 2**20,
        "rss_end_mb": rss1 / 2**20,
        "rss_growth_mb": (rss1 - rss0) / 2**20,
    }


def _print_profile(profiles: dict[str, dict]) -> None:
    for res, packs in profiles.items():
        suite, default = packs["suite"], packs["default"]
        logger.info(f"\nCapture profile at {res} (ms per capture, 3 cameras; median; % of the total)")
        logger.info("| stage | suite's pack | SAPIEN default pack |")
        logger.info("|---|---|---|")
        for name in suite:
            cells = [
                f"{p[name] * 1e3:.2f} ({100 * p[name] / p['total capture']:.0f}%)"
                if name != "total capture"
                else f"**{p[name] * 1e3:.1f}**"
                for p in (suite, default)
            ]
            logger.info(f"| {name} | {cells[0]} | {cells[1]} |")
        logger.info(f"default / suite capture: {default['total capture'] / suite['total capture']:.1f}x")


def _add_capture_arguments(parser: CommandParser) -> None:
    """What the suite's capture is timed on: resolutions, episodes, the endurance run and the stage profile."""
    parser.add_argument(
        "--resolution",
        dest="resolutions",
        default="320x240,640x480",
        help="comma-separated camera resolutions WxH to time (default: %(default)s)",
    )
    old_spelling(parser, "--resolution", "--resolutions")
    parser.add_argument(
        "--episodes-per-resolution",
        dest="episodes",
        metavar="N",
        type=positive_int,
        default=19,
        help="episodes per resolution (default: %(default)s)",
    )
    old_spelling(parser, "--episodes-per-resolution", "--episodes")
    parser.add_argument(
        "--endurance",
        type=count(low=0),
        default=0,
        help="also run this many reset+step cycles and report memory growth (default: off)",
    )
    parser.add_argument("--profile", action="store_true", help="also print the capture's time per stage")


def _add_checkout_arguments(parser: CommandParser) -> None:
    """Which checkouts are compared, and how many interleaved rounds."""
    parser.add_argument(
        "--code",
        nargs="+",
        default=[THIS_CHECKOUT],
        help="checkouts of the project to time, the first is the baseline (default: this one)",
    )
    parser.add_argument(
        "--rounds", type=positive_int, default=1, help="interleaved repetitions per checkout (default: %(default)s)"
    )


def _add_workload_arguments(parser: CommandParser) -> None:
    """The observation sources timed, and the optional decision and SB3 training timings on them."""
    from articulated_goal.eval.benchmark.registry import RESULTS_TABLE_POLICIES  # the project only where it runs

    parser.add_argument(
        "--point-source",
        dest="point_sources",
        type=parse_list,
        default=["render"],
        help="comma-separated observation sources to time, render and/or mesh (default: render)",
    )
    parser.add_argument(
        "--decisions",
        action="store_true",
        help="also time every policy's decision (act) on the mesh source's observations",
    )
    parser.add_argument(
        "--decision-policies",
        type=parse_list,
        default=[*RESULTS_TABLE_POLICIES, "iss-kp"],
        help="the policies --decisions times (default: the README's table)",
    )
    parser.add_argument(
        "--sb3-steps",
        type=count(low=0),
        default=0,
        help="also time this many SB3 PPO training steps with each --point-source (default: off)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = command_parser(__doc__, "articulated-goal-bench-env")
    _add_capture_arguments(parser)
    _add_checkout_arguments(parser)
    _add_workload_arguments(parser)
    parser.add_argument("--no-maniskill", action="store_true", help="skip the PushCube-v1 comparison")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="results/bench_env.json", help="where to write the figures as JSON")
    return parser


def measure(args: argparse.Namespace, resolutions: list[tuple[int, int]]) -> dict[str, Any]:
    """Every figure the command line asks for: the suite's (each checkout, round and source in a fresh process),
    the decisions' and SB3's (likewise), then PushCube-v1's, the capture profile and the endurance run here."""
    ctx = mp.get_context("spawn")
    results: dict[str, Any] = {
        "cpu_count": os.cpu_count(),
        "suite": [],
        "push_cube": [],
        "profile": {},
        "decisions": [],
        "sb3": [],
    }
    runs = [
        (r, res, code, source)
        for r in range(args.rounds)
        for res in resolutions
        for code in args.code
        for source in args.point_sources
    ]
    for r, res, code, source in progress(runs, desc="bench_env", unit="run"):
        extra = () if source == "render" else (source,)  # what older checkouts' bench_suite takes
        row = run_in_checkout(ctx, code, bench_suite, (res, args.episodes, args.seed, *extra))  # a fresh process
        results["suite"].append({**row, "point_source": source, "code": code, "commit": commit_of(code), "round": r})
    # decisions and SB3 training for every checkout too, each in a fresh process, interleaved over the rounds
    for r, code in [(r, code) for r in range(args.rounds) for code in args.code] if args.decisions else ():
        times = run_in_checkout(
            ctx, code, bench_decisions, (resolutions[0], args.episodes, args.seed, tuple(args.decision_policies))
        )
        results["decisions"].append({"code": code, "commit": commit_of(code), "round": r, "times": times})
    for r, code, source in (
        [(r, code, source) for r in range(args.rounds) for code in args.code for source in args.point_sources]
        if args.sb3_steps
        else ()
    ):
        row = run_in_checkout(ctx, code, bench_sb3, (resolutions[0], args.sb3_steps, args.seed, source))
        results["sb3"].append({**row, "code": code, "commit": commit_of(code), "round": r})
    if not args.no_maniskill:
        for res in resolutions:
            results["push_cube"].append(
                {**bench_push_cube(res, args.episodes, args.seed), "resolution": f"{res[0]}x{res[1]}"}
            )
    if args.profile:
        for res in resolutions:
            results["profile"][f"{res[0]}x{res[1]}"] = profile_capture(res, args.episodes, args.seed)
    if args.endurance:
        results["endurance"] = bench_endurance(args.endurance, resolutions[0], args.seed)
    return results


def _print_suite_table(results: dict[str, Any], args: argparse.Namespace, resolutions: list[tuple[int, int]]) -> None:
    """The suite's medians per checkout, resolution and source, and their ratios to the first's and PushCube-v1's."""
    push = {ms["resolution"]: ms for ms in results["push_cube"]}
    logger.info(
        f"\nArticulatedGoal-v0 on {results['cpu_count']} CPU cores (3 depth cameras, oracle actions), "
        f"medians over {args.rounds} round(s), load {os.getloadavg()[0]:.1f}"
    )
    logger.info(
        "| code | resolution | source | capture (s) | reset (s) | warm reset (s) | step (s) | "
        "steps/s per core | fused points | obs points | capture / first code | step / first code | "
        "step / PushCube |"
    )
    logger.info("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    first = (args.code[0], args.point_sources[0])  # the baseline: the first checkout with the first source
    for code, source in [(c, src) for c in args.code for src in args.point_sources]:
        for res in resolutions:
            name = f"{res[0]}x{res[1]}"
            rows = [
                row
                for row in results["suite"]
                if (row["code"], row["resolution"], row["point_source"]) == (code, name, source)
            ]
            base = [
                row
                for row in results["suite"]
                if (row["code"], row["resolution"], row["point_source"]) == (first[0], name, first[1])
            ]
            med = {
                key: float(np.median([row[key] for row in rows]))
                for key in ("capture_median_s", "reset_median_s", "warm_reset_median_s", "step_median_s")
            }
            base_med = {key: float(np.median([row[key] for row in base])) for key in med}
            ms = push.get(name)
            logger.info(
                f"| {rows[0]['commit']} | {name} | {source} | {med['capture_median_s']:.4f} | "
                f"{med['reset_median_s']:.3f} | {med['warm_reset_median_s']:.3f} | "
                f"{med['step_median_s']:.4f} | "
                f"{1 / med['step_median_s']:.0f} | "
                f"{rows[0]['fused_points_median']} | "
                f"{rows[0]['points_per_observation']} | "
                f"{med['capture_median_s'] / base_med['capture_median_s']:.3f} | "
                f"{med['step_median_s'] / base_med['step_median_s']:.3f} | "
                f"{med['step_median_s'] / ms['step_median_s'] if ms else float('nan'):.1f} |"
            )


def _print_other_figures(results: dict[str, Any]) -> None:
    """PushCube-v1's, the decisions', SB3's, the profile's and the endurance run's figures, those that were run."""
    for ms in results["push_cube"]:
        logger.info(
            f"PushCube-v1 {ms['resolution']} (1 camera): reset {ms['reset_median_s']:.3f} s, "
            f"step {ms['step_median_s']:.3f} s"
        )
    for row in results["decisions"]:
        for name, t in row["times"].items():
            logger.info(
                f"decision {name} ({row['commit']}, round {row['round']}): "
                + (f"{t * 1e3:.1f} ms CPU" if isinstance(t, float) else t)
            )
    for row in results["sb3"]:
        logger.info(
            f"SB3 PPO training ({row['commit']}, round {row['round']}), {row['point_source']}: "
            f"{row['steps_per_s']:.0f} env steps/s on one core "
            f"({row['steps']} steps): per step env {row['env_s_per_step'] * 1e3:.1f} ms, policy in the "
            f"rollout {row['rollout_policy_s_per_step'] * 1e3:.1f} ms, training epochs "
            f"{row['train_s_per_step'] * 1e3:.1f} ms (they alone allow {1 / row['train_s_per_step']:.0f} "
            f"steps/s)"
        )
    _print_profile(results["profile"])
    if "endurance" in results:
        e = results["endurance"]
        logger.info(
            f"endurance: {e['cycles']} reset+step cycles, RSS {e['rss_start_mb']:.0f} -> "
            f"{e['rss_end_mb']:.0f} MB (growth {e['rss_growth_mb']:.1f} MB)"
        )


def main(argv: list[str] | None = None) -> None:
    from articulated_goal.common.cli import parse_resolution
    from articulated_goal.envs.point_source import POINT_SOURCES

    parser = build_parser()
    args = parser.parse_args(argv)
    resolutions = [parse_resolution(r) for r in args.resolutions.split(",")]
    unknown = [s for s in args.point_sources if s not in POINT_SOURCES]
    if unknown:
        parser.error(f"--point-source: unknown source {unknown[0]!r}; valid: {', '.join(POINT_SOURCES)}")
    results = measure(args, resolutions)
    _print_suite_table(results, args, resolutions)
    _print_other_figures(results)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=1))
    logger.info(f"wrote {args.out}")


if __name__ == "__main__":
    main()
