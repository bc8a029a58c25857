"""What an executor of :func:`common.jobs.run_tasks` runs and raises: the :class:`Worker` of a job, the errors that
end a run (a worker that died or stalled, a signal) and the settings both executors share (this machine's processes in
``common/jobs.py``, a Ray cluster's actors in ``common/ray_executor.py``)."""

from __future__ import annotations

import time
from typing import Generic, TypeVar

T = TypeVar("T")
R = TypeVar("R")


class Worker(Generic[T, R]):
    """The per-process part of a job: ``setup`` builds what is expensive once, then each call runs one task.

    Subclasses hold their settings as plain (picklable) attributes: the object is sent to every worker process
    before ``setup`` runs there.
    """

    def setup(self) -> None:
        """Build the process's state (envs, models, renderers); runs once per process, before the first task."""

    def __call__(self, task: T) -> R:
        raise NotImplementedError


class WorkerDied(RuntimeError):
    """A worker process of :func:`run_tasks` ended while tasks were left (killed, out of memory, a failed setup)."""


class WorkerStalled(WorkerDied):
    """A worker of :func:`run_tasks` made no progress on one task (or its setup) for ``stall_timeout`` seconds: a
    process stopped (SIGSTOP), deadlocked or swapping; the run ends as for a dead worker, rather than wait forever."""


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGINT reached a :func:`run_tasks` run: its workers are stopped and the finished tasks kept. A
    ``KeyboardInterrupt``, so that no ``except Exception`` of a task swallows it."""

    def __init__(self, signal_name: str, unit: str) -> None:
        super().__init__(
            f"stopped by {signal_name}: the finished {unit}s are kept; the same command resumes the others"
        )


EXECUTORS = ("local", "ray")  # where run_tasks runs the tasks: this machine's processes, or a Ray cluster
# Seconds a worker may spend on one task (its setup included) before the run ends with WorkerStalled: 20 times the
# slowest category's mean episode on a loaded 2-core machine (90 s, docs/results.md), so only a stuck worker hits it.
DEFAULT_STALL_TIMEOUT = 1800.0
DEFAULT_CONNECT_TIMEOUT = 60.0  # seconds to reach a Ray cluster at --address before giving up (docs/ray.md)
POLL_S = 1.0  # how often a waiting run looks at its workers' progress (and lets a signal in)


def stalled_message(what: str, since: float, stall_timeout: float, unit: str, finished: int, total: int) -> str:
    """The one line of :class:`WorkerStalled`: which worker and task, since when, and what is kept."""
    return (
        f"{what} made no progress since {time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(since))} "
        f"({time.time() - since:.0f} s, more than the stall timeout of {stall_timeout:g} s) with {finished} of "
        f"{total} {unit}s finished; it is stopped, the finished ones are kept and the same command resumes the "
        f"others"
    )
