"""eval/studies/keypoint_noise.py end to end on a tiny setting: every level a resumable run folder with diagnostics on
the same episodes, the table, the JSON and the figure; a marked run; bad levels and policies refused."""

from __future__ import annotations

import json

import pytest
from articulated_goal.eval.benchmark import run_benchmark
from articulated_goal.eval.metrics.summary import read_episodes
from articulated_goal.eval.studies import keypoint_noise

TINY = [
    "--policies",
    "oracle-kp",
    "--sigmas",
    "0",
    "--swaps",
    "0.5",
    "--drops",
    "",
    "--split",
    "test_unseen",
    "--categories",
    "Box",
    "--episodes-per-category",
    "1",
    "--camera-resolution",
    "160x120",
]


def test_tiny_sweep_runs_resumes_and_marks_a_run(tmp_path, capsys, monkeypatch):
    out, plot = tmp_path / "sweep", tmp_path / "curve.png"
    keypoint_noise.main([*TINY, "--out", str(out), "--plot", str(plot)])
    folders = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert folders == ["oracle-kp@sigma=0", "oracle-kp@swap=0.5"]
    specs = [[r["spec"] for r in read_episodes(out / f)] for f in folders]
    assert specs[0] == specs[1]  # the same episodes at every level
    rows = json.loads((out / "sweep.json").read_text())
    exact, swapped = (r["groups"]["test"] for r in rows)
    assert exact["ackd"] == pytest.approx(0, abs=1e-6) and swapped["ackd"] > 0.01
    assert rows[1]["groups"]["train"]["episodes"] == 0
    table = (out / "sweep.md").read_text()
    assert "| oracle-kp | swap=0.5 | test | 1 |" in table and "| train |" not in table
    assert plot.stat().st_size > 10_000
    capsys.readouterr()
    keypoint_noise.main([*TINY, "--out", str(out), "--plot", str(plot), "--mark", str(out / folders[1])])
    printed = capsys.readouterr().out
    assert printed.count("0 to run") == 2 and "(marked)" in printed
    monkeypatch.chdir(tmp_path)  # without --plot the figure goes under --out, never into ./docs
    keypoint_noise.main([*TINY, "--out", str(out)])
    assert (out / "keypoint_noise.png").stat().st_size > 10_000 and not (tmp_path / "docs").exists()


def test_bad_levels_policies_and_marks_are_refused(tmp_path, capsys):
    with pytest.raises(SystemExit, match="cannot be negative"):
        keypoint_noise.main([*TINY, "--sigmas", "-0.01", "--out", str(tmp_path / "a")])
    with pytest.raises(SystemExit):
        keypoint_noise.main([*TINY, "--policies", "keypoint", "--out", str(tmp_path / "b")])
    assert "takes no corruption" in capsys.readouterr().err
    plain = tmp_path / "plain"
    run_benchmark.main(
        [
            "--policy",
            "oracle-kp",
            "--split",
            "test_unseen",
            "--categories",
            "Box",
            "--episodes-per-category",
            "1",
            "--camera-resolution",
            "160x120",
            "--out",
            str(plain),
        ]
    )
    with pytest.raises(SystemExit, match="no episode has keypoint diagnostics"):
        keypoint_noise.main(
            [*TINY, "--out", str(tmp_path / "c"), "--plot", str(tmp_path / "c.png"), "--mark", str(plain)]
        )
    with pytest.raises(SystemExit, match="no corruption level"):
        keypoint_noise.main([*TINY, "--sigmas", "", "--swaps", "", "--out", str(tmp_path / "d")])


def test_the_sweep_runs_on_the_mesh_source_and_pins_it(tmp_path):
    out = tmp_path / "mesh"
    keypoint_noise.main([*TINY, "--swaps", "", "--point-source", "mesh", "--out", str(out)])
    config = json.loads((out / "oracle-kp@sigma=0" / "config.json").read_text())
    assert config["env_kwargs"]["point_source"] == "mesh"
    with pytest.raises(SystemExit, match="different configuration"):
        keypoint_noise.main([*TINY, "--swaps", "", "--out", str(out)])  # the rendered source into the mesh folders
