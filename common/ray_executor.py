"""The Ray executor of :func:`common.jobs.run_tasks`: the same tasks on the actors of a Ray cluster.

A job's :class:`~common.executor.Worker` goes to ``workers`` actors (one CPU each); each actor runs ``setup`` before
its first task and then one task at a time, and every result comes back to the driver, which writes it into the run
folder as with the local executor (the same fsynced log, so resume, dedupe and ``--merge`` work unchanged). An actor
that is lost with its task (its process killed, out of memory, its node gone) is replaced and the task runs again on
the new one, at most ``ATTEMPTS`` times in all; a task is given to one actor at a time and its result is taken from
the one attempt that finished, so it is never counted twice. A task's own exception is raised as it would be in
this process.

Without an address Ray starts a cluster of this machine alone, on the loopback address and without its dashboard,
and stops it at the end; with one (``HOST:6379``, or ``auto``) it joins that cluster, giving up after a timeout
(Ray itself retries forever), and a task that runs longer than the stall timeout ends the run (docs/ray.md).
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import TypeVar

from articulated_goal.common.executor import (
    DEFAULT_CONNECT_TIMEOUT,
    DEFAULT_STALL_TIMEOUT,
    POLL_S,
    Worker,
    WorkerDied,
    WorkerStalled,
    stalled_message,
)

T = TypeVar("T")
R = TypeVar("R")

RAY_EXTRA = "pip install 'articulated-goal[ray]'"
ATTEMPTS = 3  # a task's tries: a node lost once is rerun, a task that kills every actor it runs on is given up
LOOPBACK = "127.0.0.1"


def import_ray():
    """The ``ray`` module; ``ValueError`` naming the extra that installs it when it is missing."""
    try:
        import ray
    except ImportError:
        raise ValueError(f"the ray executor needs Ray, an optional extra: {RAY_EXTRA}") from None
    return ray


def connect(address: str | None = None, workers: int = 1, timeout: float = DEFAULT_CONNECT_TIMEOUT) -> None:
    """Join the Ray cluster at ``address`` (``ValueError`` when Ray finds none there within ``timeout`` seconds), or
    start one of this machine alone (None): loopback address only, no dashboard, no usage report, at least
    ``workers`` CPUs so that every actor is placed (as the local executor starts ``workers`` processes whatever the
    core count). Ray's own SIGTERM handler (``sys.exit``) is undone: ``common.jobs.run_tasks`` has its own."""
    ray = import_ray()
    if ray.is_initialized():
        return
    handler = signal.getsignal(signal.SIGTERM)
    if address is not None:
        _join(ray, address, timeout)
    else:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # the local cluster reports nothing to anyone
        with _single_node():
            ray.init(num_cpus=max(os.cpu_count() or 1, workers), include_dashboard=False, _node_ip_address=LOOPBACK)
    if threading.current_thread() is threading.main_thread() and handler is not None:
        signal.signal(signal.SIGTERM, handler)


def _join(ray, address: str, timeout: float) -> None:
    """``ray.init(address=address)`` with an end: Ray retries an address where no cluster answers forever (a
    ``--address 127.0.0.1:1`` run had not ended after 300 s), so a ``HOST:PORT`` is first probed until it accepts a
    connection, and ``ray.init`` then runs in a thread that is abandoned (the command exits) at the deadline."""
    deadline = time.monotonic() + timeout
    give_up = f"cannot join the Ray cluster at {address}: no answer within {timeout:g} s (--connect-timeout)"
    host, colon, port = address.rpartition(":")
    while colon and port.isdigit():
        try:
            socket.create_connection((host, int(port)), timeout=max(0.1, deadline - time.monotonic())).close()
            break
        except OSError as exc:
            if time.monotonic() >= deadline:
                raise ValueError(f"{give_up}; {host}:{port}: {exc.strerror or exc}") from None
            time.sleep(min(0.5, max(0.0, deadline - time.monotonic())))
    failure: list[BaseException] = []

    def init() -> None:
        try:
            ray.init(address=address)
        except BaseException as exc:  # handed to the waiting thread
            failure.append(exc)

    thread = threading.Thread(target=init, name="ray-connect", daemon=True)
    thread.start()
    thread.join(max(0.0, deadline - time.monotonic()))
    if thread.is_alive():
        raise ValueError(give_up)
    if failure:
        if isinstance(failure[0], ConnectionError):  # no cluster there: one line, as other bad arguments
            raise ValueError(f"cannot join the Ray cluster at {address}: {failure[0]}") from None
        raise failure[0]


@contextmanager
def _single_node() -> Iterator[None]:
    """Ray's single-node switch, on while ``ray.init`` starts the local cluster.

    On Linux Ray replaces a loopback ``_node_ip_address`` by this machine's network address (so that other machines
    could join); it keeps the loopback address where its variable ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER`` turns
    clusters off (its default on macOS and Windows). Ray reads the variable at import, so this process's copy is set
    too; the processes ``ray.init`` starts inherit the variable. Both are restored after, so that a later cluster
    joined by address is reached at this machine's network address.
    """
    from ray._private import ray_constants

    saved = ray_constants.ENABLE_RAY_CLUSTER, os.environ.get(ray_constants.ENABLE_RAY_CLUSTERS_ENV_VAR)
    ray_constants.ENABLE_RAY_CLUSTER = False
    os.environ[ray_constants.ENABLE_RAY_CLUSTERS_ENV_VAR] = "0"
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = saved[0]
        if saved[1] is None:
            del os.environ[ray_constants.ENABLE_RAY_CLUSTERS_ENV_VAR]
        else:
            os.environ[ray_constants.ENABLE_RAY_CLUSTERS_ENV_VAR] = saved[1]


class _TaskActor:
    """One job worker in an actor process, read and set up in its first task, so that what fails there (a worker
    this process cannot unpickle, a failed ``setup``) is that task's error rather than a lost actor."""

    def __init__(self, shared: list) -> None:
        self.shared = shared  # [the worker's object reference]: in a list, so that Ray does not resolve it here
        self.worker = None

    def run(self, task):
        if self.worker is None:
            import ray

            worker = ray.get(self.shared[0])
            worker.setup()
            self.worker = worker
        return self.worker(task)


def ray_results(
    worker: Worker[T, R],
    tasks: Sequence[T],
    workers: int,
    unit: str = "task",
    address: str | None = None,
    stall_timeout: float = DEFAULT_STALL_TIMEOUT,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT,
) -> Iterator[R]:
    """``worker(task)`` of every task on ``workers`` Ray actors, in the order they finish (module docstring).

    Uses the cluster this process has joined (:func:`connect`), else joins ``address`` or starts a local one, and
    leaves it at the end (a local one stops). Tasks lost ``ATTEMPTS`` times raise :class:`~common.executor.WorkerDied`
    once the others have finished and been yielded, a task in flight for ``stall_timeout`` seconds
    :class:`~common.executor.WorkerStalled`; any early exit kills the actors.
    """
    if not tasks:
        return
    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        connect(address, workers, connect_timeout)
    try:
        yield from _schedule(ray, worker, tasks, workers, unit, stall_timeout)
    finally:
        if started:
            ray.shutdown()


class _ActorTasks:
    """The actors of one :func:`_schedule` and their tasks: the queue, each task's tries, the tasks in flight (the
    result reference of each -> its actor, the task's index, since when) and those lost ``ATTEMPTS`` times."""

    def __init__(self, ray, worker: Worker, tasks: Sequence) -> None:
        self.ray = ray
        self.actor_class = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(_TaskActor)
        self.shared = ray.put(worker)  # sent once, not once per actor
        self.tasks = tasks
        self.queue = deque(range(len(tasks)))
        self.tries = [0] * len(tasks)
        self.running: dict = {}
        self.actors: list = []
        self.lost: list[int] = []

    def start_actor_with_task(self) -> None:
        actor = self.actor_class.remote([self.shared])
        self.actors.append(actor)
        self.give_next_task(actor)

    def give_next_task(self, actor) -> None:
        index = self.queue.popleft()
        self.tries[index] += 1
        self.running[actor.run.remote(self.tasks[index])] = (actor, index, time.time())

    def replace_lost(self, actor, index: int) -> None:
        """``actor``'s process or node is gone with task ``index``: the task goes back first in the queue unless it
        has had its ``ATTEMPTS`` tries, and a new actor takes the queue's next task."""
        self.ray.kill(actor)  # an actor only unreachable for now must not come back and finish it too
        if self.tries[index] < ATTEMPTS:
            self.queue.appendleft(index)
        else:
            self.lost.append(index)
        if self.queue:
            self.start_actor_with_task()

    def raise_if_stalled(self, unit: str, stall_timeout: float, finished: int) -> None:
        """:class:`~common.executor.WorkerStalled` when the oldest task in flight has run ``stall_timeout`` seconds."""
        _, index, since = min(self.running.values(), key=lambda value: value[2])
        if time.time() - since > stall_timeout:
            raise WorkerStalled(
                stalled_message(
                    f"the Ray worker on {unit} {self.tasks[index]!r}",
                    since,
                    stall_timeout,
                    unit,
                    finished,
                    len(self.tasks),
                )
            )

    def kill_all(self) -> None:
        for actor in self.actors:
            self.ray.kill(actor)


def _schedule(ray, worker: Worker, tasks: Sequence, workers: int, unit: str, stall_timeout: float) -> Iterator:
    from ray.exceptions import ObjectLostError, RayActorError, RayTaskError

    pool = _ActorTasks(ray, worker, tasks)
    try:
        for _ in range(min(workers, len(tasks))):
            pool.start_actor_with_task()
        finished = 0
        while pool.running:
            ready, _ = ray.wait(list(pool.running), num_returns=1, timeout=POLL_S)  # a timeout: signals get in
            if not ready:
                pool.raise_if_stalled(unit, stall_timeout, finished)
                continue
            ref = ready[0]
            actor, index, _ = pool.running.pop(ref)
            try:
                result = ray.get(ref)
            except RayTaskError as exc:  # the task's own error, not a lost worker
                raise exc.cause from exc
            except (RayActorError, ObjectLostError):  # the actor's process or node is gone, with this task
                pool.replace_lost(actor, index)
                continue
            finished += 1
            yield result
            if pool.queue:
                pool.give_next_task(actor)
    finally:
        pool.kill_all()
    if pool.lost:
        raise WorkerDied(
            f"{len(pool.lost)} {unit}(s) lost their Ray worker {ATTEMPTS} times (killed, out of memory, or a "
            f"node gone: see above) with {len(tasks) - len(pool.lost)} of {len(tasks)} finished; the finished "
            f"ones are kept and the same command resumes the others"
        )
