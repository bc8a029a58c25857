"""The suite's progress bars: tqdm, off where the console logging (``common.cli.setup_logging``) is quieter than INFO,
so ``--quiet`` silences them as it silences the status lines."""

from __future__ import annotations

import logging

from tqdm import tqdm

LOGGER = "articulated_goal"  # the parent of every module's logging.getLogger(__name__)


class progress(tqdm):  # lower case: used as tqdm is
    """``tqdm`` with ``disable`` also set while the suite's logger skips INFO lines."""

    def __init__(self, *args, **kwargs):
        quiet = not logging.getLogger(LOGGER).isEnabledFor(logging.INFO)
        kwargs["disable"] = bool(kwargs.get("disable", False)) or quiet
        super().__init__(*args, **kwargs)
