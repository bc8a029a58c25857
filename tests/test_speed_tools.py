"""The speed and resolution tools run and judge agreement as their docstrings say (their figures are not tested)."""

from pathlib import Path

import pytest
from articulated_goal.envs.categories import TEST_CATEGORIES, TRAIN_CATEGORIES
from articulated_goal.eval.speed import bench_env
from articulated_goal.eval.studies import resolution_study


def _records(successes_train: int, successes_test: int, n: int = 20) -> list[dict]:
    out = []
    for cats, k in ((TRAIN_CATEGORIES, successes_train), (TEST_CATEGORIES, successes_test)):
        for i in range(n):
            out.append({"category": cats[i % len(cats)], "success": i < k, "success_paper": i < k, "wall_s": 1.0})
    return out


def test_a_resolution_agrees_only_inside_the_references_intervals():
    ref = resolution_study.split_rates(_records(10, 10))
    assert ref["train"]["episodes"] == 20 and ref["train"]["success"][0] == 0.5
    lo, hi = ref["train"]["success"][1]
    assert lo < 0.5 < hi
    assert resolution_study.agrees(resolution_study.split_rates(_records(12, 9)), ref)
    assert not resolution_study.agrees(resolution_study.split_rates(_records(19, 10)), ref)  # 0.95 > Wilson high
    assert not resolution_study.agrees(resolution_study.split_rates(_records(10, 1)), ref)  # either split counts


@pytest.mark.slow
def test_bench_env_prints_the_capture_split_and_the_ratio(tmp_path, capsys):
    bench_env.main(
        [
            "--resolutions",
            "64x48",
            "--episodes",
            "2",
            "--no-maniskill",
            "--profile",
            "--code",
            bench_env.THIS_CHECKOUT,
            bench_env.THIS_CHECKOUT,
            "--out",
            str(tmp_path / "b.json"),
        ]
    )
    out = capsys.readouterr().out
    assert "| 64x48 |" in out and "capture / first code" in out
    assert "Capture profile at 64x48" in out and "| Position read-back |" in out


@pytest.mark.slow
def test_resolution_study_runs_every_policy_at_every_resolution(tmp_path, capsys):
    resolution_study.main(
        ["--policies", "oracle", "--resolutions", "96x72,64x48", "--episodes-per-category", "1", "--out", str(tmp_path)]
    )
    table = (tmp_path / "study.md").read_text()
    assert "| oracle | 96x72 |" in table and "| oracle | 64x48 |" in table
    assert (tmp_path / "64x48" / "oracle" / "episodes.jsonl").exists()


def test_perception_agreement_uses_the_references_bootstrap_intervals(tmp_path):
    import json

    import numpy as np

    rng = np.random.default_rng(0)
    for res, shift in (("640x480", 0.0), ("320x240", 0.002), ("240x180", 0.08)):
        folder = tmp_path / res / "test_seen"
        folder.mkdir(parents=True)
        rows = [
            {
                "key": f"Laptop/{k}",
                "category": "Laptop",
                "ackd": float(a) + shift,
                "add": float(a) + shift,
                "rr@0.1": 1.0,
                "rr@0.05": 1.0,
                "n_keypoints": 6,
            }
            for k, a in enumerate(rng.uniform(0.05, 0.15, 50))
        ]
        (folder / "pairs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    table = resolution_study.perception_table(tmp_path, ["640x480", "320x240", "240x180"])
    lines = {line.split(" | ")[0].strip("| "): line for line in table.splitlines()[2:]}
    assert lines["640x480"].endswith("| — |") and lines["320x240"].endswith("| yes |")
    assert lines["240x180"].endswith("| **no** |")
    assert resolution_study.perception_table(tmp_path, ["480x360", "640x480"]) is None  # no reference runs


def test_the_paired_test_sees_a_shift_the_intervals_hide():
    ref = [{"key": str(i), "category": "Door", "success": i < 10, "success_paper": i < 10} for i in range(20)]
    same = [dict(r) for r in ref]
    assert resolution_study.paired_p(same, ref) == 1.0
    worse = [{**r, "success": r["success"] and int(r["key"]) >= 6} for r in ref]  # 6 of 10 successes lost
    assert resolution_study.paired_p(worse, ref) == pytest.approx(2 * 0.5**6)  # two-sided sign test, 6 vs 0


def test_env_lifecycle_memory_cycles_an_env_of_the_mesh_source(capsys, monkeypatch):
    import gymnasium as gym
    from articulated_goal.eval.speed import env_lifecycle_memory

    made = []
    make = gym.make
    monkeypatch.setattr(gym, "make", lambda *a, **k: made.append(k["point_source"]) or make(*a, **k))
    env_lifecycle_memory.main(["--point-source", "mesh", "--cycles", "3", "--warmup", "0", "--resolution", "80x60"])
    assert made == ["mesh"] * 3
    assert "env (mesh source): 3 cycles" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        env_lifecycle_memory.main(["--subject", "scene", "--point-source", "mesh", "--cycles", "3", "--warmup", "0"])
    assert "--point-source applies to --subject env only" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_sb3_splits_a_training_step_into_env_rollout_and_epochs():
    row = bench_env.bench_sb3((64, 48), 32, 0, "mesh")
    parts = [row[k] for k in ("env_s_per_step", "rollout_policy_s_per_step", "train_s_per_step")]
    assert all(p > 0 for p in parts)
    assert sum(parts) == pytest.approx(1 / row["steps_per_s"])


def test_use_code_imports_the_project_from_the_other_checkout_only(tmp_path):
    """A measuring process has this checkout's benchmark script imported, and with it part of the project: the
    other checkout's modules must still be the ones every later import finds."""
    import subprocess
    import sys

    other = tmp_path / "other"
    (other / "articulated_goal").mkdir(parents=True)
    (other / "articulated_goal" / "__init__.py").write_text("")
    (other / "envs").mkdir()
    (other / "envs" / "__init__.py").write_text("")
    (other / "envs" / "marker.py").write_text("CHECKOUT = 'other'\n")
    script = (
        "import articulated_goal.eval.speed.bench_env, articulated_goal.common.cli\n"
        "from articulated_goal.eval.speed.checkouts import use_code\n"
        f"use_code({str(other)!r})\n"
        "import sys, articulated_goal.envs.marker as m\n"
        "print(m.CHECKOUT, sys.modules['articulated_goal.eval.speed.bench_env'].__file__)\n"
    )  # as pickle finds it
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "other" and out[1] == bench_env.__file__  # the benchmark script stays this checkout's


def test_a_measuring_process_exits_by_itself(tmp_path):
    """A benchmark's measuring process must exit by itself, running its finalizers: terminated while exiting (as
    leaving ``with Pool`` can) it kept the semaphores its work made, which the resource tracker reported as leaked
    at shutdown (``articulated-goal-bench-env --decisions``: 2 of them)."""
    import multiprocessing as mp

    from articulated_goal.eval.speed.checkouts import THIS_CHECKOUT, run_in_checkout

    ctx = mp.get_context("spawn")
    assert run_in_checkout(ctx, THIS_CHECKOUT, _mark_exit, (str(tmp_path / "ran"),)) == 1
    assert (tmp_path / "ran").read_text() == "exited"  # (a pool's terminate races the exit: it may not)


def _mark_exit(path: str) -> int:
    """Runs in the measuring process: writes ``path`` when the process exits normally (its finalizers run)."""
    from multiprocessing.util import Finalize

    Finalize(None, Path(path).write_text, args=("exited",), exitpriority=10)
    return 1
