"""Steps per second of ``ArticulatedGoal-v1`` (the ManiSkill3 form) at several ``num_envs``, and its agreement with
``ArticulatedGoal-v0`` on the same episodes.

v0 runs the oracle on the episodes that seeds 0..E-1 draw from ``--split`` and records its actions; each count of
``--num-envs`` then replays them on v1: 1 is one ManiSkill env; N > 1 is ManiSkill's way to run CPU-backend envs
at once, N processes behind ``gymnasium.vector.AsyncVectorEnv`` over ``CPUGymWrapper``
(``envs.maniskill_env.make_cpu_vector_env``), stepped in lockstep, N episodes a round. An episode agrees when v1 ends
it at v0's step with v0's success and normalized distance, exactly, in every round. Steps/s counts the episodes'
steps over the wall time of their resets and steps, the median of ``--rounds`` replays (the env's or workers'
start-up is reported apart); v0 replaying the same actions is the baseline row.

v1 has no GPU-batched form (docs/design.md §3.10): the script names the GPU it finds, or says there is none, and
runs ManiSkill's CPU backend either way.

    articulated-goal-bench-maniskill                                # num_envs=1, 20 episodes
    articulated-goal-bench-maniskill --num-envs 1 2 4 --episodes 16 --resolution 320x240

Each count's record lands in ``--out``'s ``results.jsonl`` (a rerun skips the counts it holds) and the table in
``summary.md``.
"""

from __future__ import annotations

import argparse
import logging
import time

import articulated_goal.envs  # noqa: F401  (registers ArticulatedGoal-v0)
import gymnasium as gym
import numpy as np
from articulated_goal.common.cli import command_parser, parse_resolution, positive_int
from articulated_goal.common.jobs import JsonlLog, RecordSchema, config_digest, prepare_folder, write_atomic
from articulated_goal.common.progress import progress
from articulated_goal.policies.oracle import OraclePolicy

logger = logging.getLogger(__name__)

KEYS = ("split", "episodes", "rounds", "camera_resolution", "num_points")  # what a results folder is pinned to
# The record of one form and env count in results.jsonl, as summary_table reads it.
RESULT_RECORD = RecordSchema(
    "timing record",
    required={
        "form": str,
        "num_envs": int,
        "episodes": int,
        "steps": int,
        "startup_s": (float, None),
        "walls_s": list,
        "wall_s": float,
        "agree": (int, None),
    },
)


def device_line() -> str:
    """What this machine offers the simulation."""
    import torch

    if not torch.cuda.is_available():
        return "no CUDA GPU on this machine: ManiSkill's CPU backend"
    return (
        f"CUDA GPU {torch.cuda.get_device_name(0)} found, not used for simulation: ArticulatedGoal-v1 has no "
        f"GPU-batched form (docs/design.md §3.10), so it runs ManiSkill's CPU backend"
    )


def v0_reference(env_kwargs: dict, episodes: int) -> list[dict]:
    """The oracle on v0, seeds 0..episodes-1: per episode its actions, steps, success and normalized distance."""
    env = gym.make("ArticulatedGoal-v0", **env_kwargs)
    policy = OraclePolicy(env)
    out = []
    for seed in progress(range(episodes), desc="v0 oracle", unit="episode"):
        obs, info = env.reset(seed=seed)
        policy.reset(obs, info)
        actions, done = [], False
        while not done:
            actions.append(policy.act(obs))
            obs, _, terminated, truncated, info = env.step(actions[-1])
            done = terminated or truncated
        out.append(
            {
                "seed": seed,
                "actions": np.stack(actions),
                "success": bool(info["success"]),
                "normalized_distance": float(info["normalized_distance"]),
            }
        )
    env.close()
    return out


def replay_v0(env_kwargs: dict, reference: list[dict], rounds: int) -> dict:
    """v0 replaying the recorded actions: the baseline's steps/s (wall time of each round)."""
    env = gym.make("ArticulatedGoal-v0", **env_kwargs)
    walls = []
    for _ in range(rounds):
        start = time.perf_counter()
        for ep in reference:
            env.reset(seed=ep["seed"])
            for a in ep["actions"]:
                env.step(a)
        walls.append(time.perf_counter() - start)
    env.close()
    return {"walls_s": walls}


def replay_single(env_kwargs: dict, reference: list[dict], rounds: int) -> dict:
    """num_envs=1: one v1 env replaying each episode, ``rounds`` times; per round its wall time and per episode
    (steps, success, normalized distance)."""
    import articulated_goal.envs.maniskill_env  # noqa: F401  (registers ArticulatedGoal-v1)

    start = time.perf_counter()
    env = gym.make("ArticulatedGoal-v1", **env_kwargs)
    startup = time.perf_counter() - start
    runs = [_replay_single_round(env, reference) for _ in progress(range(rounds), desc="v1 num_envs=1", unit="round")]
    env.close()
    return {"startup_s": startup, "walls_s": [w for w, _ in runs], "outcomes": [o for _, o in runs]}


def _replay_single_round(env: gym.Env, reference: list[dict]) -> tuple[float, list[tuple]]:
    outcomes = []
    start = time.perf_counter()
    for ep in reference:
        env.reset(seed=ep["seed"])
        ended = (-1, False, float("nan"))  # v1 did not end the episode where v0 did
        for t, a in enumerate(ep["actions"]):
            _, _, terminated, truncated, info = env.step(a)
            if bool(terminated | truncated):
                ended = (t + 1, bool(info["success"][0]), float(info["normalized_distance"][0]))
                break
        outcomes.append(ended)
    return time.perf_counter() - start, outcomes


def replay_vector(env_kwargs: dict, reference: list[dict], num_envs: int, rounds: int) -> dict:
    """num_envs=N > 1: N worker processes (started once) replaying the episodes ``rounds`` times."""
    from articulated_goal.envs.maniskill_env import make_cpu_vector_env

    start = time.perf_counter()
    venv = make_cpu_vector_env(num_envs, **env_kwargs)
    startup = time.perf_counter() - start
    try:
        runs = [
            _replay_vector_round(venv, reference, num_envs)
            for _ in progress(range(rounds), desc=f"v1 num_envs={num_envs}", unit="round")
        ]
    finally:
        venv.close()
    return {"startup_s": startup, "walls_s": [w for w, _ in runs], "outcomes": [o for _, o in runs]}


def _replay_vector_round(venv: gym.vector.VectorEnv, reference: list[dict], num_envs: int) -> tuple[float, list]:
    """The workers in lockstep, N episodes at a time (a short last batch is padded with its first episodes, whose
    second runs are not counted). A finished worker steps on, in the episode its vector env reset it to, until the
    batch's longest episode ends."""
    outcomes = []
    start = time.perf_counter()
    for first in range(0, len(reference), num_envs):
        real = reference[first : first + num_envs]
        chunk = [real[i % len(real)] for i in range(num_envs)]
        venv.reset(seed=[ep["seed"] for ep in chunk])  # type: ignore[arg-type]  # one seed per env, as it takes
        ended: list[tuple[int, bool, float] | None] = [None] * num_envs
        for t in range(max(len(ep["actions"]) for ep in chunk)):
            actions = np.stack(
                [ep["actions"][t] if t < len(ep["actions"]) else np.zeros(6, np.float32) for ep in chunk]
            )
            _, _, terminated, truncated, info = venv.step(actions)
            for i in range(num_envs):
                if ended[i] is None and (terminated[i] or truncated[i]):
                    ended[i] = (t + 1, bool(info["success"][i]), float(info["normalized_distance"][i]))
        outcomes += [e if e is not None else (-1, False, float("nan")) for e in ended[: len(real)]]
    return time.perf_counter() - start, outcomes


def agreement(reference: list[dict], runs: list[list[tuple]]) -> int:
    """Episodes that v1 ended at v0's step with v0's success and normalized distance (exactly) in every round."""
    return sum(
        all(run[k] == (len(ep["actions"]), ep["success"], ep["normalized_distance"]) for run in runs)
        for k, ep in enumerate(reference)
    )


def summary_table(records: list[dict]) -> str:
    lines = [
        ("| form | num_envs | episodes | steps | start-up s | wall s (median of rounds) | steps/s | agree with v0 |"),
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in records:
        agree = "—" if r["agree"] is None else f"{r['agree']}/{r['episodes']}"
        startup = "—" if r["startup_s"] is None else f"{r['startup_s']:.1f}"
        lines.append(
            f"| {r['form']} | {r['num_envs']} | {r['episodes']} | {r['steps']} | {startup} | "
            f"{r['wall_s']:.2f} | {r['steps'] / r['wall_s']:.2f} | {agree} |"
        )
    return "\n".join(lines) + "\n"


def build_parser() -> argparse.ArgumentParser:
    parser = command_parser(__doc__, "articulated-goal-bench-maniskill")
    parser.add_argument(
        "--num-envs",
        type=positive_int,
        nargs="+",
        default=[1],
        help="ArticulatedGoal-v1 env counts to measure (1: one env; N > 1: N CPU worker processes)",
    )
    parser.add_argument("--episodes", type=positive_int, default=20, help="episodes (seeds 0..E-1)")
    parser.add_argument(
        "--rounds",
        type=positive_int,
        default=3,
        help="replays of the episodes per form; the table gives the median wall time",
    )
    parser.add_argument("--split", default="test_unseen", help="split the episodes are drawn from")
    parser.add_argument(
        "--resolution",
        dest="camera_resolution",
        metavar="WxH",
        type=parse_resolution,
        default=(160, 120),
        help="depth camera size WxH (default 160x120)",
    )
    parser.add_argument("--num-points", type=positive_int, default=1000, help="points per observed cloud")
    parser.add_argument("--out", default="results/bench_maniskill", help="results folder")
    return parser


def _form_record(
    key: str,
    form: str,
    num_envs: int,
    reference: list[dict],
    startup_s: float | None,
    walls_s: list[float],
    agree: int | None,
) -> dict:
    """One row of results.jsonl: a form's replays of the reference episodes, wall time as the median of rounds."""
    return {
        "key": key,
        "form": form,
        "num_envs": num_envs,
        "episodes": len(reference),
        "steps": sum(len(ep["actions"]) for ep in reference),
        "startup_s": startup_s,
        "walls_s": walls_s,
        "wall_s": float(np.median(walls_s)),
        "agree": agree,
    }


def _measure_missing(log: JsonlLog, env_kwargs: dict, num_envs: list[int], episodes: int, rounds: int) -> None:
    """Replays v0 and each v1 env count that results.jsonl lacks (the v0 reference is rolled out only if needed)."""
    done = log.keys()
    todo = [n for n in num_envs if f"v1 n={n}" not in done]
    if not todo and "v0" in done:
        return
    reference = v0_reference(env_kwargs, episodes)
    with log:
        if "v0" not in done:
            walls = replay_v0(env_kwargs, reference, rounds)["walls_s"]
            log.append(_form_record("v0", "v0", 1, reference, None, walls, None))
        for n in todo:
            run = (
                replay_single(env_kwargs, reference, rounds)
                if n == 1
                else replay_vector(env_kwargs, reference, n, rounds)
            )
            agree = agreement(reference, run["outcomes"])
            log.append(_form_record(f"v1 n={n}", "v1", n, reference, run["startup_s"], run["walls_s"], agree))


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    logger.info(device_line())
    config = {
        "split": args.split,
        "episodes": args.episodes,
        "rounds": args.rounds,
        "camera_resolution": list(args.camera_resolution),
        "num_points": args.num_points,
    }
    folder = prepare_folder(args.out, config, KEYS, log="results.jsonl", schema=RESULT_RECORD)
    log = JsonlLog(folder / "results.jsonl", config_digest(config, KEYS), RESULT_RECORD)
    env_kwargs = dict(
        split=args.split, privileged=True, camera_resolution=tuple(args.camera_resolution), num_points=args.num_points
    )
    _measure_missing(log, env_kwargs, args.num_envs, args.episodes, args.rounds)
    wanted = {"v0", *(f"v1 n={n}" for n in args.num_envs)}
    records = sorted((r for r in log.records() if r["key"] in wanted), key=lambda r: (r["form"], r["num_envs"]))
    table = summary_table(records)
    write_atomic(folder / "summary.md", table.encode())
    logger.info(table)


if __name__ == "__main__":
    main()
