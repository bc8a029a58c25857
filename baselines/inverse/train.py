"""Train the inverse model on hindsight-relabelled random interactions (``baselines.collect``).

    python -m baselines.inverse.train --data data/interactions --out runs/inverse --threads 1
    python -m baselines.inverse.train --data data/interactions --out runs/inverse --resume

Examples are the interactions that moved a joint (``baselines.interactions.MOVED_THRESHOLD``), with the cloud
after the interaction as the goal. ``OUT/best.pt`` is the checkpoint ``--policy inverse`` loads.
"""
from __future__ import annotations

from dataclasses import asdict
from functools import partial

from baselines.fit import fit, fit_config, fit_parser, split_by_episode
from baselines.interactions import load_interactions
from baselines.inverse.model import FORMAT, InverseConfig, InverseModel, loss, make_batch


def main(argv: list[str] | None = None) -> None:
    args = fit_parser(__doc__, InverseConfig.num_points).parse_args(argv)
    data = load_interactions(args.data)
    train_idx, val_idx = split_by_episode(data, data.moved)
    print(f"{len(data)} interactions, {int(data.moved.sum())} moved a joint: {len(train_idx)} train, "
          f"{len(val_idx)} val examples")
    cfg = InverseConfig(num_points=args.num_points)
    best = fit(partial(InverseModel, cfg), FORMAT, asdict(cfg), partial(make_batch, data, cfg=cfg), loss, train_idx,
               val_idx, fit_config(args), args.out, args.resume, {"data": str(args.data)})
    print(f"best checkpoint: {best}")


if __name__ == "__main__":
    main()
