"""The point-source study and the speed benchmark's point sources run as their docstrings say (their figures are
not tested)."""

import numpy as np
import pytest
from articulated_goal.eval.speed import bench_env
from articulated_goal.eval.studies import point_source_study


def test_cloud_match_measures_both_ways():
    rng = np.random.default_rng(0)
    rendered = rng.uniform(0, 1, (2000, 3))
    same = point_source_study.cloud_match(rendered, rendered)
    assert same == {"render_to_mesh": 0.0, "mesh_to_render": 0.0, "render_near_mesh": 1.0, "mesh_near_render": 1.0}
    extra = np.concatenate([rendered, rendered[:500] + [0, 0, 2]])  # a quarter more points, 2 m off: seen one way
    match = point_source_study.cloud_match(rendered, extra)
    assert match["render_near_mesh"] == 1.0 and match["mesh_near_render"] == pytest.approx(0.8)
    assert match["render_to_mesh"] == 0.0 and match["mesh_to_render"] > 0.3


def test_the_study_refuses_a_category_outside_the_papers(capsys):
    with pytest.raises(SystemExit):
        point_source_study.main(["--categories", "Bucket"])
    assert "unknown category ['Bucket']" in capsys.readouterr().err


@pytest.mark.slow
def test_the_study_runs_both_sources_on_the_same_episodes(tmp_path, capsys):
    point_source_study.main(
        ["--categories", "Door", "--episodes-per-category", "1", "--policies", "oracle", "--out", str(tmp_path)]
    )
    table = (tmp_path / "study.md").read_text()
    assert "| Door | 2 |" in table and "| mesh − render (paired) | 1 |" in table
    assert "| oracle | render |" in table and "| oracle | mesh |" in table
    assert (tmp_path / "mesh" / "oracle" / "episodes.jsonl").exists()


@pytest.mark.slow
def test_bench_env_times_both_sources(tmp_path, capsys):
    bench_env.main(
        [
            "--resolutions",
            "64x48",
            "--episodes",
            "1",
            "--no-maniskill",
            "--point-source",
            "render,mesh",
            "--out",
            str(tmp_path / "b.json"),
        ]
    )
    out = capsys.readouterr().out
    assert "| 64x48 | render |" in out and "| 64x48 | mesh |" in out
