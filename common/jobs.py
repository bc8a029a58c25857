"""Resumable, shardable jobs: what every driver that fills a run folder with finished tasks shares.

A driver (``eval/run_benchmark.py``, ``eval/run_perception.py``, ``baselines/collect.py``,
``transporter/make_dataset.py``) lists its tasks, and this module does the rest:

- :func:`prepare_folder`: a run folder belongs to one configuration; resuming it with another would mix results;
- :func:`shard_tasks`: every n-th task from i, so the shards of a job array partition the tasks;
- :class:`JsonlLog`: finished tasks as fsynced JSON lines with a ``key``, a torn last line (a kill mid-write)
  dropped, so a rerun skips what is done and reruns the rest; :func:`merge_logs` joins the logs of shard folders;
- :class:`Worker` and :func:`run_tasks`: per-process state built once (an env, a detector, a renderer) and one
  call per task, in this process or in spawned worker processes, with a progress bar.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
from pathlib import Path
from typing import Any, Callable, Generic, Iterable, Iterator, Sequence, TypeVar

from tqdm import tqdm

T = TypeVar("T")
R = TypeVar("R")


def prepare_folder(folder: str | Path, config: dict, keys: Sequence[str] | None = None,
                   name: str = "config.json") -> Path:
    """Create ``folder`` and record ``config`` in it; refuse (``SystemExit``) a folder of another configuration.

    ``keys``: the entries that must agree with the recorded ones (None: all of them); the others (which categories,
    how many episodes) may grow between runs, and the file then records the latest.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    if path.exists():
        old = json.loads(path.read_text())
        checked = sorted(old.keys() | config.keys()) if keys is None else list(keys)
        if any(old.get(k) != config.get(k) for k in checked):
            recorded = {k: old.get(k) for k in checked}
            raise SystemExit(f"{folder} holds a run with a different configuration ({recorded}); use another --out")
    tmp = path.with_name(f".{name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(config, indent=1))
    tmp.replace(path)
    return folder


def shard_tasks(tasks: Sequence[T], shard: tuple[int, int] | None) -> list[T]:
    """Tasks i, i+n, i+2n, … of ``shard = (i, n)`` (all tasks for None): the n shards partition the tasks."""
    if shard is None:
        return list(tasks)
    i, n = shard
    return list(tasks[i::n])


def read_jsonl(path: str | Path) -> list[dict]:
    """The records of a JSON-lines file (none if it does not exist); a torn last line from a kill is ignored."""
    path = Path(path)
    if not path.exists():
        return []
    records = []
    lines = path.read_text().splitlines()
    for k, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            if k == len(lines) - 1:
                continue  # interrupted mid-write; the task is rerun on resume
            raise ValueError(f"{path}: line {k + 1} is not valid JSON")
    return records


class JsonlLog:
    """The log of finished tasks of a run folder: one JSON record per line, each with a unique ``key``.

    ``with JsonlLog(path) as log: log.append(record)`` first drops a torn last line, so appended records start on a
    fresh line, and makes every record durable (flush + fsync) before the next task starts.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = None

    def records(self) -> list[dict]:
        return read_jsonl(self.path)

    def keys(self) -> set[str]:
        """Keys of the finished tasks."""
        return {r["key"] for r in self.records()}

    def __enter__(self) -> "JsonlLog":
        self._repair_torn_tail()
        self._file = open(self.path, "a")
        return self

    def __exit__(self, *exc: Any) -> None:
        self._file.close()
        self._file = None

    def append(self, record: dict) -> None:
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def _repair_torn_tail(self) -> None:
        path = self.path
        if path.exists() and path.stat().st_size and not path.read_bytes().endswith(b"\n"):
            text = path.read_text()
            path.write_text(text[: text.rfind("\n") + 1])


def merge_logs(sources: Iterable[str | Path], dest: str | Path, sort_key: Callable[[dict], Any]) -> list[dict]:
    """Write the records of several logs (shards of one job) to ``dest``, each key once, sorted; returns them."""
    records: dict[str, dict] = {}
    for source in sources:
        for r in read_jsonl(source):
            records.setdefault(r["key"], r)
    ordered = sorted(records.values(), key=sort_key)
    Path(dest).write_text("".join(json.dumps(r) + "\n" for r in ordered))
    return ordered


class Worker(Generic[T, R]):
    """The per-process part of a job: ``setup`` builds what is expensive once, then each call runs one task.

    Subclasses hold their settings as plain (picklable) attributes: the object is sent to every worker process
    before ``setup`` runs there.
    """

    def setup(self) -> None:
        """Build the process's state (envs, models, renderers); runs once per process, before the first task."""

    def __call__(self, task: T) -> R:
        raise NotImplementedError


# The worker of this process, when it is one of run_tasks' pool processes: a pool initializer has nowhere else to
# leave it for the tasks that follow.
_pool_worker: Worker | None = None


def _start_pool_worker(worker: Worker) -> None:
    global _pool_worker
    worker.setup()
    _pool_worker = worker


def _run_pool_task(task):
    return _pool_worker(task)


def run_tasks(worker: Worker[T, R], tasks: Sequence[T], workers: int = 1, unit: str = "task",
              postfix: Callable[[R], dict] | None = None) -> Iterator[R]:
    """Yield ``worker(task)`` for every task as it finishes, under a progress bar (``postfix(result)`` shown).

    One worker runs in this process; with ``workers > 1`` (and more than one task) that many spawned processes
    run the tasks, and results come in the order they finish.
    """
    with tqdm(total=len(tasks), unit=unit) as bar:
        if workers > 1 and len(tasks) > 1:
            with mp.get_context("spawn").Pool(workers, initializer=_start_pool_worker, initargs=(worker,)) as pool:
                results = pool.imap_unordered(_run_pool_task, tasks)
                yield from _progress(results, bar, postfix)
        else:
            worker.setup()
            yield from _progress(map(worker, tasks), bar, postfix)


def _progress(results: Iterable[R], bar: tqdm, postfix: Callable[[R], dict] | None) -> Iterator[R]:
    for result in results:
        yield result
        bar.update(1)
        if postfix is not None:
            bar.set_postfix(**postfix(result))
