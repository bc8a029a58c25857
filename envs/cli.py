"""argparse value types shared by the suite's command-line tools."""
from __future__ import annotations

import argparse


def parse_shard(text: str) -> tuple[int, int]:
    """``i/n`` → (i, n): run only every n-th task starting at i (job arrays)."""
    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--shard takes i/n, got {text!r}") from exc
    if not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"--shard i/n needs 0 <= i < n, got {text!r}")
    return i, n


def parse_resolution(text: str) -> tuple[int, int]:
    """``WxH`` → (width, height) of a camera."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"a camera resolution looks like 640x480, got {text!r}") from exc
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"a camera resolution must be at least 16x16, got {text!r}")
    return w, h


def positive_int(text: str) -> int:
    """A count that must be at least 1 (episodes per category, workers): 0 or -2 is a typo, never a request."""
    try:
        value = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from exc
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def parse_list(text: str) -> list[str]:
    """``a,b`` → ["a", "b"] (spaces around names dropped; an empty name is an error, not skipped)."""
    names = [v.strip() for v in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"a comma-separated list of names, got {text!r}")
    return names
