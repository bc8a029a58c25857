"""What the suite's command-line tools share: argparse value types, the parser of a console script (with
``--quiet`` and ``--verbose``), the logging it sets up, and hidden former spellings of flags."""

from __future__ import annotations

import argparse
import inspect
import logging
import math
import re
import sys
from collections.abc import Callable
from typing import Any

from articulated_goal.common.executor import DEFAULT_CONNECT_TIMEOUT, DEFAULT_STALL_TIMEOUT, EXECUTORS
from articulated_goal.common.jobs import check_executor, join_cluster
from articulated_goal.common.progress import LOGGER


def parse_shard(text: str) -> tuple[int, int]:
    """``i/n`` → (i, n): run only every n-th task starting at i (job arrays)."""
    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--shard takes i/n, got {text!r}") from exc
    if not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"--shard i/n needs 0 <= i < n, got {text!r}")
    return i, n


# The largest camera side: 3.2 times the resolution study's largest (640x480, eval/studies/resolution_study.py). The
# cameras' buffers grow with the pixels (8000x6000 took 7 GB within 14 s; 100000x100000 failed in SAPIEN with "cannot
# create image" after the run folder was written), so a typo is refused before anything is allocated or written.
MAX_RESOLUTION_SIDE = 2048
MIN_RESOLUTION_SIDE = 16  # smaller, a camera sees too few points of any object to act on


def resolution_fits(resolution: tuple[int, ...]) -> bool:
    """Whether each side of a camera ``resolution`` is from ``MIN_RESOLUTION_SIDE`` to ``MAX_RESOLUTION_SIDE``."""
    return all(MIN_RESOLUTION_SIDE <= side <= MAX_RESOLUTION_SIDE for side in resolution)


def parse_resolution(text: str) -> tuple[int, int]:
    """``WxH`` → (width, height) of a camera that :func:`resolution_fits`."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"a camera resolution looks like 640x480, got {text!r}") from exc
    if min(w, h) < MIN_RESOLUTION_SIDE:
        raise argparse.ArgumentTypeError(
            f"a camera resolution must be at least {MIN_RESOLUTION_SIDE}x{MIN_RESOLUTION_SIDE}, got {text!r}"
        )
    if not resolution_fits((w, h)):
        raise argparse.ArgumentTypeError(
            f"a camera resolution must be at most {MAX_RESOLUTION_SIDE}x{MAX_RESOLUTION_SIDE}, got {text!r}"
        )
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


def parse_device(text: str) -> str:
    """``cpu``, ``cuda`` or ``cuda:N``: a torch device this machine has, else one line naming what it has."""
    if not re.fullmatch(r"cpu|cuda(:\d+)?", text):
        raise argparse.ArgumentTypeError(f"a device is cpu, cuda or cuda:N, got {text!r}")
    if text.startswith("cuda"):
        import torch

        have = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if have == 0:
            raise argparse.ArgumentTypeError(
                f"{text!r}: no CUDA device on this machine (torch {torch.__version__}); use cpu"
            )
        if ":" in text and int(text.split(":")[1]) >= have:
            raise argparse.ArgumentTypeError(
                f"{text!r}: this machine has {have} CUDA device(s), cuda:0 to cuda:{have - 1}"
            )
    return text


def add_device_argument(
    p: argparse.ArgumentParser,
    default: str = "cuda if this machine has a GPU, else cpu; under torchrun each process its LOCAL_RANK's GPU",
) -> None:
    """``--device`` of a trainer: where the model trains (``args.device``; None: the trainer's ``default``)."""
    p.add_argument(
        "--device", type=parse_device, metavar="cpu|cuda|cuda:N", help=f"where to train (default: {default})"
    )


positive_int = count()  # the usual count (episodes per category, workers, points, ...)
STEPS = count(high=10**9)  # optimizer or env steps: long runs count further


def seconds(high: float) -> Callable[[str], float]:
    """An argparse type for a duration in seconds, above 0 and at most ``high`` (a timeout of 0 or of years is a
    typo), as one line."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(
                f"expected seconds, a number above 0 and at most {high:g}, got {text!r}"
            ) from exc
        if not (math.isfinite(value) and 0 < value <= high):
            raise argparse.ArgumentTypeError(f"must be seconds above 0 and at most {high:g}, got {text}")
        return value

    parse.__name__ = f"seconds up to {high:g}"
    return parse


MAX_TIMEOUT_S = 7 * 24 * 3600.0  # a week: longer than any task or any wait for a cluster


def parse_list(text: str) -> list[str]:
    """``a,b`` → ["a", "b"] (spaces around names dropped; an empty name is an error, not skipped)."""
    names = [v.strip() for v in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"a comma-separated list of names, got {text!r}")
    return names


class _ConsoleHandler(logging.Handler):
    """Information to stdout (where ``print`` put it), warnings and errors to stderr as ``warning: ...``, debug lines
    as ``debug: <module>: ...``; the streams are looked up at each record, so a redirected ``sys.stdout`` is used."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = record.getMessage()
            if record.levelno >= logging.WARNING:
                stream, text = sys.stderr, f"{record.levelname.lower()}: {text}"
            elif record.levelno < logging.INFO:
                stream, text = sys.stderr, f"debug: {record.name}: {text}"
            else:
                stream = sys.stdout
            stream.write(text + "\n")
            stream.flush()
        except Exception:
            self.handleError(record)


def setup_logging(level: int = logging.INFO) -> None:
    """Route the suite's loggers to the console at ``level`` (once per process; a second call sets the level). The
    progress bars (``common.progress``) follow it: off below INFO."""
    for name in (LOGGER, "__main__"):  # "__main__": a tool run as ``python eval/<tool>.py`` in a checkout
        logger = logging.getLogger(name)
        if not any(isinstance(h, _ConsoleHandler) for h in logger.handlers):
            logger.addHandler(_ConsoleHandler())
            logger.propagate = False
        logger.setLevel(level)


class CommandParser(argparse.ArgumentParser):
    """The parser of a console script: parsing sets up logging from ``--quiet`` / ``--verbose``. ``options`` holds
    the action of each option string ``add_argument`` added, for :func:`old_spelling`; ``required_spelt`` the
    required options that a former spelling may stand for, checked after parsing (argparse's own ``required``
    would demand today's spelling)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.options: dict[str, argparse.Action] = {}  # before argparse's __init__ adds --help
        self.required_spelt: list[argparse.Action] = []
        super().__init__(*args, **kwargs)

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        action = super().add_argument(*args, **kwargs)
        self.options.update(dict.fromkeys(action.option_strings, action))
        return action

    def parse_known_args(self, args=None, namespace=None):
        parsed, rest = super().parse_known_args(args, namespace)
        missing = [a.option_strings[0] for a in self.required_spelt if getattr(parsed, a.dest, None) is None]
        if missing:
            self.error(f"the following arguments are required: {', '.join(missing)}")
        setup_logging({-1: logging.WARNING, 0: logging.INFO, 1: logging.DEBUG}[getattr(parsed, "verbosity", 0)])
        return parsed, rest


def command_parser(doc: str, command: str) -> CommandParser:
    """The parser of the console script ``command`` (setup.cfg): its name in the usage line, the docstring's first
    paragraph before the options and the rest of it (examples, notes) after them, each once; ``--quiet`` (warnings
    and errors only: no progress bars, no status lines, no result tables on stdout; the files are written as
    always) and ``--verbose`` (debug lines too)."""
    head, _, rest = doc.strip().partition("\n\n")
    parser = CommandParser(
        prog=command, description=head, epilog=rest or None, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    loud = parser.add_mutually_exclusive_group()
    loud.add_argument(
        "--quiet",
        dest="verbosity",
        action="store_const",
        const=-1,
        default=0,
        help="print only warnings and errors (no progress bars, no tables; files are written as always)",
    )
    loud.add_argument("--verbose", dest="verbosity", action="store_const", const=1, help="also print debug lines")
    return parser


def old_spelling(parser: CommandParser, option: str, *spellings: str) -> None:
    """Accept ``spellings`` (the names an option had before the tools shared one vocabulary; kept for one release)
    as ``option``, added to ``parser`` itself before: each an option of the same action class, ``dest``, ``type``,
    ``choices``, ``nargs``, ``const`` and ``metavar`` (argparse's public ``add_argument``), so a command line parses
    alike whichever spelling it uses; hidden from ``--help`` and setting nothing when absent. A required ``option``
    is met by a former spelling too. A spelling that is already an option is argparse's own error."""
    action = parser.options.get(option)
    if action is None:
        raise ValueError(f"{option} is not an option of {parser.prog} (add it with the parser's add_argument first)")
    accepted = inspect.signature(type(action)).parameters  # store_true takes no type, nargs, ...
    same = {
        name: getattr(action, name) for name in ("nargs", "const", "type", "choices", "metavar") if name in accepted
    }
    parser.add_argument(
        *spellings, action=type(action), dest=action.dest, default=argparse.SUPPRESS, help=argparse.SUPPRESS, **same
    )
    if action.required:
        action.required = False  # CommandParser checks it after parsing, whichever spelling met it
        parser.required_spelt.append(action)


def add_camera_resolution_argument(p: CommandParser, help: str, default: tuple[int, int] | None = None) -> None:
    """``--resolution WxH`` (``camera_resolution``; formerly ``--camera-resolution``): the env's camera size."""
    p.add_argument(
        "--resolution", dest="camera_resolution", metavar="WxH", type=parse_resolution, default=default, help=help
    )
    old_spelling(p, "--resolution", "--camera-resolution")


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """``--executor`` and ``--address``: where a job runner tool (``common.jobs.run_tasks``) runs its tasks. Check
    them with :func:`check_executor_arguments` after parsing."""
    p.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="local",
        help="local: this machine's processes; ray: --workers actors of a Ray cluster, results written "
        "here as they come, a task lost with its worker run again (needs the ray extra; default: "
        "%(default)s)",
    )
    p.add_argument(
        "--address",
        metavar="HOST:PORT",
        help="the Ray cluster to join (HOST:6379 of its `ray start --head`, or auto); default: a cluster "
        "of this machine alone, started for the run",
    )
    p.add_argument(
        "--connect-timeout",
        type=seconds(MAX_TIMEOUT_S),
        default=DEFAULT_CONNECT_TIMEOUT,
        metavar="S",
        help="give up joining the Ray cluster at --address after S seconds, before anything is written "
        "(default: %(default)g)",
    )
    p.add_argument(
        "--stall-timeout",
        type=seconds(MAX_TIMEOUT_S),
        default=DEFAULT_STALL_TIMEOUT,
        metavar="S",
        help="end the run when a worker spends S seconds on one task or its setup (a stopped or stuck "
        "process), keeping the finished ones (default: %(default)g)",
    )


def check_executor_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse, as one line, ``--address`` without ``--executor ray`` and ``--executor ray`` without Ray installed;
    join the cluster at ``--address`` (``--connect-timeout``), so that one that does not answer is one line before
    anything is written."""
    try:
        check_executor(args.executor, args.address)
        join_cluster(args.executor, args.address, args.connect_timeout)
    except ValueError as exc:
        parser.error(str(exc))


def parse_job_arguments(parser: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace:
    """The arguments of a job runner tool's command line ``argv``, its executor checked and joined
    (:func:`check_executor_arguments`)."""
    args = parser.parse_args(argv)
    check_executor_arguments(parser, args)
    return args
