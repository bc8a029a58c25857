"""eval/run_benchmark.py end to end: records, resume after an interruption, shards merging, reproducibility, and
clear refusals of bad arguments."""

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from articulated_goal.eval.benchmark import run_benchmark
from articulated_goal.eval.metrics.summary import read_episodes, summarize

ARGS = [
    "--split",
    "test_unseen",
    "--categories",
    "Box,KitchenPot",
    "--episodes-per-category",
    "2",
    "--camera-resolution",
    "160x120",
]


def _run(out, *extra):
    run_benchmark.main(["--policy", "random-action", *ARGS, "--out", str(out), *extra])
    return {r["key"]: r for r in read_episodes(out)}


def _metrics(records):
    keys = (
        "success",
        "success_paper",
        "normalized_distance",
        "normalized_distance_paper",
        "steps",
        "trajectory",
        "spec",
    )
    return {k: {m: r[m] for m in keys} for k, r in records.items()}


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    return out, _run(out)


def test_writes_one_record_per_episode_and_summaries(full_run):
    out, records = full_run
    assert sorted(records) == [f"test_unseen/{c}/{i}" for c in ("Box", "KitchenPot") for i in range(2)]
    for r in records.values():
        assert 0.0 <= r["normalized_distance"] <= 1.0 and r["steps"] >= 1
        assert len(r["trajectory"]) == r["steps"] + 1
    summary = (out / "summary.md").read_text()
    assert "| Box | 2 |" in summary and "Mean test" in summary
    assert (out / "summary.csv").read_text().startswith("category,")


def test_records_say_per_step_what_the_failure_analysis_needs(full_run):
    for r in full_run[1].values():
        assert len(r["per_step"]) == r["steps"]
        assert sum(s["on_target"] for s in r["per_step"]) == r["on_target_steps"]
        # the strict normalized distance is the signed progress's distance to the goal, clipped at the start's
        assert [min(abs(1 - s["progress"]), 1.0) for s in r["per_step"]] == pytest.approx(r["trajectory"][1:])


def test_a_step_record_is_read_from_the_step_s_info_alone():
    info = {"attached": np.True_, "on_target_link": False, "progress": np.float64(1.25), "normalized_distance": 0.25}
    record = run_benchmark.step_record(info)  # no env: what the env reported of the step, as JSON types
    assert record == {"attached": True, "on_target": False, "progress": 1.25}
    assert [type(v) for v in record.values()] == [bool, bool, float]


def test_rerun_with_same_seed_gives_identical_numbers(full_run, tmp_path):
    _, records = full_run
    assert _metrics(_run(tmp_path / "again")) == _metrics(records)


def test_resume_after_interruption_runs_only_missing_episodes(full_run, tmp_path):
    _, records = full_run
    out = tmp_path / "resumed"
    out.mkdir()
    first = sorted(records)[:2]
    with open(out / "episodes.jsonl", "w") as f:
        for key in first:
            f.write(json.dumps(records[key]) + "\n")
        f.write('{"key": "test_unseen/KitchenPot/1", "trunc')  # killed mid-write
    resumed = _run(out)
    lines = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(lines) == len(records) and len({line["key"] for line in lines}) == len(records)
    assert _metrics(resumed) == _metrics(records)


def test_shards_partition_and_merge_into_the_unsharded_result(full_run, tmp_path):
    _, records = full_run
    shards = [tmp_path / f"s{i}" for i in range(2)]
    keys = []
    for i, d in enumerate(shards):
        keys.append(set(_run(d, "--shard", f"{i}/2")))
    assert keys[0].isdisjoint(keys[1]) and keys[0] | keys[1] == set(records)
    run_benchmark.main(["--merge", *map(str, shards), "--out", str(tmp_path / "merged")])
    assert _metrics({r["key"]: r for r in read_episodes(tmp_path / "merged")}) == _metrics(records)


def _fake_run(folder, config, records):
    """A run folder holding ``records`` under ``config`` (as a finished run leaves it)."""
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps(config))
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    return str(folder)


def _fake_shards(full_run, folder: Path, count: int) -> tuple[dict, list[dict], list[str]]:
    """(config, episode records in key order, shard folders): the full run split as ``count`` shards would run it."""
    out, records = full_run
    config = json.loads((out / "config.json").read_text())
    ordered = [records[k] for k in sorted(records)]
    return (
        config,
        ordered,
        [_fake_run(folder / f"s{i}", {**config, "shard": [i, count]}, ordered[i::count]) for i in range(count)],
    )


def test_merge_checks_its_destination_and_refuses_duplicate_episodes(full_run, tmp_path):
    config, ordered, shards = _fake_shards(full_run, tmp_path, 2)
    other = tmp_path / "other"
    _fake_run(other, {**config, "policy": "oracle"}, ordered[:1])
    with pytest.raises(SystemExit, match="holds a run with a different configuration"):
        run_benchmark.main(["--merge", *shards, "--out", str(other)])
    assert [r["key"] for r in read_episodes(other)] == [ordered[0]["key"]]  # the other run is left as it was
    rerun = _fake_run(tmp_path / "rerun", config, [{**ordered[0], "wall_s": -1.0}])  # an episode run twice
    with pytest.raises(SystemExit, match=f"'{ordered[0]['key']}' has two different records"):
        run_benchmark.main(["--merge", *shards, rerun, "--out", str(tmp_path / "merged")])
    assert not (tmp_path / "merged" / "episodes.jsonl").exists()
    for _ in range(2):  # a repeated merge changes nothing
        run_benchmark.main(["--merge", *shards, "--out", str(tmp_path / "merged")])
        assert read_episodes(tmp_path / "merged") == sorted(
            ordered, key=lambda r: (r["split"], r["category"], r["index"])
        )
    with pytest.raises(SystemExit, match="not a benchmark run folder"):
        run_benchmark.main(["--merge", str(tmp_path / "missing"), "--out", str(tmp_path / "merged")])


def test_a_garbled_merge_source_config_is_one_line_of_error(full_run, tmp_path):
    out, records = full_run
    for text, message in (("{not json", "is not valid JSON"), ('"oracle"', "holds a JSON str, not an object")):
        source = _fake_run(tmp_path / f"s{len(text)}", {}, list(records.values()))
        (Path(source) / "config.json").write_text(text)
        with pytest.raises(SystemExit, match=f"error: cannot merge {source}: .*config.json {message}"):
            run_benchmark.main(["--merge", source, "--out", str(tmp_path / "merged")])


def test_unknown_policy_lists_the_valid_ones(capsys):
    with pytest.raises(SystemExit):
        run_benchmark.main(["--policy", "telepathy"])
    assert "oracle" in capsys.readouterr().err


def test_resuming_with_another_configuration_is_refused(full_run):
    out, _ = full_run
    with pytest.raises(SystemExit, match="different configuration"):
        run_benchmark.main(["--policy", "oracle", *ARGS, "--out", str(out)])


def test_a_folder_that_lost_its_config_file_still_refuses_another_configuration(full_run, tmp_path, capsys):
    """Its records carry the configuration's digest: the old episodes are never relabelled with another policy."""
    copy = tmp_path / "copy"
    shutil.copytree(full_run[0], copy)
    (copy / "config.json").unlink()
    with pytest.raises(SystemExit, match="episodes.jsonl holds records of another configuration"):
        run_benchmark.main(["--policy", "oracle", *ARGS, "--out", str(copy)])
    assert {r["policy"] for r in read_episodes(copy)} == {"random-action"}
    run_benchmark.main(["--policy", "random-action", *ARGS, "--out", str(copy)])  # the same run resumes
    assert "0 to run" in capsys.readouterr().out


def test_an_out_that_is_a_file_is_one_line_of_error(tmp_path):
    (tmp_path / "results").write_text("")
    with pytest.raises(SystemExit, match="error: .*results is a file, not a folder; use another --out"):
        run_benchmark.main(["--policy", "random-action", *ARGS, "--out", str(tmp_path / "results")])


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--episodes-per-category", "0"], "--episodes-per-category: must be an integer from 1 to [0-9,]+, got 0"),
        (["--episodes-per-category", "-2"], "--episodes-per-category: must be an integer from 1 to [0-9,]+, got -2"),
        (["--workers", "0"], "--workers: must be an integer from 1 to [0-9,]+, got 0"),
        (["--workers", "-3"], "--workers: must be an integer from 1 to [0-9,]+, got -3"),
        (["--categories", "door"], "unknown category \\['door'\\].*did you mean 'Door'.*valid categories: .*Door"),
        (["--categories", "Foo"], "unknown category \\['Foo'\\].*valid categories: Refrigerator.*Door"),
        (["--categories", "Door,Foo"], "unknown category \\['Foo'\\]"),
        (["--split", "test_seen", "--categories", "Door"], "unknown category \\['Door'\\] for split test_seen"),
        (["--categories", "Door,"], "comma-separated list"),
        (["--resolution", "8000x6000"], "--resolution: a camera resolution must be at most 2048x2048, got '8000x6000'"),
        (["--resolution", "100000x100000"], "at most 2048x2048, got '100000x100000'"),
        (["--stall-timeout", "0"], "--stall-timeout: must be seconds above 0 and at most 604800, got 0"),
        (["--connect-timeout", "nan"], "--connect-timeout: must be seconds above 0"),
    ],
)
def test_bad_arguments_are_refused_with_the_valid_values(extra, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        run_benchmark.main(["--policy", "random-action", *extra, "--out", str(tmp_path / "run")])
    assert exc.value.code == 2
    assert re.search(message, capsys.readouterr().err), message
    assert not (tmp_path / "run").exists()


def test_checkpoint_errors_come_before_anything_is_built(tmp_path):
    with pytest.raises(SystemExit, match="policy 'oracle' takes no checkpoint.*policies that do: keypoint"):
        run_benchmark.main(["--policy", "oracle", "--checkpoint", "x.pt", *ARGS, "--out", str(tmp_path / "o")])
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    for policy in ("keypoint", "inverse"):
        with pytest.raises(SystemExit, match=f"policy '{policy}': unusable checkpoint: .*bad.pt") as exc:
            run_benchmark.main(["--policy", policy, "--checkpoint", str(bad), *ARGS, "--out", str(tmp_path / policy)])
        assert "\n" not in str(exc.value.code)  # one line, no traceback
        assert not (tmp_path / policy / "config.json").exists()  # the corrected command is not blocked
    with pytest.raises(ValueError, match="unusable checkpoint"):  # from Python: an exception to catch
        run_benchmark.run_benchmark("inverse", checkpoint=str(bad), categories=["Box"], out=tmp_path / "api")


def test_a_narrower_rerun_reports_exactly_what_it_asked_for(full_run, tmp_path, capsys):
    out, records = full_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    narrow = [a if a != "Box,KitchenPot" else "Box" for a in ARGS]
    narrow[narrow.index("--episodes-per-category") + 1] = "1"
    run_benchmark.main(["--policy", "random-action", *narrow, "--out", str(copy)])
    printed = capsys.readouterr().out
    assert "0 to run" in printed and "also holds 3 episodes outside this command's request" in printed
    summary = (copy / "summary.md").read_text()
    assert "| Box | 1 |" in summary and "KitchenPot" not in summary
    assert {r["key"] for r in read_episodes(copy)} == set(records)  # nothing lost: the wider rerun is instant
    run_benchmark.main(["--policy", "random-action", *ARGS, "--out", str(copy)])
    assert "| KitchenPot | 2 |" in (copy / "summary.md").read_text()


def test_summary_refuses_an_episode_counted_twice(full_run):
    out, records = full_run
    doubled = [*records.values(), next(iter(records.values()))]
    with pytest.raises(ValueError, match="appears more than once"):
        summarize(doubled)


def test_a_record_that_parses_but_is_not_a_record_is_set_aside_by_the_next_run(full_run, tmp_path, capsys):
    out, records = full_run
    folder = tmp_path / "foo"
    shutil.copytree(out, folder)
    lines = (folder / "episodes.jsonl").read_text().splitlines(keepends=True)
    (folder / "episodes.jsonl").write_text("".join([lines[0], '{"foo": 1}\n', *lines[1:]]))
    with pytest.raises(SystemExit, match=r"episodes.jsonl: line 2 is not an episode record \(no 'key' field"):
        run_benchmark.main(["--merge", str(folder), "--out", str(tmp_path / "merged")])  # readers refuse it
    assert _metrics(_run(folder)) == _metrics(records)  # the rerun sets it aside and has every episode
    assert (folder / "episodes.jsonl.corrupt").read_text() == '{"foo": 1}\n'
    assert "moved 1 torn, corrupt or malformed line(s) (line 2)" in capsys.readouterr().err


def test_a_success_that_is_not_true_or_false_is_never_counted(full_run, tmp_path):
    from articulated_goal.eval.metrics import failures

    out, records = full_run
    ordered = [records[k] for k in sorted(records)]
    truth = [True, False, False, False]  # a success rate of 0.25
    fixed = [{**r, "success": ok} for r, ok in zip(ordered, truth)]
    folder = _fake_run(
        tmp_path / "no",
        json.loads((out / "config.json").read_text()),
        [fixed[0], {**fixed[1], "success": "no"}, *fixed[2:]],
    )
    for read in (read_episodes, lambda f: failures.write_failures([f], tmp_path / "failures")):
        with pytest.raises(
            ValueError,
            match=r"line 2 is not an episode record \('success' is 'no', not "
            r"true/false",
        ):
            read(folder)
    with pytest.raises(SystemExit, match=r"error: .*line 2 is not an episode record") as exc:
        failures.main([folder, "--out", str(tmp_path / "failures")])
    assert "\n" not in str(exc.value.code)
    _run(Path(folder))  # the rerun sets it aside and runs that episode again
    rows = {r["category"]: r for r in summarize(list(read_episodes(folder)))}
    assert all(isinstance(r["success"], bool) for r in read_episodes(folder)) and rows["Mean all"]["episodes"] == 4


def test_merge_refuses_an_incomplete_shard_set_by_name_unless_allowed(full_run, tmp_path):
    _, ordered, shards = _fake_shards(full_run, tmp_path, 4)
    merged = tmp_path / "merged"
    with pytest.raises(
        SystemExit,
        match=r"incomplete or inconsistent shard set: they hold 2 of the 4 episodes their "
        r"config promises; missing shards 1/4, 3/4; missing episodes "
        rf"{ordered[1]['key']}, {ordered[3]['key']} \(pass --allow-partial",
    ):
        run_benchmark.main(["--merge", shards[0], shards[2], "--out", str(merged)])
    assert not (merged / "episodes.jsonl").exists()
    with pytest.raises(SystemExit, match=r"they hold 3 of the 4 episodes.*missing shards 3/4"):
        run_benchmark.main(["--merge", *shards[:3], "--out", str(merged)])
    (Path(shards[1]) / "episodes.jsonl").write_text("")  # a shard that ran nothing
    with pytest.raises(SystemExit, match=rf"they hold 3 of the 4 episodes.*; missing episodes {ordered[1]['key']} "):
        run_benchmark.main(["--merge", *shards, "--out", str(merged)])
    run_benchmark.main(["--merge", shards[0], shards[2], "--out", str(merged), "--allow-partial"])
    assert len(read_episodes(merged)) == 2
    assert "A partial merge (--allow-partial): they hold 2 of the 4 episodes" in (merged / "summary.md").read_text()
    assert "missing shards 1/4, 3/4" in json.loads((merged / "config.json").read_text())["partial_merge"]


def test_merge_refuses_shards_of_different_counts_or_episode_lists(full_run, tmp_path):
    config, ordered, (halves, _) = _fake_shards(full_run, tmp_path, 2)
    quarter = _fake_run(tmp_path / "b", {**config, "shard": [1, 4]}, ordered[1::4])
    with pytest.raises(SystemExit, match=r"shards of different counts \(.*s0 0/2, .*b 1/4\)"):
        run_benchmark.main(["--merge", halves, quarter, "--out", str(tmp_path / "m1")])
    more = _fake_run(tmp_path / "c", {**config, "shard": [1, 2], "episodes_per_category": 3}, ordered[1::2])
    with pytest.raises(SystemExit, match=r"the folders list different episodes \(episodes_per_category: .*s0 2; .*c 3"):
        run_benchmark.main(["--merge", halves, more, "--out", str(tmp_path / "m2")])


@pytest.mark.slow
def test_keypoint_policy_with_the_shipped_checkpoint_runs_end_to_end(tmp_path):
    run_benchmark.main(
        [
            "--policy",
            "keypoint",
            "--split",
            "test_unseen",
            "--categories",
            "Door",
            "--episodes-per-category",
            "2",
            "--camera-resolution",
            "320x240",
            "--out",
            str(tmp_path),
        ]
    )
    records = read_episodes(tmp_path)
    assert len(records) == 2 and all(r["attached_steps"] >= 1 for r in records)
    assert min(r["normalized_distance"] for r in records) < 1.0  # the detected keypoints moved the door


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["inverse", "where2act", "umpnet", "sb3", "sb3-state"])
def test_learned_baselines_with_shipped_checkpoints_run_end_to_end(policy, tmp_path):
    run_benchmark.main(
        [
            "--policy",
            policy,
            "--split",
            "test_unseen",
            "--categories",
            "Door",
            "--episodes-per-category",
            "2",
            "--camera-resolution",
            "320x240",
            "--out",
            str(tmp_path),
        ]
    )
    records = read_episodes(tmp_path)
    assert len(records) == 2 and all(r["policy"] == policy and r["steps"] >= 1 for r in records)
    assert all(r["attached_steps"] >= 1 for r in records)
