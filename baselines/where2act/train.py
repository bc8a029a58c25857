"""Train the Where2Act-style model on random interactions (``baselines.collect``), goal-relabelled.

    python -m baselines.where2act.train --data data/interactions --out runs/where2act
    python -m baselines.where2act.train --data data/interactions --out runs/where2act --resume

All interactions are examples (the critic needs the failures too). ``OUT/best.pt`` is the checkpoint
``--policy where2act`` loads.
"""
from __future__ import annotations

import argparse
from dataclasses import asdict
from functools import partial

import numpy as np

from baselines.fit import FitConfig, fit, split_by_episode
from baselines.interactions import load_interactions
from baselines.where2act.model import FORMAT, Where2ActConfig, Where2ActModel, loss, make_batch


def main(argv: list[str] | None = None) -> None:
    defaults = FitConfig()
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True, help="interaction folder written by baselines.collect")
    p.add_argument("--out", required=True, help="run folder (best.pt, last.pt, log.csv)")
    p.add_argument("--steps", type=int, default=defaults.steps, help="optimizer steps (default: %(default)s)")
    p.add_argument("--batch-size", type=int, default=defaults.batch_size)
    p.add_argument("--lr", type=float, default=defaults.lr)
    p.add_argument("--val-every", type=int, default=defaults.val_every)
    p.add_argument("--num-points", type=int, default=Where2ActConfig.num_points, help="points per cloud")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=defaults.threads, help="torch CPU threads")
    p.add_argument("--resume", action="store_true", help="continue OUT/last.pt")
    args = p.parse_args(argv)
    data = load_interactions(args.data)
    train_idx, val_idx = split_by_episode(data, np.ones(len(data), dtype=bool))
    print(f"{len(data)} interactions ({int(data.moved.sum())} moved a joint, {int((data.reward > 0.05).sum())} "
          f"toward the goal): {len(train_idx)} train, {len(val_idx)} val examples")
    cfg = Where2ActConfig(num_points=args.num_points)
    fit_cfg = FitConfig(steps=args.steps, batch_size=args.batch_size, lr=args.lr, val_every=args.val_every,
                        seed=args.seed, threads=args.threads)
    best = fit(Where2ActModel(cfg), FORMAT, asdict(cfg), partial(make_batch, data, cfg=cfg), loss, train_idx,
               val_idx, fit_cfg, args.out, args.resume, {"data": str(args.data)})
    print(f"best checkpoint: {best}")


if __name__ == "__main__":
    main()
