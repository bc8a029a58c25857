"""Train the SB3 agent: PPO on ``ArticulatedGoal-v0`` (train split) with the dense reward.

    articulated-goal-train-sb3 --obs-mode pointcloud --steps 24064 --out runs/sb3_ppo
    articulated-goal-train-sb3 --obs-mode state --steps 24064 --out runs/sb3_ppo_state
    articulated-goal-train-sb3 ... --resume          # continue an interrupted run from OUT/checkpoints

PPO, not SAC: on two CPU cores the rendering env is the bottleneck and SAC's one gradient step per env step over
a replay of point-cloud pairs would cost more than the env itself; PPO's few epochs per rollout are cheap, and it
runs the envs in parallel processes (``SubprocVecEnv``). Actions go through the normalized adapter
(``envs.wrappers.NormalizedSuctionActions``), point-cloud observations through :class:`PointCloudPairExtractor`.

``--steps`` is the number of env steps trained, exactly: PPO trains on rollouts of 128 steps per env, and when
``--steps`` is not a whole number of rollouts the last one is shorter; a count that is not a multiple of
``--workers`` (every env steps at once) is refused with the nearest two that are. The default, 24,064, is the
shipped agents' 94 rollouts of 2 envs × 128 steps (SB3 rounded their ``--steps 24000`` up to that).

SB3's own tools do the bookkeeping: ``CheckpointCallback`` saves ``OUT/checkpoints/ppo_<steps>_steps.zip`` every
``--save-every`` steps (and once more when training stops, however it stops), ``--resume`` continues the newest;
a tqdm bar shows the steps (``--quiet`` hides it); ``VecMonitor`` writes episode returns and success to
``OUT/monitor-<segment>.monitor.csv``; with TensorBoard installed (the ``tensorboard`` extra) the SB3 logs,
``rollout/success_rate`` included (``info["is_success"]``), go to ``OUT/tb`` (as the other trainers'). The end writes
``OUT/model.zip`` (with our metadata, ``agent.save_agent``) and ``OUT/learning_curve.png``.
"""

from __future__ import annotations

import importlib.util
import logging
import re
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import torch
from articulated_goal.baselines.sb3_agent.agent import (
    ALGORITHM,
    TRAIN_RESOLUTION,
    env_kwargs,
    make_train_env,
    policy_spec,
    save_agent,
)
from articulated_goal.baselines.sb3_agent.learning_curve import plot, read_monitor
from articulated_goal.common.checkpoint import git_commit
from articulated_goal.common.cli import STEPS, add_device_argument, command_parser, old_spelling, positive_int
from articulated_goal.common.jobs import prepare_folder
from articulated_goal.common.progress import progress
from articulated_goal.envs.point_source import add_point_source_argument
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor

logger = logging.getLogger(__name__)

# PPO settings for short (4-16 step) episodes on a CPU: small rollouts, a few epochs, a moderate initial std.
PPO_KWARGS: dict[str, Any] = dict(
    n_steps=128,
    batch_size=64,
    n_epochs=5,
    learning_rate=3e-4,
    gamma=0.95,
    gae_lambda=0.95,
    clip_range=0.2,
    ent_coef=0.0,
)


def _env_factory(obs_mode: str, resolution: tuple[int, int], point_source: str = "render"):
    def make():
        return make_train_env(obs_mode, resolution=resolution, point_source=point_source)

    return make


def make_vec_env(
    obs_mode: str, n: int, seed: int, monitor: Path | None, resolution=TRAIN_RESOLUTION, point_source: str = "render"
):
    factories = [_env_factory(obs_mode, resolution, point_source) for _ in range(n)]
    venv = SubprocVecEnv(factories, start_method="forkserver") if n > 1 else DummyVecEnv(factories)
    venv.seed(seed)
    return VecMonitor(venv, str(monitor) if monitor else None, info_keywords=("success",))


def build_model(obs_mode: str, venv, seed: int, tensorboard_log: str | Path | None = None, device: str = "cpu") -> PPO:
    policy, kwargs = policy_spec(obs_mode)
    return PPO(
        policy,
        venv,
        seed=seed,
        device=device,
        policy_kwargs=kwargs,
        verbose=0,
        tensorboard_log=None if tensorboard_log is None else str(tensorboard_log),
        **PPO_KWARGS,
    )


class StepBar(BaseCallback):
    """A tqdm bar of the env steps trained (SB3's own bar needs ``rich``, which is not a dependency)."""

    def __init__(self, bar: progress):
        super().__init__()
        self.bar = bar

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True


def check_steps(timesteps: int, envs: int) -> None:
    """Refuse (``ValueError``, naming the nearest valid counts) a step count that ``envs`` envs stepping together
    cannot reach exactly."""
    if timesteps % envs:
        below = timesteps - timesteps % envs
        nearest = f"{below:,} or {below + envs:,}" if below else f"{envs:,}"
        raise ValueError(
            f"--steps {timesteps:,} is not a multiple of --workers {envs} (the envs step together); take {nearest}"
        )


def set_rollout(model: PPO, n_steps: int) -> None:
    """Make ``model`` collect rollouts of ``n_steps`` steps per env (a new, empty rollout buffer)."""
    if model.n_steps == n_steps:
        return
    model.n_steps = n_steps
    assert model.rollout_buffer_class is not None  # PPO's constructor chose it (_setup_model)
    model.rollout_buffer = model.rollout_buffer_class(
        n_steps,
        model.observation_space,
        model.action_space,
        device=model.device,
        gamma=model.gamma,
        gae_lambda=model.gae_lambda,
        n_envs=model.n_envs,
        **model.rollout_buffer_kwargs,
    )


def learn_exactly(model: PPO, timesteps: int, callbacks: list[BaseCallback]) -> None:
    """Train ``model`` until it has taken ``timesteps`` env steps, not one more: whole rollouts of
    ``PPO_KWARGS["n_steps"]`` per env, then one shorter rollout for what is left (SB3 itself finishes a rollout past
    the count)."""
    set_rollout(model, PPO_KWARGS["n_steps"])
    rollout = PPO_KWARGS["n_steps"] * model.n_envs
    left = max(timesteps - model.num_timesteps, 0)
    whole = left - left % rollout
    if whole:
        model.learn(whole, callback=callbacks, reset_num_timesteps=False)
    if left % rollout:
        set_rollout(model, (left % rollout) // model.n_envs)
        model.learn(left % rollout, callback=callbacks, reset_num_timesteps=False)


CHECKPOINT_PREFIX = "ppo"


def latest_checkpoint(folder: Path) -> Path | None:
    """The ``CheckpointCallback`` file of ``folder`` with the most steps (None if there is none)."""
    found = [
        (int(m.group(1)), p)
        for p in folder.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip")
        if (m := re.fullmatch(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip", p.name))
    ]
    return max(found)[1] if found else None


def run_meta(
    obs_mode: str, timesteps: int, envs: int, seed: int, resolution: tuple[int, int], point_source: str
) -> dict:
    """What the run folder records of the run (``prepare_folder``); a resume must agree on its env and seed."""
    settings = env_kwargs(obs_mode)
    if point_source != "render":  # runs of before, all rendered, resume unchanged
        settings["point_source"] = point_source
    return {
        "algorithm": ALGORITHM,
        "obs_mode": obs_mode,
        "env_kwargs": settings,
        "split": "train",
        "train_resolution": list(resolution),
        "envs": envs,
        "seed": seed,
        "commit": git_commit(),
        "ppo": PPO_KWARGS,
        "timesteps_target": timesteps,
    }


def start_model(
    latest: Path | None, venv: VecEnv, obs_mode: str, seed: int, tensorboard: Path | None, device: str
) -> PPO:
    """The newest checkpoint ``latest`` on ``venv`` to resume from, or a new agent when there is none."""
    if latest is None:
        return build_model(obs_mode, venv, seed, tensorboard, device)
    model = PPO.load(latest, env=venv, device=device, tensorboard_log=tensorboard)
    logger.info(f"resuming {latest} at {model.num_timesteps} steps")
    return model


def save_run(model: PPO, out: Path, meta: dict, obs_mode: str) -> Path:
    """Save the trained agent as ``out/model.zip`` with its steps and wall time, and plot its learning curve."""
    elapsed = read_monitor(out)["time"]  # from the first segment's start to the last episode, pauses included
    save_agent(
        model,
        out / "model.zip",
        {
            **meta,
            "timesteps": int(model.num_timesteps),
            "wall_s": round(float(elapsed[-1]), 1) if len(elapsed) else 0.0,
            "saved": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        },
    )
    curve = plot([str(out)], out / "learning_curve.png", [f"PPO ({obs_mode})"])
    logger.info(f"{model.num_timesteps} steps; model -> {out / 'model.zip'}; curve -> {curve}")
    return out / "model.zip"


def train(
    out: str | Path,
    obs_mode: str = "pointcloud",
    timesteps: int = 24_064,
    envs: int = 2,
    seed: int = 0,
    save_every: int = 1024,
    resume: bool = False,
    resolution: tuple[int, int] = TRAIN_RESOLUTION,
    device: str = "cpu",
    point_source: str = "render",
) -> Path:
    """Train (or with ``resume`` continue) a PPO agent in ``out`` until it has taken ``timesteps`` env steps."""
    check_steps(timesteps, envs)
    out = Path(out)
    checkpoints = out / "checkpoints"
    latest = latest_checkpoint(checkpoints)
    if latest is not None and not resume:
        raise SystemExit(f"{out} already holds a run; pass --resume to continue it or use another --out")
    meta = run_meta(obs_mode, timesteps, envs, seed, resolution, point_source)
    prepare_folder(out, meta, keys=("algorithm", "obs_mode", "env_kwargs", "seed"))  # a resume must agree
    torch.set_num_threads(1)
    segment = len(list(out.glob("monitor-*.monitor.csv")))
    venv = make_vec_env(obs_mode, envs, seed + segment, out / f"monitor-{segment:02d}", resolution, point_source)
    tensorboard = out / "tb" if importlib.util.find_spec("tensorboard") else None
    model = start_model(latest, venv, obs_mode, seed, tensorboard, device)
    logger.debug(f"PPO {PPO_KWARGS} on {model.device}, {envs} env(s), to {timesteps} steps")
    saver = CheckpointCallback(max(save_every // envs, 1), str(checkpoints), name_prefix=CHECKPOINT_PREFIX)
    try:
        with progress(
            total=timesteps, initial=min(model.num_timesteps, timesteps), unit="step", dynamic_ncols=True
        ) as bar:
            learn_exactly(model, timesteps, [saver, StepBar(bar)])
    finally:
        model.save(checkpoints / f"{CHECKPOINT_PREFIX}_{model.num_timesteps}_steps.zip")
        venv.close()
    return save_run(model, out, meta, obs_mode)


def main(argv: list[str] | None = None) -> None:
    p = command_parser(__doc__, "articulated-goal-train-sb3")
    p.add_argument("--obs-mode", default="pointcloud", choices=["pointcloud", "state"], help="observation mode")
    p.add_argument(
        "--steps",
        dest="timesteps",
        metavar="N",
        type=STEPS,
        default=24_064,
        help="env steps trained, exactly; a multiple of --workers (default: %(default)s, about an hour on 2 "
        "cores for pointcloud)",
    )
    old_spelling(p, "--steps", "--timesteps")
    p.add_argument(
        "--workers",
        dest="envs",
        metavar="N",
        type=positive_int,
        default=2,
        help="parallel env processes (default: %(default)s)",
    )
    old_spelling(p, "--workers", "--envs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save-every", type=STEPS, default=1024, help="steps between checkpoints in OUT/checkpoints")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--resume", action="store_true", help="continue the newest checkpoint of OUT/checkpoints")
    add_device_argument(p, default="cpu, where SB3 runs PPO with an MLP policy fastest")
    add_point_source_argument(p)
    args = p.parse_args(argv)
    try:
        train(
            args.out,
            args.obs_mode,
            args.timesteps,
            args.envs,
            args.seed,
            args.save_every,
            args.resume,
            device=args.device or "cpu",
            point_source=args.point_source,
        )
    except ValueError as exc:
        raise SystemExit(f"articulated-goal-train-sb3: {exc}") from None


if __name__ == "__main__":
    main()
