"""eval/run_benchmark.py end to end: records, resume after an interruption, shards merging, reproducibility."""
import json

import pytest

from eval import run_benchmark
from eval.summary import read_episodes

ARGS = ["--split", "test_unseen", "--categories", "Box,KitchenPot", "--episodes-per-category", "2",
        "--camera-resolution", "160x120"]


def _run(out, *extra):
    run_benchmark.main(["--policy", "random-action", *ARGS, "--out", str(out), *extra])
    return {r["key"]: r for r in read_episodes(out)}


def _metrics(records):
    keys = ("success", "success_paper", "normalized_distance", "normalized_distance_paper", "steps", "trajectory",
            "spec")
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
    lines = [json.loads(l) for l in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(lines) == len(records) and len({l["key"] for l in lines}) == len(records)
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


def test_unknown_policy_lists_the_valid_ones(capsys):
    with pytest.raises(SystemExit):
        run_benchmark.main(["--policy", "telepathy"])
    assert "oracle" in capsys.readouterr().err


def test_resuming_with_another_configuration_is_refused(full_run):
    out, _ = full_run
    with pytest.raises(SystemExit, match="different configuration"):
        run_benchmark.main(["--policy", "oracle", *ARGS, "--out", str(out)])


@pytest.mark.slow
def test_keypoint_policy_with_the_shipped_checkpoint_runs_end_to_end(tmp_path):
    run_benchmark.main(["--policy", "keypoint", "--split", "test_unseen", "--categories", "Door",
                        "--episodes-per-category", "2", "--camera-resolution", "320x240", "--out", str(tmp_path)])
    records = read_episodes(tmp_path)
    assert len(records) == 2 and all(r["attached_steps"] >= 1 for r in records)
    assert min(r["normalized_distance"] for r in records) < 1.0  # the detected keypoints moved the door


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["inverse", "where2act", "sb3", "sb3-state"])
def test_learned_baselines_with_shipped_checkpoints_run_end_to_end(policy, tmp_path):
    run_benchmark.main(["--policy", policy, "--split", "test_unseen", "--categories", "Door",
                        "--episodes-per-category", "2", "--camera-resolution", "320x240", "--out", str(tmp_path)])
    records = read_episodes(tmp_path)
    assert len(records) == 2 and all(r["policy"] == policy and r["steps"] >= 1 for r in records)
    assert all(r["attached_steps"] >= 1 for r in records)
