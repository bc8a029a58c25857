"""common.jobs on its own: the config guard, the folder lock, shards, the JSON-lines log with a torn or corrupt tail,
merging, workers."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from articulated_goal.common.executor import Worker
from articulated_goal.common.jobs import (
    JsonlLog,
    RecordSchema,
    config_digest,
    merge_logs,
    prepare_folder,
    read_jsonl,
    run_tasks,
    shard_tasks,
)


def test_a_folder_keeps_its_configuration(tmp_path):
    prepare_folder(tmp_path / "run", {"policy": "a", "episodes": 2}, keys=["policy"])
    (tmp_path / "run" / "log.jsonl").write_text('{"key": "a"}\n')  # a finished task pins the configuration
    prepare_folder(tmp_path / "run", {"policy": "a", "episodes": 5}, keys=["policy"])  # unguarded keys may change
    assert json.loads((tmp_path / "run" / "config.json").read_text())["episodes"] == 5
    with pytest.raises(SystemExit, match="different configuration"):
        prepare_folder(tmp_path / "run", {"policy": "b", "episodes": 5}, keys=["policy"])
    with pytest.raises(SystemExit, match="different configuration"):
        prepare_folder(tmp_path / "run", {"policy": "a", "episodes": 6})  # keys=None guards every entry


def test_shards_partition_the_tasks():
    tasks = list(range(11))
    shards = [shard_tasks(tasks, (i, 3)) for i in range(3)]
    assert sorted(t for shard in shards for t in shard) == tasks and shards[1] == [1, 4, 7, 10]
    assert shard_tasks(range(4), None) == [0, 1, 2, 3]


def test_log_drops_a_torn_tail_and_merges_shards(tmp_path):
    path = tmp_path / "log.jsonl"
    path.write_text('{"key": "a", "v": 1}\n{"key": "b", "v"')  # killed mid-write
    log = JsonlLog(path)
    assert log.keys() == {"a"}
    with log:
        log.append({"key": "b", "v": 2})
    assert [r["key"] for r in read_jsonl(path)] == ["a", "b"] and path.read_text().count("\n") == 2
    other = tmp_path / "other.jsonl"
    other.write_text('{"key": "c", "v": 3}\n')
    merged = merge_logs([other, path], tmp_path / "merged.jsonl", lambda r: r["key"])
    assert [(r["key"], r["v"]) for r in merged] == [("a", 1), ("b", 2), ("c", 3)]
    path.write_text('{"key": "a"}\nnot json\n{"key": "b"}\n')
    with pytest.raises(ValueError, match="line 2"):  # a reader of results does not skip a damaged line
        read_jsonl(path)


def test_merging_refuses_a_key_with_two_records_and_keeps_what_the_destination_holds(tmp_path):
    shard0, shard1, dest = (tmp_path / name for name in ("s0.jsonl", "s1.jsonl", "merged.jsonl"))
    shard0.write_text('{"key": "a", "v": 1}\n')
    shard1.write_text('{"key": "b", "v": 2}\n')
    dest.write_text('{"key": "c", "v": 3}\n')  # an earlier merge of another shard
    merged = merge_logs([shard0, shard1], dest, lambda r: r["key"])
    assert [(r["key"], r["v"]) for r in merged] == [("a", 1), ("b", 2), ("c", 3)]
    assert merge_logs([shard0, shard1, shard0], dest, lambda r: r["key"]) == merged  # a repeated merge, a log twice
    before = dest.read_bytes()
    overlapping = tmp_path / "rerun.jsonl"
    overlapping.write_text('{"key": "a", "v": 7}\n')  # the same task run again: not a shard of this job
    with pytest.raises(ValueError, match=r"'a' has two different records, in .*s0.jsonl and .*rerun.jsonl"):
        merge_logs([shard0, overlapping], dest, lambda r: r["key"])
    dest.write_text(before.decode() + '{"key": "b", "v": 8}\n')
    with pytest.raises(ValueError, match=r"'b' has two different records, in .*s1.jsonl and .*merged.jsonl"):
        merge_logs([shard0, shard1], dest, lambda r: r["key"])
    assert dest.read_text().endswith('{"key": "b", "v": 8}\n')  # refused before the destination is written


def test_corrupt_lines_anywhere_are_quarantined_and_every_good_line_kept(tmp_path):
    """A damaged line in the middle of a log (not only a torn last line) must not wedge the run folder."""
    path = tmp_path / "log.jsonl"
    path.write_bytes(b'{"key": "a"}\n\xff\xfe not json\n42\n{"key": "b"}\n{"key": "c", "v"')
    log = JsonlLog(path)
    assert log.keys() == {"a", "b"}  # the damaged tasks run again
    with log:
        log.append({"key": "d"})
    assert [r["key"] for r in read_jsonl(path)] == ["a", "b", "d"]
    assert log.quarantine_path.read_bytes() == b'\xff\xfe not json\n42\n{"key": "c", "v"\n'
    with JsonlLog(path) as again:  # nothing left to move
        again.append({"key": "e"})
    assert [r["key"] for r in read_jsonl(path)] == ["a", "b", "d", "e"]
    assert log.quarantine_path.read_bytes().count(b"\n") == 3


class Square(Worker):
    def setup(self) -> None:
        self.offset = 1

    def __call__(self, task: int) -> int:
        return task * task + self.offset


def test_run_tasks_sets_up_once_and_yields_every_result():
    assert list(run_tasks(Square(), [1, 2, 3])) == [2, 5, 10]


def test_run_tasks_in_spawned_workers_gives_the_same_results():
    assert sorted(run_tasks(Square(), [1, 2, 3], workers=2)) == [2, 5, 10]


class KilledOnTask(Worker):
    """Squares its tasks; the worker process that draws task ``victim`` is killed (kill -9) in the middle of it."""

    def __init__(self, victim: int | None) -> None:
        self.victim = victim

    def __call__(self, task: int) -> dict:
        time.sleep(0.05)
        if task == self.victim:
            os.kill(os.getpid(), signal.SIGKILL)
        return {"key": str(task), "square": task * task}


KILL_A_WORKER = """
import sys
from articulated_goal.common.executor import WorkerDied
from articulated_goal.common.jobs import JsonlLog, run_tasks
from tests.test_jobs import KilledOnTask
log = JsonlLog(sys.argv[1])
for victim in (5, None):  # a worker is killed, then the same command resumes
    todo = [t for t in range(12) if str(t) not in log.keys()]
    try:
        with log:
            for record in run_tasks(KilledOnTask(victim), todo, workers=2):
                log.append(record)
    except WorkerDied as exc:
        print(f"kept {len(log.keys())}: {exc}", flush=True)
"""


def test_a_killed_worker_ends_the_run_with_an_error_and_the_rerun_resumes(tmp_path, run_script):
    log = tmp_path / "log.jsonl"
    out = run_script(KILL_A_WORKER, str(log), timeout=120)
    assert "a worker process ended abruptly (killed, out of memory" in out and "the same command resumes" in out
    assert sorted(int(r["key"]) for r in read_jsonl(log)) == list(range(12))  # each task once, none lost
    assert all(r["square"] == int(r["key"]) ** 2 for r in read_jsonl(log))


def test_a_folder_without_results_takes_a_new_configuration(tmp_path):
    """A run that failed before its first task (a bad --checkpoint) must not block the corrected command."""
    run = tmp_path / "run"
    prepare_folder(run, {"checkpoint": "bad.pt"})
    (run / "episodes.jsonl").write_text("")  # opened, nothing written
    prepare_folder(run, {"checkpoint": "good.pt"})
    assert json.loads((run / "config.json").read_text())["checkpoint"] == "good.pt"
    (run / "episodes.jsonl").write_text('{"key": "a"}\n')
    with pytest.raises(SystemExit, match="different configuration"):
        prepare_folder(run, {"checkpoint": "other.pt"})


HOLD_LOCK = """
import ast, sys
from articulated_goal.common.jobs import prepare_folder
prepare_folder(sys.argv[1], {"policy": "a"}, shard=ast.literal_eval(sys.argv[2]))
print("held", flush=True)
sys.stdin.read()
"""


def _hold(folder, shard=None):
    """Another process that prepares ``folder`` (for ``shard``) and holds it until its stdin closes."""
    root = Path(__file__).resolve().parents[1]
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD_LOCK, str(folder), repr(shard)],
        cwd=root,
        text=True,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
    )
    assert holder.stdout.readline().strip() == "held"
    return holder


def test_a_second_run_into_a_folder_in_use_is_refused(tmp_path):
    holder = _hold(tmp_path / "run")
    try:
        with pytest.raises(SystemExit, match=rf"in use by another run \(pid {holder.pid}\)"):
            prepare_folder(tmp_path / "run", {"policy": "a"})
    finally:
        holder.communicate("", timeout=60)
    prepare_folder(tmp_path / "run", {"policy": "a"})  # released when its holder ends
    prepare_folder(tmp_path / "run", {"policy": "a"})  # and this process may prepare it again


def test_a_killed_holder_leaves_no_stale_lock(tmp_path):
    for run, shard in ((tmp_path / "run", None), (tmp_path / "shards", (0, 2))):
        holder = _hold(run, shard)
        with pytest.raises(SystemExit, match=rf"in use by another run \(pid {holder.pid}\)"):
            prepare_folder(run, {"policy": "a"}, shard=shard)
        holder.kill()  # kill -9: no cleanup runs
        holder.communicate(timeout=60)
        prepare_folder(run, {"policy": "a"}, shard=shard)


def test_the_folder_lock_needs_no_posix_only_module(tmp_path):
    """Windows has no ``fcntl``: the locks come from ``filelock``, which picks the platform's own."""
    code = (
        "import sys; sys.modules['fcntl'] = None  # as on Windows: importing it fails\n"
        "from articulated_goal.common.jobs import prepare_folder\n"
        "prepare_folder(sys.argv[1], {'policy': 'a'}); print('locked')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "run")], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0 and out.stdout.strip() == "locked", out.stderr[-2000:]


def test_shards_of_one_job_share_a_folder_but_not_a_shard(tmp_path):
    holder = _hold(tmp_path / "run", (0, 2))
    try:
        with pytest.raises(SystemExit, match="in use by another run"):
            prepare_folder(tmp_path / "run", {"policy": "a"}, shard=(0, 2))  # the same shard twice
        with pytest.raises(SystemExit, match=r"in use by another run \(the shards of a job array\)"):
            prepare_folder(tmp_path / "run", {"policy": "a"})  # an unsharded run would redo the shard's tasks
        prepare_folder(tmp_path / "run", {"policy": "a"}, shard=(1, 2))  # the other shard runs beside it
    finally:
        holder.communicate("", timeout=60)


def test_shards_of_another_count_refuse_to_share_a_folder(tmp_path):
    """0/2 and 0/4 both run tasks 0, 4, 8, ...: together in one folder they would write those twice."""
    holder = _hold(tmp_path / "run", (0, 2))
    try:
        with pytest.raises(SystemExit, match="in use by the shards of a job of 2 shards; shards of 4 would run"):
            prepare_folder(tmp_path / "run", {"policy": "a"}, shard=(0, 4))
        prepare_folder(tmp_path / "run", {"policy": "a"}, shard=(1, 2))  # a shard of the same job still may
    finally:
        holder.communicate("", timeout=60)


def test_records_pin_the_configuration_when_the_config_file_is_lost(tmp_path):
    run, keys = tmp_path / "run", ["policy"]
    old = tmp_path / "old"  # a folder of before: its records carry no digest and still resume
    prepare_folder(old, {"policy": "a"}, keys, log="log.jsonl")
    (old / "log.jsonl").write_text('{"key": "x"}\n')
    (old / "config.json").unlink()
    prepare_folder(old, {"policy": "a"}, keys, log="log.jsonl")
    config = {"policy": "a", "episodes": 2}
    prepare_folder(run, config, keys, log="log.jsonl")
    with JsonlLog(run / "log.jsonl", config_digest(config, keys)) as log:
        log.append({"key": "x"})
    assert read_jsonl(run / "log.jsonl") == [{"key": "x", "config_digest": config_digest({"policy": "a"}, keys)}]
    (run / "config.json").unlink()
    with pytest.raises(SystemExit, match=r"log.jsonl holds records of another configuration \('x' has config digest"):
        prepare_folder(run, {"policy": "b"}, keys, log="log.jsonl")
    assert not (run / "config.json").exists()  # refused before anything was written
    prepare_folder(run, {"policy": "a", "episodes": 5}, keys, log="log.jsonl")  # the same run resumes


@pytest.mark.parametrize(
    "text, message", [('{"policy": ', "is not valid JSON"), ("[1, 2]", "holds a JSON list, not an object")]
)
def test_a_garbled_config_file_is_one_line_of_error(tmp_path, text, message):
    run = tmp_path / "run"
    prepare_folder(run, {"policy": "a"})
    (run / "log.jsonl").write_text('{"key": "x"}\n')
    (run / "config.json").write_text(text)
    with pytest.raises(SystemExit, match=f"error: .*config.json {re.escape(message)}.*; repair or delete it"):
        prepare_folder(run, {"policy": "a"})


def test_an_output_folder_that_cannot_be_one_is_one_line_of_error(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(SystemExit, match="file is a file, not a folder; use another --out"):
        prepare_folder(tmp_path / "file", {"policy": "a"})
    with pytest.raises(SystemExit, match=r"cannot write the run folder .*file/run \(Not a directory\)"):
        prepare_folder(tmp_path / "file" / "run", {"policy": "a"})
    read_only = tmp_path / "read-only"
    read_only.mkdir(mode=0o555)
    if os.access(read_only, os.W_OK):  # root writes anywhere: take a folder the kernel keeps read-only
        read_only = Path("/sys/kernel")
    with pytest.raises(SystemExit, match=r"cannot write the run folder .* \((Permission denied|Read-only)"):
        prepare_folder(read_only, {"policy": "a"})


@pytest.mark.parametrize("tail", ['{"key": "b", "v"\n', '{"key": "b", "v"', "\x00\x17garbage\n\n"])
def test_a_torn_or_corrupt_last_line_is_quarantined(tmp_path, tail):
    path = tmp_path / "log.jsonl"
    path.write_text('{"key": "a"}\n' + tail)
    assert JsonlLog(path).keys() == {"a"}
    with JsonlLog(path) as log:
        log.append({"key": "c"})
    assert [r["key"] for r in read_jsonl(path)] == ["a", "c"]
    with JsonlLog(path) as log:  # a later run appends after good lines only
        log.append({"key": "d"})
    assert [r["key"] for r in read_jsonl(path)] == ["a", "c", "d"]
    assert (tmp_path / "log.jsonl.corrupt").read_text().rstrip("\n") == tail.rstrip("\n")


SCORE = RecordSchema(
    "score record", required={"score": float, "passed": bool}, optional={"n": int, "note": (str, None)}
)


@pytest.mark.parametrize(
    "line, problem",
    [
        ('{"foo": 1}', "no 'key' field"),
        ('{"key": 3, "score": 1, "passed": true}', "'key' is 3, not a string"),
        ('{"key": "x", "score": 1, "passed": "no"}', "'passed' is 'no', not true/false"),
        ('{"key": "x", "score": true, "passed": true}', "'score' is True, not a number"),
        ('{"key": "x", "score": 1, "passed": true, "n": 1.5}', "'n' is 1.5, not an integer"),
        ('{"key": "x", "score": 1, "passed": true, "note": 7}', "'note' is 7, not a string or null"),
        ('{"key": "x", "score": 1, "passed": true, "config_digest": 5}', "'config_digest' is 5, not a string"),
        ("[1, 2]", "a JSON list, not an object"),
    ],
)
def test_records_that_do_not_fit_their_schema_are_set_aside_like_torn_lines(tmp_path, line, problem):
    path = tmp_path / "log.jsonl"
    good = ['{"key": "a", "score": 0.5, "passed": false, "note": null}', '{"key": "b", "score": 2, "passed": true}']
    path.write_text("\n".join([good[0], line, good[1]]) + "\n")
    with pytest.raises(ValueError, match=re.escape(f"log.jsonl: line 2 is not a score record ({problem};")):
        read_jsonl(path, SCORE)  # a reader never counts it
    with pytest.raises(ValueError, match="line 2 is not a score record"):
        merge_logs([path], tmp_path / "merged.jsonl", lambda r: r["key"], SCORE)
    assert JsonlLog(path, schema=SCORE).keys() == {"a", "b"}  # its task runs again
    with JsonlLog(path, schema=SCORE) as log:
        log.append({"key": "c", "score": 1.0, "passed": True})
        with pytest.raises(ValueError, match=r"refusing to write a score record .*\('passed' is 1, not true/false"):
            log.append({"key": "d", "score": 1.0, "passed": 1})
    assert [r["key"] for r in read_jsonl(path, SCORE)] == ["a", "b", "c"]
    assert (tmp_path / "log.jsonl.corrupt").read_text() == line + "\n"


def test_a_good_last_line_without_newline_is_kept(tmp_path):
    path = tmp_path / "log.jsonl"
    path.write_text('{"key": "a"}\n{"key": "b"}')
    with JsonlLog(path) as log:
        log.append({"key": "c"})
    assert [r["key"] for r in read_jsonl(path)] == ["a", "b", "c"]
    assert not (tmp_path / "log.jsonl.corrupt").exists()
