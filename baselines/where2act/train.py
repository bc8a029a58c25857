"""Train the Where2Act-style model on random interactions (``baselines.collect``) with the episodes' goals.

    articulated-goal-train-where2act --data data/interactions --out runs/where2act --threads 1
    articulated-goal-train-where2act --data data/interactions --out runs/where2act --resume

All interactions are examples (the critic needs the failures too). ``OUT/best.pt`` is the checkpoint
``--policy where2act`` loads.
"""

from __future__ import annotations

from articulated_goal.baselines.fit import Baseline, every_interaction, fit_main
from articulated_goal.baselines.where2act.model import Where2ActModel, loss, make_batch

WHERE2ACT = Baseline(
    Where2ActModel,
    make_batch,
    loss,
    examples=every_interaction,
    describe=lambda data: (
        f"{len(data)} interactions ({int(data.moved.sum())} moved a joint, "
        f"{int((data.reward > 0.05).sum())} toward the goal)"
    ),
)


def main(argv: list[str] | None = None) -> None:
    fit_main(WHERE2ACT, __doc__, "articulated-goal-train-where2act", argv)


if __name__ == "__main__":
    main()
