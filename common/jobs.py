"""Resumable, shardable jobs: what every driver that fills a run folder with finished tasks shares.

A driver (``eval/run_benchmark.py``, ``eval/benchmark/run_perception.py``, ``baselines/collect.py``,
``transporter/make_dataset.py``) lists its tasks, and this module does the rest:

- :func:`prepare_folder`: a run folder belongs to one configuration (resuming it with another would mix results) and
  to one run at a time (it holds a lock on the folder: two runs appending to one log would duplicate tasks);
- :func:`shard_tasks`: every n-th task from i, so the shards of a job array partition the tasks;
- :class:`JsonlLog`: finished tasks as fsynced JSON lines with a ``key``, each checked against its kind's
  :class:`RecordSchema`; torn, corrupt or malformed lines (a kill mid-write, a damaged disk, a record of the wrong
  shape) moved to a side file, so a rerun skips what is done and reruns the rest; :func:`merge_logs` joins the logs
  of shard folders, refusing a key with two different records;
- :func:`finished_file`: whether a task's output file is done, read back so that a truncated one is redone;
- :class:`Worker` and :func:`run_tasks`: per-process state built once (an env, a detector, a renderer) and one
  call per task, in this process, in spawned worker processes or on the actors of a Ray cluster
  (``common/ray_executor.py``), with a progress bar; a worker process that dies ends the run with
  :class:`WorkerDied` instead of leaving it waiting for that worker's task (on Ray, its task runs again first), one
  that makes no progress for ``stall_timeout`` seconds (stopped, deadlocked) with :class:`WorkerStalled`, and SIGTERM
  or SIGINT with :class:`Interrupted`, the workers stopped in each case and the finished tasks kept.
"""

from __future__ import annotations

import errno
import hashlib
import json
import logging
import multiprocessing as mp
import multiprocessing.connection
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, TypeVar

from articulated_goal.common.executor import (
    DEFAULT_CONNECT_TIMEOUT,
    DEFAULT_STALL_TIMEOUT,
    EXECUTORS,
    POLL_S,
    Interrupted,
    Worker,
    WorkerDied,
    WorkerStalled,
    stalled_message,
)
from articulated_goal.common.progress import progress
from filelock import FileLock, Timeout

logger = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")


LOCK_NAME = ".lock"

# Locks this process holds ((folder, lock file name) -> FileLock): an OS lock belongs to an open file, so it lives
# as long as the process (a kill releases it), and taking one again here reuses it.
_held_locks: dict[tuple[Path, str], FileLock] = {}


def lock_folder(folder: str | Path, shard: tuple[int, int] | None = None) -> Path:
    """Hold ``folder``'s lock until this process ends; refuse (``SystemExit``) a folder another run holds, and a
    path that cannot be a run folder (a file, a read-only place).

    A run folder takes one run at a time (docs/design.md §3.6): two runs appending to one log write every task
    twice. The shards of a job array may share a folder (their tasks are disjoint): shard i of n holds the lock of
    its shard, an unsharded run the folder's lock, and each refuses the folder while a lock it would conflict with
    is held: an unsharded run any shard's, a shard the folder's or one of a shard of another count (``0/2`` and
    ``0/4`` share tasks 0, 4, 8, …). The locks are ``filelock`` locks (``flock`` on POSIX, Windows' own file
    lock there) on hidden files in the folder, so a killed run never leaves a stale lock behind; a guard lock makes
    checking and taking them one step, so that two runs starting at once cannot both pass the checks.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise SystemExit(f"error: {folder} is a file, not a folder; use another --out")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        guard = FileLock(folder / f"{LOCK_NAME}-guard")
        guard.acquire()  # held for the moment it takes to check and take the locks below
    except OSError as exc:
        raise SystemExit(f"error: cannot write the run folder {folder} ({exc.strerror}); use another --out") from None
    try:
        if shard is None:
            for path in folder.glob(f"{LOCK_NAME}-shard-*-of-*"):
                if path.suffix != ".holder" and _held_elsewhere(folder, path.name):
                    raise SystemExit(
                        f"error: {folder} is in use by another run (the shards of a job array); wait "
                        f"for it to finish or use another --out"
                    )
            _take(folder, LOCK_NAME)
        else:
            if _held_elsewhere(folder, LOCK_NAME):
                _refuse(folder, LOCK_NAME)
            prefix = f"{LOCK_NAME}-shard-"
            for path in folder.glob(f"{prefix}*-of-*"):
                other = path.name.rsplit("-of-", 1)[1]
                if path.suffix != ".holder" and other != str(shard[1]) and _held_elsewhere(folder, path.name):
                    raise SystemExit(
                        f"error: {folder} is in use by the shards of a job of {other} shards; shards of "
                        f"{shard[1]} would run some of the same tasks; use another --out"
                    )
            _take(folder, f"{prefix}{shard[0]}-of-{shard[1]}")
    finally:
        guard.release()
    return folder


def _held_elsewhere(folder: Path, name: str) -> bool:
    """Whether another process holds the lock ``name`` of ``folder`` (a probe: taken and at once released)."""
    if (folder.resolve(), name) in _held_locks:
        return False
    probe = FileLock(folder / name)
    try:
        probe.acquire(timeout=0)
    except Timeout:
        return True
    probe.release()
    return False


def _refuse(folder: Path, name: str) -> None:
    """Refuse (``SystemExit``) ``folder``, naming the process that holds its lock ``name``."""
    holder = folder / f"{name}.holder"
    named = holder.read_text().strip() if holder.exists() else ""
    raise SystemExit(
        f"error: {folder} is in use by another run ({named or 'another process'}); wait for it to "
        f"finish or use another --out"
    )


def _take(folder: Path, name: str) -> None:
    """Hold the lock ``name`` of ``folder`` until this process ends (refused, naming its holder, if another does)."""
    key = (folder.resolve(), name)
    if key in _held_locks:
        return
    lock = FileLock(folder / name)
    try:
        lock.acquire(timeout=0)
    except Timeout:
        _refuse(folder, name)
    holder = folder / f"{name}.holder"  # what a refused run names: a note, so written without fsync
    try:
        holder.write_text(f"pid {os.getpid()}\n")
    except OSError as exc:
        lock.release()
        raise SystemExit(f"error: cannot write {holder} ({exc.strerror or exc})") from None
    _held_locks[key] = lock


# A field's kind in a RecordSchema: a JSON type (bool is not an int, a float is any number but a bool), or a tuple
# of them (``(float, None)``: a number or null).
Kind = type | None | tuple


def _has_kind(value: Any, kind: Kind) -> bool:
    if isinstance(kind, tuple):
        return any(_has_kind(value, k) for k in kind)
    if kind is None:
        return value is None
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, kind)


_KIND_NAMES: dict[type | None, str] = {
    None: "null",
    bool: "true/false",
    int: "an integer",
    float: "a number",
    str: "a string",
    list: "a list",
    dict: "an object",
}


def _kind_name(kind: Kind) -> str:
    if isinstance(kind, tuple):
        return " or ".join(_kind_name(k) for k in kind)
    return _KIND_NAMES[kind]


@dataclass(frozen=True)
class RecordSchema:
    """What each record of one kind of log holds: the ``required`` fields and the kinds of the ``optional`` ones that
    are present (other fields are free). Every record has a string ``key`` and, when present (records written before
    it was added have none), the string ``config_digest`` that :class:`JsonlLog` adds. A line of a log that does not
    fit is not a record of it: it is set aside like a torn line, and never counted."""

    kind: str  # what a record is, in messages: "episode record"
    required: Mapping[str, Kind] = field(default_factory=dict)
    optional: Mapping[str, Kind] = field(default_factory=dict)

    def problem(self, record: Any) -> str | None:
        """Why ``record`` (a parsed JSON line) is not one of these records, or None."""
        if not isinstance(record, dict):
            return f"a JSON {type(record).__name__}, not an object"
        for name, kind in {"key": str, **self.required}.items():
            if name not in record:
                return f"no {name!r} field"
            if not _has_kind(record[name], kind):
                return f"{name!r} is {record[name]!r:.40}, not {_kind_name(kind)}"
        for name, kind in {"config_digest": str, **self.optional}.items():
            if name in record and not _has_kind(record[name], kind):
                return f"{name!r} is {record[name]!r:.40}, not {_kind_name(kind)}"
        return None


RECORD = RecordSchema("record")  # any log's records: a string key (and config digest)


def prepare_folder(
    folder: str | Path,
    config: dict,
    keys: Sequence[str] | None = None,
    name: str = "config.json",
    shard: tuple[int, int] | None = None,
    log: str | None = None,
    schema: RecordSchema = RECORD,
) -> Path:
    """Lock ``folder`` for this run or ``shard`` (:func:`lock_folder`) and record ``config`` in it; refuse
    (``SystemExit``) a folder that holds results of another configuration (:func:`check_config`)."""
    folder = lock_folder(folder, shard)
    check_config(folder, config, keys, name, log, schema)
    try:
        write_atomic(folder / name, json.dumps(config, indent=1).encode())
    except OSError as exc:
        raise SystemExit(f"error: {exc}") from None
    logger.debug(f"{folder / name}: {json.dumps(config, sort_keys=True)}")
    return folder


def config_digest(config: dict, keys: Sequence[str] | None = None) -> str:
    """A short digest of the entries ``keys`` (None: all) of ``config``: what each record of a :class:`JsonlLog`
    carries, so that the records pin their configuration even when ``config.json`` is lost."""
    pinned = {k: config.get(k) for k in (sorted(config) if keys is None else keys)}
    return hashlib.sha256(json.dumps(pinned, sort_keys=True).encode()).hexdigest()[:16]


def read_config(path: Path) -> dict:
    """The JSON object in ``path``; ``ValueError`` naming the file when it is not one (garbled, or a list)."""
    try:
        config = json.loads(path.read_bytes())
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError
        raise ValueError(f"{path} is not valid JSON ({exc})") from None
    if not isinstance(config, dict):
        raise ValueError(f"{path} holds a JSON {type(config).__name__}, not an object")
    return config


def check_config(
    folder: Path,
    config: dict,
    keys: Sequence[str] | None = None,
    name: str = "config.json",
    log: str | None = None,
    schema: RecordSchema = RECORD,
) -> None:
    """Refuse (``SystemExit``) ``folder`` if it holds results of a configuration other than ``config``.

    ``keys``: the entries that must agree with the recorded ones (None: all of them); the others (which categories,
    how many episodes) may change between runs, and the file then records the latest. A folder with no results yet
    (nothing but its config, empty files and hidden files: a run that failed before its first task) takes a new
    configuration, so correcting a bad command needs no new folder. ``log``: the folder's :class:`JsonlLog`, whose
    records carry the :func:`config_digest` of ``keys`` (records written before they did are not checked), so a
    folder whose config file was deleted still refuses another configuration; ``schema``: its records'.
    """
    path = folder / name
    if path.exists() and _holds_results(folder, name):
        try:
            old = read_config(path)
        except ValueError as exc:
            raise SystemExit(f"error: {exc}; repair or delete it, or use another --out") from None
        checked = sorted(old.keys() | config.keys()) if keys is None else list(keys)
        if any(old.get(k) != config.get(k) for k in checked):
            recorded = {k: old.get(k) for k in checked}
            raise SystemExit(
                f"error: {folder} holds a run with a different configuration ({recorded}); use another --out"
            )
    if log is not None:
        digest = config_digest(config, keys)
        other = next(
            (r for r in JsonlLog(folder / log, schema=schema).records() if r.get("config_digest", digest) != digest),
            None,
        )
        if other is not None:
            raise SystemExit(
                f"error: {folder / log} holds records of another configuration ({other['key']!r} has "
                f"config digest {other['config_digest']}, this run {digest}); use another --out"
            )


def write_atomic(path: Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` at once (a hidden temporary file, fsynced, renamed over it). On any failure (a
    full disk, a read-only place, an interrupt) the temporary file is removed and ``path`` is left as it was; an
    ``OSError`` says which file could not be written and why, in one line."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(path)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            reason = exc.strerror or os.strerror(exc.errno or errno.EIO)
            error = OSError(f"cannot write {path} ({reason})")  # str() without the "[Errno N]" prefix
            error.errno = exc.errno
            raise error from None
        raise


def _holds_results(folder: Path, config_name: str) -> bool:
    """Whether ``folder`` holds any non-empty, non-hidden file besides its config (at any depth)."""
    for path in folder.rglob("*"):
        rel = path.relative_to(folder)
        if any(part.startswith(".") for part in rel.parts) or str(rel) == config_name:
            continue
        if path.is_file() and path.stat().st_size > 0:
            return True
    return False


def shard_tasks(tasks: Sequence[T], shard: tuple[int, int] | None) -> list[T]:
    """Tasks i, i+n, i+2n, … of ``shard = (i, n)`` (all tasks for None): the n shards partition the tasks."""
    if shard is None:
        return list(tasks)
    i, n = shard
    return list(tasks[i::n])


def finished_file(path: Path, read: Callable[[Path], Any]) -> bool:
    """Whether ``path`` holds a finished task's output: it exists and ``read(path)`` accepts it. A truncated or
    garbled file (a full disk, a copy cut short), for which ``read`` raises ``ValueError``, is reported and done
    again, not counted as done (drivers write files atomically, so this is never a live writer's file)."""
    if not path.exists():
        return False
    try:
        read(path)
    except ValueError as exc:
        logger.warning(f"regenerating {path}: {exc}")
        return False
    return True


def _jsonl_lines(data: bytes, schema: RecordSchema) -> list[tuple[int, bytes, dict | None, str | None]]:
    """(line number, bytes, record, problem) of each non-blank line; the record is None, and the problem says why,
    unless the line is a JSON object that fits ``schema``."""
    lines: list[tuple[int, bytes, dict | None, str | None]] = []
    for k, line in enumerate(data.split(b"\n"), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except ValueError:  # JSONDecodeError, UnicodeDecodeError
            lines.append((k, line, None, "not JSON"))
            continue
        problem = schema.problem(record)
        lines.append((k, line, None if problem else record, problem))
    return lines


def read_jsonl(path: str | Path, schema: RecordSchema = RECORD) -> list[dict]:
    """The records of a JSON-lines file (none if it does not exist), each checked against ``schema``. A torn, corrupt
    or malformed last line (a kill mid-write) is ignored; such a line before it raises ``ValueError`` naming it.
    :class:`JsonlLog` quarantines either kind before the next append."""
    path = Path(path)
    if not path.exists():
        return []
    lines = _jsonl_lines(path.read_bytes(), schema)
    bad = [(k, problem) for k, _, record, problem in lines[:-1] if record is None]
    if bad:
        raise ValueError(
            f"{path}: line {bad[0][0]} is not {_article(schema.kind)} ({bad[0][1]}; the next run into "
            f"this folder moves such lines to {path.name}.corrupt)"
        )
    return [record for _, _, record, _ in lines if record is not None]


def _article(kind: str) -> str:
    return ("an " if kind[:1] in "aeiou" else "a ") + kind


class JsonlLog:
    """The log of finished tasks of a run folder: one JSON record per line, each with a unique ``key``.

    ``records`` and ``keys`` skip lines that are not records of ``schema`` (a torn line of a killed run, a corrupt
    one anywhere in the file, a JSON object of another shape), so their tasks run again. ``with JsonlLog(path) as
    log: log.append(record)`` first moves such lines to ``<path>.corrupt`` (the bytes are kept; every good line stays,
    in order), so appended records start on a fresh line after valid ones, and makes every record durable (flush +
    fsync) before the next task starts; a record that does not fit ``schema`` is a ``ValueError`` before it is
    written. With ``config_digest`` (:func:`config_digest`), every appended record carries it, as ``config_digest``.
    """

    def __init__(self, path: str | Path, config_digest: str | None = None, schema: RecordSchema = RECORD) -> None:
        self.path = Path(path)
        self.config_digest = config_digest
        self.schema = schema
        self._file: IO[str] | None = None  # open inside ``with log:``

    def records(self) -> list[dict]:
        if not self.path.exists():
            return []
        return [record for _, _, record, _ in _jsonl_lines(self.path.read_bytes(), self.schema) if record is not None]

    def keys(self) -> set[str]:
        """Keys of the finished tasks."""
        return {r["key"] for r in self.records()}

    def __enter__(self) -> JsonlLog:
        self._quarantine_bad_lines()
        self._file = open(self.path, "a")
        return self

    def __exit__(self, *exc: Any) -> None:
        assert self._file is not None  # __enter__ opened it
        self._file.close()
        self._file = None

    def append(self, record: dict) -> None:
        if self.config_digest is not None:
            record = {**record, "config_digest": self.config_digest}
        problem = self.schema.problem(record)
        if problem:
            raise ValueError(
                f"{self.path}: refusing to write {_article(self.schema.kind)} that does not fit its schema ({problem})"
            )
        if self._file is None:
            raise RuntimeError(f"{self.path}: append() outside `with log:`, which opens the file")
        try:
            self._file.write(json.dumps(record) + "\n")
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:  # a full disk mid-run: a torn line at most, set aside by the next run
            raise SystemExit(
                f"error: cannot write {self.path} ({exc.strerror or exc}); the records before it are "
                f"kept and the same command resumes once it can be written"
            ) from None

    @property
    def quarantine_path(self) -> Path:
        return self.path.with_name(self.path.name + ".corrupt")

    def _quarantine_bad_lines(self) -> None:
        """Move the lines that are not JSON records to the side file (saved first), keeping the good ones."""
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        lines = _jsonl_lines(data, self.schema)
        bad = [(k, line) for k, line, record, _ in lines if record is None]
        if not bad:
            if data and not data.endswith(b"\n"):  # a good last record: keep it, on a line of its own
                with open(self.path, "ab") as f:
                    f.write(b"\n")
            return
        with open(self.quarantine_path, "ab") as side:
            side.write(b"".join(line + b"\n" for _, line in bad))
            side.flush()
            os.fsync(side.fileno())
        write_atomic(self.path, b"".join(line + b"\n" for _, line, record, _ in lines if record is not None))
        numbers = ", ".join(str(k) for k, _ in bad)
        logger.warning(
            f"{self.path}: moved {len(bad)} torn, corrupt or malformed line(s) (line {numbers}) to "
            f"{self.quarantine_path}"
        )


def merge_logs(
    sources: Iterable[str | Path],
    dest: str | Path,
    sort_key: Callable[[dict], Any],
    schema: RecordSchema = RECORD,
    check: Callable[[list[dict]], None] | None = None,
) -> list[dict]:
    """Write the records of several logs (the shards of one job) and those already in ``dest`` to ``dest``, each
    key once, sorted; returns them. A line that is not a record of ``schema`` before a log's last is a
    ``ValueError`` naming it (:func:`read_jsonl`); ``check(records)`` may refuse the merged records (raising) before
    ``dest`` is written.

    A key may come more than once only with the same record (a merge repeated, a log named twice); two different
    records of one key (runs that overlap, or two runs into one folder) raise ``ValueError`` naming both logs, before
    ``dest`` is touched.
    """
    dest = Path(dest)
    records: dict[str, tuple[dict, Path]] = {}
    for source in [*map(Path, sources), dest]:
        for r in read_jsonl(source, schema):
            first = records.setdefault(r["key"], (r, source))
            if first[0] != r:
                raise ValueError(
                    f"{r['key']!r} has two different records, in {first[1]} and {source}: these are "
                    f"not the disjoint shards of one job"
                )
    ordered = sorted((r for r, _ in records.values()), key=sort_key)
    if check is not None:
        check(ordered)
    write_atomic(dest, "".join(json.dumps(r) + "\n" for r in ordered).encode())
    return ordered


# The worker of this process, when it is one of run_tasks' pool processes, and the queue on which it tells the
# parent what it is busy with: a pool initializer has nowhere else to leave them for the tasks that follow.
_pool_worker: Worker | None = None
_pool_heartbeat: Any = None  # the pool's heartbeat queue (a multiprocessing queue), set with _pool_worker

SETUP = "setup"  # what a pool worker is busy with before its first task


def _start_pool_worker(worker: Worker, heartbeat) -> None:
    global _pool_worker, _pool_heartbeat
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group: the parent stops us
    _pool_heartbeat = heartbeat
    heartbeat.put((os.getpid(), SETUP, time.time()))
    worker.setup()
    _pool_worker = worker


def _run_pool_task(index: int, task):
    assert _pool_worker is not None  # the pool's initializer, _start_pool_worker, set it
    _pool_heartbeat.put((os.getpid(), index, time.time()))
    try:
        return _pool_worker(task)
    finally:
        _pool_heartbeat.put((os.getpid(), None, time.time()))  # idle until its next task


def check_executor(executor: str, address: str | None = None) -> None:
    """Refuse (``ValueError``, one line) an unknown executor, an address for the local one, and the ray executor
    when Ray is not installed (the message names the extra): before a run touches its folder."""
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    if address is not None and executor != "ray":
        raise ValueError(f"an address ({address}) is a Ray cluster's: it needs the ray executor")
    if executor == "ray":
        from articulated_goal.common.ray_executor import import_ray

        import_ray()


def join_cluster(executor: str, address: str | None, timeout: float = DEFAULT_CONNECT_TIMEOUT) -> None:
    """Join the Ray cluster at ``address`` now, giving up after ``timeout`` seconds (``ValueError``, one line), so
    that a wrong address fails before a driver writes its run folder; :func:`run_tasks` then uses that connection.
    Nothing to do for the local executor or a cluster of this machine alone (started by ``run_tasks``)."""
    if executor == "ray" and address is not None:
        from articulated_goal.common.ray_executor import connect

        connect(address, timeout=timeout)


@contextmanager
def _signals_stop_the_run(unit: str) -> Iterator[None]:
    """While a run goes on, SIGTERM and SIGINT raise :class:`Interrupted` in this thread (the main one), so that the
    run's ``finally`` stops its workers; further signals are ignored while it does. Elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame) -> None:
        for name in (signal.SIGINT, signal.SIGTERM):
            signal.signal(name, signal.SIG_IGN)
        raise Interrupted(signal.Signals(signum).name, unit)

    saved = {name: signal.signal(name, stop) for name in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for name, handler in saved.items():
            signal.signal(name, handler)


def run_tasks(
    worker: Worker[T, R],
    tasks: Sequence[T],
    workers: int = 1,
    unit: str = "task",
    postfix: Callable[[R], dict] | None = None,
    executor: str = "local",
    address: str | None = None,
    stall_timeout: float = DEFAULT_STALL_TIMEOUT,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT,
) -> Iterator[R]:
    """Yield ``worker(task)`` for every task as it finishes, under a progress bar (``postfix(result)`` shown).

    One worker runs in this process; with ``workers > 1`` (and more than one task) that many spawned processes
    run the tasks, and results come in the order they finish. A worker process that dies raises
    :class:`WorkerDied`, one busy with the same task for ``stall_timeout`` seconds :class:`WorkerStalled`, and
    SIGTERM or SIGINT :class:`Interrupted`, each once the results that finished before are yielded (a driver has
    written them, so the same command resumes) and the workers are stopped; a task's exception is raised as it would
    be in this process. ``executor="ray"`` runs them on ``workers`` actors of the Ray cluster at ``address`` (None:
    one of this machine alone; joining gives up after ``connect_timeout`` seconds), where a task lost with its worker
    runs again (``common/ray_executor.py``).
    """
    check_executor(executor, address)
    logger.debug(f"{len(tasks)} {unit} task(s) of {type(worker).__name__} on {workers} {executor} worker(s)")
    with _signals_stop_the_run(unit), progress(total=len(tasks), unit=unit) as bar:
        if executor == "ray":
            from articulated_goal.common.ray_executor import ray_results

            yield from _progress(
                ray_results(worker, tasks, workers, unit, address, stall_timeout, connect_timeout), bar, postfix
            )
        elif workers > 1 and len(tasks) > 1:
            yield from _progress(_pool_results(worker, tasks, workers, unit, stall_timeout), bar, postfix)
        else:
            worker.setup()
            yield from _progress(map(worker, tasks), bar, postfix)


def _pool_results(
    worker: Worker[T, R], tasks: Sequence[T], workers: int, unit: str, stall_timeout: float = DEFAULT_STALL_TIMEOUT
) -> Iterator[R]:
    """``worker(task)`` of every task in ``workers`` spawned processes, in the order they finish.

    ``ProcessPoolExecutor`` notices a worker process that ends (``multiprocessing.Pool`` replaces it and waits for
    its task forever); each worker tells this process, on a queue, the task it starts and ends and when, so that one
    that stays on one task for ``stall_timeout`` seconds is found, and so is a pool from which nothing (no result,
    no news) came for that long while tasks are left (a worker stopped between taking a task and announcing it). On
    any early exit (an error, a stall, a signal, a consumer that stops) the workers are stopped, as
    ``Pool.terminate`` did, rather than left to finish the tasks queued for them; at any end, a worker still there
    seconds later (a stopped process ignores SIGTERM and the pool's request to exit) is killed.
    """
    context = mp.get_context("spawn")
    heartbeat = context.SimpleQueue()  # written at once: a Queue's feeder thread stops with a stopped process
    pool = ProcessPoolExecutor(
        workers, mp_context=context, initializer=_start_pool_worker, initargs=(worker, heartbeat)
    )
    busy: dict[int, tuple[int | str | None, float]] = {}  # worker pid -> (task index, SETUP or None: idle; since)
    finished = lost = 0
    try:
        pending = {pool.submit(_run_pool_task, index, task): index for index, task in enumerate(tasks)}
        news = time.time()  # when a result or a worker's news last came
        while pending:
            done, _ = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
            for future in done:
                del pending[future]
                try:
                    result = future.result()
                except BrokenProcessPool:  # every task not finished by then: the results that were are still yielded
                    lost += 1
                    continue
                finished += 1
                yield result
            now = time.time()
            if done or _read_heartbeats(heartbeat, busy, pool):
                news = now
            _raise_if_a_worker_stalled(busy, now, tasks, unit, stall_timeout, finished)
            _raise_if_the_pool_stalled(pending, news, now, tasks, unit, stall_timeout, finished)
    finally:
        _stop_pool(pool, heartbeat, stop_workers=finished < len(tasks))
    if lost:
        raise WorkerDied(
            f"a worker process ended abruptly (killed, out of memory, or its setup failed: see above) "
            f"with {finished} of {len(tasks)} {unit}s finished; they are kept and the same command "
            f"resumes the other {lost}"
        )


def _raise_if_a_worker_stalled(
    busy: dict[int, tuple[int | str | None, float]],
    now: float,
    tasks: Sequence,
    unit: str,
    stall_timeout: float,
    finished: int,
) -> None:
    """:class:`WorkerStalled` when a worker process has been on its setup or on one task for ``stall_timeout``
    seconds (``busy``: pid -> task index, SETUP or None: idle; since)."""
    for pid, (doing, since) in busy.items():
        if doing is not None and now - since > stall_timeout:
            what = (
                f"worker process {pid}, on its setup"
                if isinstance(doing, str)
                # str: SETUP
                else f"worker process {pid}, on {unit} {tasks[doing]!r}"
            )
            raise WorkerStalled(stalled_message(what, since, stall_timeout, unit, finished, len(tasks)))


def _raise_if_the_pool_stalled(
    pending: Mapping[Any, int], news: float, now: float, tasks: Sequence, unit: str, stall_timeout: float, finished: int
) -> None:
    """:class:`WorkerStalled` when tasks are left (``pending``: future -> task index) and nothing, no result and no
    worker's news, came since ``news`` for ``stall_timeout`` seconds."""
    if pending and now - news > stall_timeout:
        left = [repr(tasks[k]) for k in sorted(pending.values())]
        named = ", ".join(left[:3]) + (", …" if len(left) > 3 else "")
        what = f"no worker, with {len(left)} {unit}(s) left ({named}),"
        raise WorkerStalled(stalled_message(what, news, stall_timeout, unit, finished, len(tasks)))


def _stop_pool(pool: ProcessPoolExecutor, heartbeat, stop_workers: bool) -> None:
    """End ``pool`` at any end of :func:`_pool_results`: its workers stopped first when tasks are left unfinished
    (``stop_workers``), idle ones asked to exit, any still there seconds later killed; then the pool's manager thread
    joined and ``heartbeat`` closed."""
    processes = list((pool._processes or {}).values())
    manager = pool._executor_manager_thread
    if stop_workers:
        for process in processes:  # Python 3.14 names this pool.terminate_workers()
            process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)  # idle workers are asked to exit
    _kill_the_left(processes)
    if manager is not None:
        manager.join()  # type: ignore[attr-defined]  # typeshed names it a _ThreadWakeup; it is the Thread
    heartbeat.close()


def _read_heartbeats(heartbeat, busy: dict, pool: ProcessPoolExecutor) -> bool:
    """Take the workers' news off ``heartbeat`` into ``busy``, keeping the live pool processes only (one that died is
    the pool's ``BrokenProcessPool``); whether there was any."""
    news = not heartbeat.empty()
    while not heartbeat.empty():
        pid, doing, since = heartbeat.get()
        busy[pid] = (doing, since)
    alive = set(pool._processes or ())
    for pid in [p for p in busy if p not in alive]:
        del busy[pid]
    return news


STOP_GRACE_S = 5.0  # seconds a worker has to end (on SIGTERM, or asked by the pool) before it is killed


def _kill_the_left(processes: list) -> None:
    """SIGKILL to the processes still there after ``STOP_GRACE_S`` (a stopped or stuck one)."""
    deadline = time.monotonic() + STOP_GRACE_S
    left = list(processes)
    while left and time.monotonic() < deadline:
        ready = multiprocessing.connection.wait([p.sentinel for p in left], timeout=deadline - time.monotonic())
        left = [p for p in left if p.sentinel not in ready]
    for process in left:
        process.kill()


def _progress(results: Iterable[R], bar: progress, postfix: Callable[[R], dict] | None) -> Iterator[R]:
    for result in results:
        yield result
        bar.update(1)
        if postfix is not None:
            bar.set_postfix(**postfix(result))
