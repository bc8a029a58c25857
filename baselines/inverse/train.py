"""Train the inverse model on hindsight-relabelled random interactions (``baselines.collect``).

    python -m baselines.inverse.train --data data/interactions --out runs/inverse
    python -m baselines.inverse.train --data data/interactions --out runs/inverse --resume

Examples are the interactions that moved a joint (``baselines.interactions.MOVED_THRESHOLD``), with the cloud
after the interaction as the goal. ``OUT/best.pt`` is the checkpoint ``--policy inverse`` loads.
"""
from __future__ import annotations

import argparse
from dataclasses import asdict
from functools import partial

from baselines.fit import FitConfig, fit, split_by_episode
from baselines.interactions import load_interactions
from baselines.inverse.model import FORMAT, InverseConfig, InverseModel, loss, make_batch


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
    p.add_argument("--num-points", type=int, default=InverseConfig.num_points, help="points per cloud")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=defaults.threads, help="torch CPU threads")
    p.add_argument("--resume", action="store_true", help="continue OUT/last.pt")
    args = p.parse_args(argv)
    data = load_interactions(args.data)
    train_idx, val_idx = split_by_episode(data, data.moved)
    print(f"{len(data)} interactions, {int(data.moved.sum())} moved a joint: {len(train_idx)} train, "
          f"{len(val_idx)} val examples")
    cfg = InverseConfig(num_points=args.num_points)
    fit_cfg = FitConfig(steps=args.steps, batch_size=args.batch_size, lr=args.lr, val_every=args.val_every,
                        seed=args.seed, threads=args.threads)
    best = fit(InverseModel(cfg), FORMAT, asdict(cfg), partial(make_batch, data, cfg=cfg), loss, train_idx, val_idx,
               fit_cfg, args.out, args.resume, {"data": str(args.data)})
    print(f"best checkpoint: {best}")


if __name__ == "__main__":
    main()
