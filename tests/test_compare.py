"""``articulated-goal-compare``: one row per run folder, never merged, and a warning naming what differs."""

from __future__ import annotations

import json

import pytest
from articulated_goal.eval.metrics.compare import compare, main


def _run(folder, policy: str, asset_root, successes: list[bool]):
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"policy": policy, "asset_root": asset_root, "env_kwargs": {}}))
    records = [
        {
            "key": f"test_seen/Laptop/{i}",
            "split": "test_seen",
            "category": "Laptop",
            "index": i,
            "success": s,
            "success_paper": s,
            "normalized_distance": 0.0 if s else 1.0,
            "normalized_distance_paper": 0.0 if s else 1.0,
            "steps": 2,
            "wall_s": 1.0,
        }
        for i, s in enumerate(successes)
    ]
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    return str(folder)


def test_two_runs_of_one_policy_are_two_rows(tmp_path, capsys):
    a = _run(tmp_path / "a" / "keypoint+", "keypoint+", None, [True, True])
    b = _run(tmp_path / "b" / "keypoint+", "keypoint+", None, [True, False])
    compare([a, b], str(tmp_path / "out"))
    printed = capsys.readouterr()
    assert "| a/keypoint+ | 1.00 |" in printed.out and "| b/keypoint+ | 0.50 |" in printed.out
    assert "warning" not in printed.out + printed.err  # the same episodes, trees and settings
    main([a, b, "--out", str(tmp_path / "out2"), "--label", "first,second"])
    out = capsys.readouterr().out
    assert "| first (keypoint+) | 1.00 |" in out and "| second (keypoint+) | 0.50 |" in out
    with pytest.raises(SystemExit, match="one distinct label per run folder"):
        compare([a, b], str(tmp_path / "out3"), ["same", "same"])


def test_mixed_asset_trees_and_episode_sets_are_named(tmp_path, capsys):
    real = _run(tmp_path / "real", "oracle", "/data/partnet", [True, True, True])
    bundled = _run(tmp_path / "bundled", "oracle", None, [True, True])
    compare([real, bundled], str(tmp_path / "out"))
    out = capsys.readouterr().err
    assert "warning: the runs differ in asset trees: real (oracle): /data/partnet; bundled (oracle): None" in out
    assert "warning: the runs hold different episodes (real (oracle) 3, bundled (oracle) 2, 2 in all of them)" in out
