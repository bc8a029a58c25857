"""Other checkouts of the project measured by this one's speed benchmarks (``--code DIR ...``).

A benchmark runs each measurement in a fresh spawned process whose initializer puts the checkout first on
``sys.path``, so ``envs``, ``transporter``, … come from that checkout. The benchmark script itself must import the
project only inside the functions it runs there.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

THIS_CHECKOUT = str(Path(__file__).resolve().parents[1])


def use_code(code: str) -> None:
    """Pool initializer: import the project from the checkout ``code``."""
    sys.path.insert(0, str(Path(code).resolve()))


def commit_of(code: str) -> str:
    """Short commit hash of the checkout, ``+changes`` when tracked files differ from it."""
    out = subprocess.run(["git", "-C", code, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(["git", "-C", code, "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    return (out.stdout.strip() or "?") + ("+changes" if dirty else "")
