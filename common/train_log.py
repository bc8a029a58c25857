"""A training run's log: ``OUT/log.csv`` with one row per logged train window and per validation, and the same
scalars as TensorBoard events in ``OUT/tb`` when tensorboard is installed.

The columns are ``step, split, lr``, the loss terms of the first row, ``samples_per_s`` and ``wall_s``; a resumed
run appends under the header already in the file.
"""

from __future__ import annotations

import csv
from pathlib import Path

FIRST = ("step", "split", "lr")
LAST = ("samples_per_s", "wall_s")


class TrainLog:
    """Rows of a run's log; ``append`` continues the file of a resumed run, else it starts over."""

    def __init__(self, path: Path, append: bool):
        self.path = path
        self.header: list[str] | None = None
        if append and path.exists() and path.stat().st_size:
            with open(path, newline="") as f:
                self.header = next(csv.reader(f))
        self.file = open(path, "a" if self.header else "w", newline="")  # noqa: SIM115  (held for the run: close())
        self.writer: csv.DictWriter | None = None
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb: SummaryWriter | None = SummaryWriter(str(path.parent / "tb"))
        except ImportError:  # tensorboard is optional
            self.tb = None

    def write(self, row: dict) -> None:
        """One row: ``step``, ``split`` and numbers (the loss terms, lr, samples_per_s, wall_s)."""
        if self.writer is None:
            new = self.header is None
            if self.header is None:
                self.header = [*FIRST, *(k for k in row if k not in FIRST + LAST), *LAST]
            self.writer = csv.DictWriter(self.file, self.header, extrasaction="ignore")
            if new:
                self.writer.writeheader()
        self.writer.writerow(row)
        self.file.flush()
        if self.tb is not None:
            for k, v in row.items():
                if k not in ("step", "split"):
                    self.tb.add_scalar(f"{row['split']}/{k}", v, row["step"])

    def close(self) -> None:
        self.file.close()
        if self.tb is not None:
            self.tb.close()
