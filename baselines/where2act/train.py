"""Train the Where2Act-style model on random interactions (``baselines.collect``) with the episodes' goals.

    python -m baselines.where2act.train --data data/interactions --out runs/where2act --threads 1
    python -m baselines.where2act.train --data data/interactions --out runs/where2act --resume

All interactions are examples (the critic needs the failures too). ``OUT/best.pt`` is the checkpoint
``--policy where2act`` loads.
"""
from __future__ import annotations

from dataclasses import asdict
from functools import partial

import numpy as np

from baselines.fit import fit, fit_config, fit_parser, split_by_episode
from baselines.interactions import load_interactions
from baselines.where2act.model import FORMAT, Where2ActConfig, Where2ActModel, loss, make_batch


def main(argv: list[str] | None = None) -> None:
    args = fit_parser(__doc__, Where2ActConfig.num_points).parse_args(argv)
    data = load_interactions(args.data)
    train_idx, val_idx = split_by_episode(data, np.ones(len(data), dtype=bool))
    print(f"{len(data)} interactions ({int(data.moved.sum())} moved a joint, {int((data.reward > 0.05).sum())} "
          f"toward the goal): {len(train_idx)} train, {len(val_idx)} val examples")
    cfg = Where2ActConfig(num_points=args.num_points)
    best = fit(partial(Where2ActModel, cfg), FORMAT, asdict(cfg), partial(make_batch, data, cfg=cfg), loss, train_idx,
               val_idx, fit_config(args), args.out, args.resume, {"data": str(args.data)})
    print(f"best checkpoint: {best}")


if __name__ == "__main__":
    main()
