"""Runs end on time: SIGTERM and SIGINT stop a ``--workers 2`` benchmark and its workers within seconds, keeping the
finished records, and a worker that makes no progress (stopped with SIGSTOP) ends the run instead of blocking it
(``common/jobs.py``)."""

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest
from articulated_goal.common.executor import WorkerStalled
from articulated_goal.common.jobs import read_jsonl, run_tasks

from tests.test_jobs import Square

ROOT = Path(__file__).resolve().parents[1]
BENCHMARK = [
    "eval/run_benchmark.py",
    "--policy",
    "random-action",
    "--split",
    "test_unseen",
    "--categories",
    "Box",
    "--resolution",
    "64x48",
    "--workers",
    "2",
]


def _start(out: Path, *extra: str, episodes: int = 40) -> subprocess.Popen:
    """The benchmark in a session of its own (its workers and multiprocessing's resource tracker share its group)."""
    return subprocess.Popen(
        [sys.executable, *BENCHMARK, "--episodes-per-category", str(episodes), "--out", str(out), *extra],
        cwd=ROOT,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def _wait_for_records(log: Path, count: int, proc: subprocess.Popen, timeout: float = 150) -> None:
    deadline = time.monotonic() + timeout
    while not (log.exists() and len(read_jsonl(log)) >= count):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no record in time"
        time.sleep(0.2)


def _group(pgid: int) -> list[psutil.Process]:
    """The live (not zombie) processes of group ``pgid``."""
    found = []
    for p in psutil.process_iter(["pid", "status"]):
        try:
            if os.getpgid(p.pid) == pgid and p.info["status"] != psutil.STATUS_ZOMBIE:
                found.append(p)
        except (ProcessLookupError, psutil.Error):
            continue
    return found


def _stop_and_check(tmp_path: Path, signum: int, to_the_group: bool = False) -> None:
    """Send ``signum`` to the run (``to_the_group``: to its whole process group, as a terminal's Ctrl-C does) once a
    record is written; check every process ends within seconds, with one line and the records kept."""
    out = tmp_path / "run"
    proc = _start(out)
    try:
        _wait_for_records(out / "episodes.jsonl", 1, proc)
        workers = [p for p in _group(proc.pid) if p.pid != proc.pid]
        assert len(workers) >= 3, workers  # two workers and the resource tracker
        sent = time.monotonic()
        (os.killpg if to_the_group else os.kill)(proc.pid, signum)
        _, err = proc.communicate(timeout=20)
        gone, alive = psutil.wait_procs(workers, timeout=max(0.1, 10 - (time.monotonic() - sent)))
        assert not alive, f"left behind: {alive}"
        assert time.monotonic() - sent < 10
    finally:
        if proc.poll() is None or _group(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode != 0
    assert "Traceback" not in err, err
    last = err.strip().splitlines()[-1]
    assert (
        last == f"error: stopped by {signal.Signals(signum).name}: the finished eps are kept; the same command "
        f"resumes the others"
    ), err
    kept = read_jsonl(out / "episodes.jsonl")
    assert kept and len({r["key"] for r in kept}) == len(kept)


@pytest.mark.slow
def test_sigterm_ends_the_run_and_its_workers_at_once_keeping_the_records(tmp_path):
    _stop_and_check(tmp_path, signal.SIGTERM)


@pytest.mark.slow
def test_ctrl_c_ends_the_run_with_one_line_and_no_traceback(tmp_path):
    _stop_and_check(tmp_path, signal.SIGINT, to_the_group=True)


@pytest.mark.slow
def test_a_benchmark_worker_stopped_with_sigstop_ends_the_run_keeping_the_records(tmp_path):
    """A ``--workers 2`` benchmark whose worker is stopped (SIGSTOP) blocked forever with no message. Stopped on an
    episode, or holding its next one, the run ends after ``--stall-timeout`` with the stall line; stopped while it
    holds none, the other worker finishes the run. Either way every process ends and the records are kept."""
    out = tmp_path / "run"
    proc = _start(out, "--stall-timeout", "30", episodes=12)  # setup compiles shaders: tens of seconds when busy
    try:
        _wait_for_records(out / "episodes.jsonl", 1, proc)
        workers = [p for p in _group(proc.pid) if "spawn_main" in " ".join(p.cmdline())]
        assert len(workers) == 2, workers
        workers[0].suspend()  # SIGSTOP
        _, err = proc.communicate(timeout=120)
        assert not _group(proc.pid) or not psutil.wait_procs(_group(proc.pid), timeout=10)[1]
    finally:
        if proc.poll() is None or _group(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
    assert "Traceback" not in err, err
    kept = read_jsonl(out / "episodes.jsonl")
    if proc.returncode == 0:
        assert len(kept) == 12
    else:
        assert re.fullmatch(
            r"error: (worker process \d+, on ep \('test_unseen', 'Box', \d+\)|no worker, with \d+ "
            r"ep\(s\) left .*,) made no progress since .* more than the stall timeout of 30 s\) with "
            r"\d+ of 12 eps finished; it is stopped, the finished ones are kept and the same command "
            r"resumes the others",
            err.strip().splitlines()[-1],
        ), err
        assert 1 <= len(kept) < 12


def test_a_stopped_worker_ends_the_run_naming_its_task():
    """A worker stopped with SIGSTOP (alive, never finishing) ends the run after the stall timeout, naming the task it
    held and since when; the other worker's results are yielded first, and the stopped process is killed, not left."""
    results = []
    with pytest.raises(WorkerStalled) as caught:
        for result in run_tasks(StoppedOnTask(2), range(6), workers=2, stall_timeout=4):
            results.append(result)
    message = str(caught.value)
    match = re.fullmatch(
        r"worker process (\d+), on task 2 made no progress since \S+ \S+ \((\d+) s, more than the "
        r"stall timeout of 4 s\) with (\d) of 6 tasks finished; it is stopped, the finished ones are "
        r"kept and the same command resumes the others",
        message,
    )
    assert match, message
    assert int(match.group(2)) >= 4 and int(match.group(3)) == len(results) >= 1
    assert set(results) <= {t * t + 1 for t in range(6) if t != 2}
    pid = int(match.group(1))
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE


class StoppedOnTask(Square):
    """Squares plus one; the worker process that draws task ``victim`` stops itself (SIGSTOP) in the middle of it."""

    def __init__(self, victim: int) -> None:
        self.victim = victim

    def __call__(self, task: int) -> int:
        if task == self.victim:
            os.kill(os.getpid(), signal.SIGSTOP)
        return super().__call__(task)


STOPPED_WHILE_IDLE = """
import psutil
from articulated_goal.common.executor import WorkerStalled
from articulated_goal.common.jobs import run_tasks
from tests.test_signals import StopsAfterReturning
try:
    print(sorted(run_tasks(StopsAfterReturning(), range(2), workers=2, stall_timeout=10)))
except WorkerStalled as exc:  # the stopped worker also held the other task
    print(exc)
print([p.status() for p in psutil.Process().children(recursive=True) if p.status() == psutil.STATUS_STOPPED])
"""


def test_a_worker_stopped_while_idle_is_not_waited_for_at_the_end(run_script):
    """The pool's end waited for every worker to exit, forever for a stopped one; it is killed after seconds."""
    out = run_script(STOPPED_WHILE_IDLE, timeout=90).strip().splitlines()
    assert out[-2] == "[1, 2]" or "made no progress" in out[-2], out
    assert out[-1] == "[]", out


class StopsAfterReturning(Square):
    """Squares plus one; after task 0 its process stops itself (SIGSTOP) a second later, idle by then or on task 1,
    which takes 3 s."""

    def __call__(self, task: int) -> int:
        if task == 0:
            threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGSTOP)).start()
        else:
            time.sleep(3)
        return super().__call__(task)


def _stop_this_process() -> int:
    os.kill(os.getpid(), signal.SIGSTOP)
    return 0


class StopsItsWorkerWhenReceived:
    """A task whose unpickling stops the worker process that takes it, before the worker can announce it."""

    def __reduce__(self):
        return _stop_this_process, ()

    def __repr__(self) -> str:
        return "the stopper"


def test_a_worker_stopped_before_it_announced_its_task_ends_the_run_when_nothing_comes():
    results = []
    with pytest.raises(
        WorkerStalled,
        match=r"^no worker, with 1 task\(s\) left \(the stopper\), made no progress "
        r"since .* more than the stall timeout of 4 s\) with 3 of 4 tasks",
    ):
        for result in run_tasks(Square(), [1, 2, StopsItsWorkerWhenReceived(), 3], workers=2, stall_timeout=4):
            results.append(result)
    assert sorted(results) == [2, 5, 10]
