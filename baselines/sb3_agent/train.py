"""Train the SB3 agent: PPO on ``ArticulatedGoal-v0`` (train split) with the dense reward.

    python -m baselines.sb3_agent.train --obs-mode pointcloud --timesteps 24000 --out runs/sb3_ppo
    python -m baselines.sb3_agent.train --obs-mode state --timesteps 24000 --out runs/sb3_ppo_state
    python -m baselines.sb3_agent.train ... --resume          # continue an interrupted run from OUT/last.zip

PPO, not SAC: on two CPU cores the rendering env is the bottleneck and SAC's one gradient step per env step over
a replay of point-cloud pairs would cost more than the env itself; PPO's few epochs per rollout are cheap, and it
runs the envs in parallel processes (``SubprocVecEnv``). Actions go through the normalized adapter
(``action_adapter``), point-cloud observations through :class:`PointCloudPairExtractor`. Every ``--save-every`` steps
``OUT/last.zip`` is rewritten (atomically); the end writes ``OUT/model.zip`` and ``OUT/learning_curve.png``.
Episode returns and success go to ``OUT/monitor-<segment>.monitor.csv``.
"""
from __future__ import annotations

import argparse
import time
from datetime import datetime, timezone
from pathlib import Path

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

from baselines.sb3_agent.agent import ALGORITHM, TRAIN_RESOLUTION, env_kwargs, make_train_env, read_meta, save_agent
from baselines.sb3_agent.features import PointCloudPairExtractor
from baselines.sb3_agent.learning_curve import plot
from common.checkpoint import git_commit

# PPO settings for short (4-16 step) episodes on a CPU: small rollouts, a few epochs, a moderate initial std.
PPO_KWARGS = dict(n_steps=128, batch_size=64, n_epochs=5, learning_rate=3e-4, gamma=0.95, gae_lambda=0.95,
                  clip_range=0.2, ent_coef=0.0)
LOG_STD_INIT = -0.5  # σ ≈ 0.6 of the [-1, 1] action range


def _env_factory(obs_mode: str, resolution: tuple[int, int]):
    def make():
        return make_train_env(obs_mode, resolution=resolution)
    return make


def make_vec_env(obs_mode: str, n: int, seed: int, monitor: Path | None, resolution=TRAIN_RESOLUTION):
    factories = [_env_factory(obs_mode, resolution) for _ in range(n)]
    venv = SubprocVecEnv(factories, start_method="forkserver") if n > 1 else DummyVecEnv(factories)
    venv.seed(seed)
    return VecMonitor(venv, str(monitor) if monitor else None, info_keywords=("success",))


def build_model(obs_mode: str, venv, seed: int) -> PPO:
    if obs_mode == "pointcloud":
        policy, kwargs = "MultiInputPolicy", {"features_extractor_class": PointCloudPairExtractor,
                                              "features_extractor_kwargs": {"width": 128}}
    else:
        policy, kwargs = "MlpPolicy", {}
    kwargs.update(net_arch=[128, 128], log_std_init=LOG_STD_INIT)
    return PPO(policy, venv, seed=seed, device="cpu", policy_kwargs=kwargs, verbose=0, **PPO_KWARGS)


class PeriodicSave(BaseCallback):
    """Rewrite OUT/last.zip every ``every`` steps and show progress."""

    def __init__(self, out: Path, every: int, meta: dict, total: int):
        super().__init__()
        self.out, self.every, self.meta, self.total = out, every, meta, total
        self.last_save = 0
        self.t0 = time.perf_counter()
        self.bar = None

    def _on_training_start(self) -> None:
        from tqdm import tqdm
        self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step")
        self.last_save = self.num_timesteps

    def _on_step(self) -> bool:
        self.bar.update(self.num_timesteps - self.bar.n)
        if self.num_timesteps - self.last_save >= self.every:
            self.save(self.out / "last.zip")
            self.last_save = self.num_timesteps
        return True

    def save(self, path: Path) -> None:
        wall = self.meta.get("wall_s_before", 0.0) + time.perf_counter() - self.t0
        save_agent(self.model, path, {**self.meta, "timesteps": int(self.num_timesteps), "wall_s": round(wall, 1),
                                      "saved": datetime.now(timezone.utc).isoformat(timespec="seconds")})

    def _on_training_end(self) -> None:
        self.bar.close()


def train(out: str | Path, obs_mode: str = "pointcloud", timesteps: int = 24_000, envs: int = 2, seed: int = 0,
          save_every: int = 1024, resume: bool = False, resolution: tuple[int, int] = TRAIN_RESOLUTION) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    segment = len(list(out.glob("monitor-*.monitor.csv")))
    venv = make_vec_env(obs_mode, envs, seed + segment, out / f"monitor-{segment:02d}", resolution)
    meta = {"algorithm": ALGORITHM, "obs_mode": obs_mode, "env_kwargs": env_kwargs(obs_mode), "split": "train",
            "train_resolution": list(resolution), "envs": envs, "seed": seed, "commit": git_commit(),
            "ppo": PPO_KWARGS, "timesteps_target": timesteps}
    if resume and (out / "last.zip").exists():
        before = read_meta(out / "last.zip")
        if before.get("obs_mode") != obs_mode:
            raise SystemExit(f"{out}/last.zip was trained with obs_mode={before.get('obs_mode')!r}")
        model = PPO.load(out / "last.zip", env=venv, device="cpu")
        meta["wall_s_before"] = before.get("wall_s", 0.0)
        print(f"resuming {out}/last.zip at {model.num_timesteps} steps")
    elif (out / "last.zip").exists():
        raise SystemExit(f"{out} already holds a run; pass --resume to continue it or use another --out")
    else:
        model = build_model(obs_mode, venv, seed)
    callback = PeriodicSave(out, save_every, meta, timesteps)
    remaining = max(timesteps - model.num_timesteps, 0)
    try:
        model.learn(remaining, callback=callback, reset_num_timesteps=False)
    finally:
        callback.save(out / "last.zip")
        venv.close()
    callback.save(out / "model.zip")
    curve = plot([str(out)], out / "learning_curve.png", [f"PPO ({obs_mode})"])
    print(f"{model.num_timesteps} steps; model -> {out / 'model.zip'}; curve -> {curve}")
    return out / "model.zip"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--obs-mode", default="pointcloud", choices=["pointcloud", "state"], help="observation mode")
    p.add_argument("--timesteps", type=int, default=24_000,
                   help="env steps in all (default: %(default)s, about an hour on 2 cores for pointcloud)")
    p.add_argument("--envs", type=int, default=2, help="parallel env processes (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save-every", type=int, default=1024, help="steps between saves of OUT/last.zip")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--resume", action="store_true", help="continue OUT/last.zip")
    args = p.parse_args(argv)
    if args.timesteps < 1 or args.envs < 1:
        raise SystemExit("--timesteps and --envs must be positive")
    train(args.out, args.obs_mode, args.timesteps, args.envs, args.seed, args.save_every, args.resume)


if __name__ == "__main__":
    main()
