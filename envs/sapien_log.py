"""SAPIEN's log lines while an object loads, gathered into one warning per object.

SAPIEN logs through spdlog straight to the process's stderr (file descriptor 2), one ``[SAPIEN] [critical]`` line per
mesh PhysX cannot cook (``ConvexHullLib::cleanupVertices: Less than four valid vertices were found``, for each tiny
or flat part of a real PartNet-Mobility object) and each time the object loads. ``sapien.set_log_level`` can only
silence those lines or keep them all; :func:`sapien_log_lines` instead catches what SAPIEN writes during a load
(other lines pass through), and :func:`warn_once` turns them into one line per object and process, through the
``articulated_goal.envs.sapien_log`` logger.
"""

from __future__ import annotations

import logging
import os
import re
import sys
import tempfile
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager

# spdlog's default pattern, as SAPIEN 3 sets it: "[2026-12-24 15:52:25.122] [SAPIEN] [critical] message"
SAPIEN_LINE = re.compile(r"^\[[^\]]*\] \[SAPIEN\] \[(?P<level>\w+)\] (?P<message>.*)$")
SHOWN_MESSAGES = 2  # distinct messages quoted in a summary line

logger = logging.getLogger(__name__)
_warned: set[str] = set()


@contextmanager
def sapien_log_lines() -> Iterator[list[str]]:
    """The SAPIEN log messages written to stderr inside the block, appended to the yielded list when it ends;
    anything else written to stderr meanwhile is passed on unchanged."""
    caught: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield caught
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            for line in sink.read().decode("utf-8", "replace").splitlines():
                match = SAPIEN_LINE.match(line)
                if match:
                    caught.append(match["message"])
                else:
                    print(line, file=sys.stderr)


def warn_once(what: str, messages: list[str]) -> None:
    """One warning naming ``what`` (an object's URDF) with a count of SAPIEN's ``messages`` and the commonest of
    them, the first time ``what`` has any in this process."""
    if not messages or what in _warned:
        return
    _warned.add(what)
    counts = Counter(messages).most_common()
    shown = "; ".join(f"{m} (x{n})" for m, n in counts[:SHOWN_MESSAGES])
    more = f"; {len(counts) - SHOWN_MESSAGES} more kinds" if len(counts) > SHOWN_MESSAGES else ""
    logger.warning(
        "%s: SAPIEN logged %d warning%s while loading it: %s%s",
        what,
        len(messages),
        "" if len(messages) == 1 else "s",
        shown,
        more,
    )
