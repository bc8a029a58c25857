"""Train the SB3 agent: PPO on ``ArticulatedGoal-v0`` (train split) with the dense reward.

    articulated-goal-train-sb3 --obs-mode pointcloud --steps 24000 --out runs/sb3_ppo
    articulated-goal-train-sb3 --obs-mode state --steps 24000 --out runs/sb3_ppo_state
    articulated-goal-train-sb3 ... --resume          # continue an interrupted run from OUT/checkpoints

PPO, not SAC: on two CPU cores the rendering env is the bottleneck and SAC's one gradient step per env step over
a replay of point-cloud pairs would cost more than the env itself; PPO's few epochs per rollout are cheap, and it
runs the envs in parallel processes (``SubprocVecEnv``). Actions go through the normalized adapter
(``envs.wrappers.NormalizedSuctionActions``), point-cloud observations through :class:`PointCloudPairExtractor`.

SB3's own tools do the bookkeeping: ``CheckpointCallback`` saves ``OUT/checkpoints/ppo_<steps>_steps.zip`` every
``--save-every`` steps (and once more when training stops, however it stops), ``--resume`` continues the newest;
SB3's progress bar shows progress where ``rich`` is installed (it is not a dependency); ``VecMonitor`` writes episode returns and success to
``OUT/monitor-<segment>.monitor.csv``; with TensorBoard installed (the ``tensorboard`` extra) the SB3 logs,
``rollout/success_rate`` included (``info["is_success"]``), go to ``OUT/tb`` (as the other trainers'). The end writes
``OUT/model.zip`` (with our metadata, ``agent.save_agent``) and ``OUT/learning_curve.png``.
"""
from __future__ import annotations

import importlib.util
import re
from datetime import datetime, timezone
from pathlib import Path

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

from articulated_goal.baselines.sb3_agent.agent import (ALGORITHM, TRAIN_RESOLUTION, env_kwargs, make_train_env, policy_spec,
                                       save_agent)
from articulated_goal.baselines.sb3_agent.learning_curve import plot, read_monitor
from articulated_goal.common.checkpoint import git_commit
from articulated_goal.common.jobs import prepare_folder
from articulated_goal.envs.cli import STEPS, add_point_source_argument, command_parser, old_spelling, positive_int

# PPO settings for short (4-16 step) episodes on a CPU: small rollouts, a few epochs, a moderate initial std.
PPO_KWARGS = dict(n_steps=128, batch_size=64, n_epochs=5, learning_rate=3e-4, gamma=0.95, gae_lambda=0.95,
                  clip_range=0.2, ent_coef=0.0)


def _env_factory(obs_mode: str, resolution: tuple[int, int], point_source: str = "render"):
    def make():
        return make_train_env(obs_mode, resolution=resolution, point_source=point_source)
    return make


def make_vec_env(obs_mode: str, n: int, seed: int, monitor: Path | None, resolution=TRAIN_RESOLUTION,
                 point_source: str = "render"):
    factories = [_env_factory(obs_mode, resolution, point_source) for _ in range(n)]
    venv = SubprocVecEnv(factories, start_method="forkserver") if n > 1 else DummyVecEnv(factories)
    venv.seed(seed)
    return VecMonitor(venv, str(monitor) if monitor else None, info_keywords=("success",))


def build_model(obs_mode: str, venv, seed: int, tensorboard_log: str | Path | None = None) -> PPO:
    policy, kwargs = policy_spec(obs_mode)
    return PPO(policy, venv, seed=seed, device="cpu", policy_kwargs=kwargs, verbose=0,
               tensorboard_log=None if tensorboard_log is None else str(tensorboard_log), **PPO_KWARGS)


CHECKPOINT_PREFIX = "ppo"


def latest_checkpoint(folder: Path) -> Path | None:
    """The ``CheckpointCallback`` file of ``folder`` with the most steps (None if there is none)."""
    found = [(int(m.group(1)), p) for p in folder.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip")
             if (m := re.fullmatch(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip", p.name))]
    return max(found)[1] if found else None


def train(out: str | Path, obs_mode: str = "pointcloud", timesteps: int = 24_000, envs: int = 2, seed: int = 0,
          save_every: int = 1024, resume: bool = False, resolution: tuple[int, int] = TRAIN_RESOLUTION,
          point_source: str = "render") -> Path:
    out = Path(out)
    checkpoints = out / "checkpoints"
    latest = latest_checkpoint(checkpoints)
    if latest is not None and not resume:
        raise SystemExit(f"{out} already holds a run; pass --resume to continue it or use another --out")
    settings = env_kwargs(obs_mode)
    if point_source != "render":  # runs of before, all rendered, resume unchanged
        settings["point_source"] = point_source
    meta = {"algorithm": ALGORITHM, "obs_mode": obs_mode, "env_kwargs": settings, "split": "train",
            "train_resolution": list(resolution), "envs": envs, "seed": seed, "commit": git_commit(),
            "ppo": PPO_KWARGS, "timesteps_target": timesteps}
    prepare_folder(out, meta, keys=("algorithm", "obs_mode", "env_kwargs", "seed"))  # a resume must agree
    torch.set_num_threads(1)
    segment = len(list(out.glob("monitor-*.monitor.csv")))
    venv = make_vec_env(obs_mode, envs, seed + segment, out / f"monitor-{segment:02d}", resolution, point_source)
    tensorboard = out / "tb" if importlib.util.find_spec("tensorboard") else None
    if latest is not None:
        model = PPO.load(latest, env=venv, device="cpu", tensorboard_log=tensorboard)
        print(f"resuming {latest} at {model.num_timesteps} steps")
    else:
        model = build_model(obs_mode, venv, seed, tensorboard)
    saver = CheckpointCallback(max(save_every // envs, 1), str(checkpoints), name_prefix=CHECKPOINT_PREFIX)
    try:
        model.learn(max(timesteps - model.num_timesteps, 0), callback=saver, reset_num_timesteps=False,
                    progress_bar=importlib.util.find_spec("rich") is not None)
    finally:
        model.save(checkpoints / f"{CHECKPOINT_PREFIX}_{model.num_timesteps}_steps.zip")
        venv.close()
    elapsed = read_monitor(out)["time"]  # from the first segment's start to the last episode, pauses included
    save_agent(model, out / "model.zip", {**meta, "timesteps": int(model.num_timesteps),
                                          "wall_s": round(float(elapsed[-1]), 1) if len(elapsed) else 0.0,
                                          "saved": datetime.now(timezone.utc).isoformat(timespec="seconds")})
    curve = plot([str(out)], out / "learning_curve.png", [f"PPO ({obs_mode})"])
    print(f"{model.num_timesteps} steps; model -> {out / 'model.zip'}; curve -> {curve}")
    return out / "model.zip"


def main(argv: list[str] | None = None) -> None:
    p = command_parser(__doc__, "articulated-goal-train-sb3")
    p.add_argument("--obs-mode", default="pointcloud", choices=["pointcloud", "state"], help="observation mode")
    p.add_argument("--steps", dest="timesteps", metavar="N", type=STEPS, default=24_000,
                   help="env steps in all (default: %(default)s, about an hour on 2 cores for pointcloud)")
    old_spelling(p, "--steps", "--timesteps")
    p.add_argument("--workers", dest="envs", metavar="N", type=positive_int, default=2, help="parallel env processes (default: %(default)s)")
    old_spelling(p, "--workers", "--envs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save-every", type=STEPS, default=1024, help="steps between checkpoints in OUT/checkpoints")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--resume", action="store_true", help="continue the newest checkpoint of OUT/checkpoints")
    add_point_source_argument(p)
    args = p.parse_args(argv)
    train(args.out, args.obs_mode, args.timesteps, args.envs, args.seed, args.save_every, args.resume,
          point_source=args.point_source)


if __name__ == "__main__":
    main()
