"""argparse value types shared by the suite's command-line tools."""
from __future__ import annotations

import argparse
from typing import Callable

from articulated_goal.common.jobs import EXECUTORS, check_executor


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


MAX_COUNT = 10**6  # beyond any count the suite takes: 1e12 episodes is a typo that would only run out of memory


def count(low: int = 1, high: int = MAX_COUNT) -> Callable[[str], int]:
    """An argparse type for a count from ``low`` to ``high``: 0 or -1 where a positive count goes is a typo, never a
    request for a default, and a count no run could finish is refused too, each as one line."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"expected an integer from {low} to {high:,}, got {text!r}") from exc
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be an integer from {low} to {high:,}, got {value:,}")
        return value
    parse.__name__ = f"count from {low} to {high}"  # what argparse names in its own messages
    return parse


positive_int = count()  # the usual count (episodes per category, workers, points, ...)
STEPS = count(high=10**9)  # optimizer or env steps: long runs count further


def parse_list(text: str) -> list[str]:
    """``a,b`` → ["a", "b"] (spaces around names dropped; an empty name is an error, not skipped)."""
    names = [v.strip() for v in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"a comma-separated list of names, got {text!r}")
    return names


def command_parser(doc: str, command: str) -> argparse.ArgumentParser:
    """The parser of the console script ``command`` (setup.cfg): its name in the usage line, the docstring's first
    paragraph before the options and the rest of it (examples, notes) after them, each once."""
    head, _, rest = doc.strip().partition("\n\n")
    return argparse.ArgumentParser(prog=command, description=head, epilog=rest or None,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)


def old_spelling(parser: argparse.ArgumentParser, option: str, *spellings: str) -> None:
    """Accept ``spellings`` (the names an option had before the tools shared one vocabulary; kept for one release)
    as ``option`` itself: the same action, so types, choices and ``required`` hold, and hidden from ``--help``."""
    action = parser._option_string_actions[option]
    for spelling in spellings:
        if spelling in parser._option_string_actions:
            raise ValueError(f"{spelling} is already an option of {parser.prog}")
        parser._option_string_actions[spelling] = action


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """``--executor`` and ``--address``: where a job runner tool (``common.jobs.run_tasks``) runs its tasks. Check
    them with :func:`check_executor_arguments` after parsing."""
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="local: this machine's processes; ray: --workers actors of a Ray cluster, results written "
                        "here as they come, a task lost with its worker run again (needs the ray extra; default: "
                        "%(default)s)")
    p.add_argument("--address", metavar="HOST:PORT",
                   help="the Ray cluster to join (HOST:6379 of its `ray start --head`, or auto); default: a cluster "
                        "of this machine alone, started for the run")


def check_executor_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse, as one line, ``--address`` without ``--executor ray`` and ``--executor ray`` without Ray installed."""
    try:
        check_executor(args.executor, args.address)
    except ValueError as exc:
        parser.error(str(exc))


def add_point_source_argument(p: argparse.ArgumentParser) -> None:
    """``--point-source``: the env's ``point_source`` (``render``, the default, or ``mesh``; docs/design.md §3.13)."""
    from articulated_goal.envs.task import POINT_SOURCES  # the env's own list (imports SAPIEN: only where envs run)
    p.add_argument("--point-source", choices=POINT_SOURCES, default="render",
                   help="where observation clouds come from: render (the three depth cameras) or mesh (the visual "
                        "meshes' samples the cameras see, several times cheaper; envs/mesh_points.py) (default: "
                        "%(default)s)")
