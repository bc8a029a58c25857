"""Train the inverse model on hindsight-relabelled random interactions (``baselines.collect``).

    articulated-goal-train-inverse --data data/interactions --out runs/inverse --threads 1
    articulated-goal-train-inverse --data data/interactions --out runs/inverse --resume

Examples are the interactions that moved a joint (``baselines.interactions.MOVED_THRESHOLD``), with the cloud
after the interaction as the goal. ``OUT/best.pt`` is the checkpoint ``--policy inverse`` loads.
"""

from __future__ import annotations

from articulated_goal.baselines.fit import Baseline, fit_main
from articulated_goal.baselines.inverse.model import InverseModel, loss, make_batch

INVERSE = Baseline(
    InverseModel,
    make_batch,
    loss,
    examples=lambda data: data.moved,
    describe=lambda data: f"{len(data)} interactions, {int(data.moved.sum())} moved a joint",
)


def main(argv: list[str] | None = None) -> None:
    fit_main(INVERSE, __doc__, "articulated-goal-train-inverse", argv)


if __name__ == "__main__":
    main()
