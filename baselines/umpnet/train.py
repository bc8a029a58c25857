"""Train the UMPNet-style model on random interactions (``baselines.collect``), the data of inverse and where2act.

    articulated-goal-train-umpnet --data data/interactions data/interactions_real --out runs/umpnet --threads 1
    articulated-goal-train-umpnet --data data/interactions data/interactions_real --out runs/umpnet --resume

All interactions are examples: the position head learns from whether each moved a part, the direction heads from
its arrow of time and progress toward the episode's goal (``baselines.umpnet.model.make_batch``). ``OUT/best.pt``
is the checkpoint ``--policy umpnet`` loads.
"""

from __future__ import annotations

from articulated_goal.baselines.fit import Baseline, every_interaction, fit_main
from articulated_goal.baselines.umpnet.model import UMPNetModel, loss, make_batch

UMPNET = Baseline(
    UMPNetModel,
    make_batch,
    loss,
    examples=every_interaction,
    describe=lambda data: (
        f"{len(data)} interactions ({int(data.moved.sum())} moved a joint) in {len(data.clouds)} episodes"
    ),
)


def main(argv: list[str] | None = None) -> None:
    fit_main(UMPNET, __doc__, "articulated-goal-train-umpnet", argv)


if __name__ == "__main__":
    main()
