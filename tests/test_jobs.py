"""common.jobs on its own: the config guard, shards, the JSON-lines log with a torn tail, merging, workers."""
import json

import pytest

from common.jobs import JsonlLog, Worker, merge_logs, prepare_folder, read_jsonl, run_tasks, shard_tasks


def test_a_folder_keeps_its_configuration(tmp_path):
    prepare_folder(tmp_path / "run", {"policy": "a", "episodes": 2}, keys=["policy"])
    prepare_folder(tmp_path / "run", {"policy": "a", "episodes": 5}, keys=["policy"])  # unguarded keys may change
    assert json.loads((tmp_path / "run" / "config.json").read_text())["episodes"] == 5
    with pytest.raises(SystemExit, match="different configuration"):
        prepare_folder(tmp_path / "run", {"policy": "b", "episodes": 5}, keys=["policy"])
    with pytest.raises(SystemExit, match="different configuration"):
        prepare_folder(tmp_path / "run", {"policy": "a", "episodes": 6})  # keys=None guards every entry


def test_shards_partition_the_tasks():
    tasks = list(range(11))
    shards = [shard_tasks(tasks, (i, 3)) for i in range(3)]
    assert sorted(sum(shards, [])) == tasks and shards[1] == [1, 4, 7, 10]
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
    other.write_text('{"key": "c", "v": 3}\n{"key": "a", "v": 9}\n')
    merged = merge_logs([other, path], tmp_path / "merged.jsonl", lambda r: r["key"])
    assert [(r["key"], r["v"]) for r in merged] == [("a", 9), ("b", 2), ("c", 3)]  # first source wins
    path.write_text('{"key": "a"}\nnot json\n{"key": "b"}\n')
    with pytest.raises(ValueError, match="line 2"):
        read_jsonl(path)


class Square(Worker):
    def setup(self) -> None:
        self.offset = 1

    def __call__(self, task: int) -> int:
        return task * task + self.offset


def test_run_tasks_sets_up_once_and_yields_every_result():
    assert list(run_tasks(Square(), [1, 2, 3])) == [2, 5, 10]


def test_run_tasks_in_spawned_workers_gives_the_same_results():
    assert sorted(run_tasks(Square(), [1, 2, 3], workers=2)) == [2, 5, 10]
