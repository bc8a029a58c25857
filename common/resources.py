"""Where the shipped checkpoints are, in a checkout and in an installed copy alike (docs/design.md §3.5).

They are package data of ``articulated_goal_data`` (``setup.cfg``), found through ``importlib.resources`` rather than
a path beside the source tree, so ``pip install .`` anywhere finds them. ``$ARTICULATED_GOAL_CHECKPOINTS`` names
another folder holding files of the same names (e.g. retrained models) for every policy at once.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

CHECKPOINTS_ENV = "ARTICULATED_GOAL_CHECKPOINTS"
DATA_PACKAGE = "articulated_goal_data"


def checkpoints_dir() -> Path:
    """The folder of the shipped checkpoints: ``$ARTICULATED_GOAL_CHECKPOINTS`` if set, else the package data."""
    override = os.environ.get(CHECKPOINTS_ENV)
    if override:
        return Path(override).expanduser()
    folder = resources.files(DATA_PACKAGE) / "checkpoints"
    if not isinstance(folder, Path):  # e.g. imported from a zip archive: torch and SB3 need real files
        raise RuntimeError(
            f"{DATA_PACKAGE} is not installed as plain files ({folder!r}); reinstall it with pip, "
            f"or set ${CHECKPOINTS_ENV} to a folder of checkpoints"
        )
    return folder


def shipped_checkpoint(name: str) -> Path:
    """The path of shipped checkpoint ``name`` (e.g. ``"transporter_cpu.pt"``); it may not exist under an override."""
    return checkpoints_dir() / name


def checkpoint_path(checkpoint: str | os.PathLike | None, shipped: str) -> Path:
    """``checkpoint``, or the shipped checkpoint ``shipped`` where it is None or empty (a policy's default)."""
    return Path(checkpoint) if checkpoint else shipped_checkpoint(shipped)
