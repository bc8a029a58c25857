"""What a run leaves and says when its surroundings fail: temporary files of killed processes are swept, a full disk
is one line naming the file and leaves no temporary file, and tools given a missing data folder or an unwritable
asset cache say so in one line (docs/robustness.md)."""

import errno
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from types import SimpleNamespace

import pytest
from articulated_goal.common import jobs
from articulated_goal.envs.assets import loader
from articulated_goal.eval.benchmark import run_benchmark

ROOT = Path(__file__).resolve().parents[1]
SMALL = [
    "--policy",
    "random-action",
    "--split",
    "test_unseen",
    "--categories",
    "Door",
    "--episodes-per-category",
    "1",
    "--resolution",
    "64x48",
]


def _one_line_error(argv: list[str], cwd: Path = ROOT, **env: str) -> subprocess.CompletedProcess:
    """Run a command; assert it fails with one line of error on stderr's end and no traceback."""
    proc = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=300, env={**os.environ, **env})
    assert proc.returncode != 0, proc
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


# --------------------------------------------------------------------------- the untextured copies of a killed run
KILLED_WITH_A_COPY = """
import os, signal, sys
from pathlib import Path
from articulated_goal.envs.assets.loader import untextured_copy
print(untextured_copy(Path(sys.argv[1])).parent, flush=True)
os.kill(os.getpid(), signal.SIGKILL)  # no exit handler runs
"""


def test_a_killed_process_s_untextured_folder_is_swept_by_the_next_and_a_live_one_s_kept(tmp_path, monkeypatch):
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", None)  # gettempdir() reads TMPDIR again
    mesh = tmp_path / "m.obj"
    mesh.write_text("mtllib gone.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    killed = subprocess.run(
        [sys.executable, "-c", KILLED_WITH_A_COPY, str(mesh)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=os.environ.copy(),
        timeout=120,
    )
    assert killed.returncode == -signal.SIGKILL
    orphan = Path(killed.stdout.strip())
    assert orphan.is_dir() and orphan.parent == tmp_path  # what the kill left (nothing removed it, before)
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        alive = tmp_path / f"{loader.UNTEXTURED_PREFIX}{live.pid}_abcd1234"
        alive.mkdir()
        monkeypatch.setattr(loader, "_untextured_folder", [])  # this process's first copy
        copy = loader.untextured_copy(mesh)
        assert not orphan.exists() and alive.is_dir()  # the dead owner's swept, the live owner's untouched
        assert copy.parent.name.startswith(f"{loader.UNTEXTURED_PREFIX}{os.getpid()}_")
    finally:
        live.kill()
        live.wait()


# ------------------------------------------------------------------------------------------------- a full disk
def _disk_full(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_leaves_no_temporary_file_and_the_old_file_as_it_was(tmp_path, monkeypatch):
    path = tmp_path / "config.json"
    path.write_text("old")
    monkeypatch.setattr(os, "fsync", _disk_full)
    with pytest.raises(OSError, match=f"^cannot write {path} \\(No space left on device\\)$") as exc:
        jobs.write_atomic(path, b"new")
    assert exc.value.errno == errno.ENOSPC
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.json"] and path.read_text() == "old"


def test_a_full_disk_is_one_line_naming_the_file_and_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(os, "fsync", _disk_full)
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        run_benchmark.main([*SMALL, "--out", str(out)])
    assert exc.value.code == f"error: cannot write {out / 'config.json'} (No space left on device)"
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]
    assert "Traceback" not in capsys.readouterr().err


def test_a_disk_that_fills_mid_run_is_one_line_and_the_rerun_resumes(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    argv = [*SMALL, "--episodes-per-category", "2", "--out", str(out)]
    real_fsync, appended = os.fsync, []

    def fsync_of_the_second_record(fd: int) -> None:  # the disk is full once the first record is in
        if os.readlink(f"/proc/self/fd/{fd}").endswith("episodes.jsonl"):
            appended.append(fd)
            if len(appended) > 1:
                _disk_full()
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync_of_the_second_record)
    with pytest.raises(SystemExit) as exc:
        run_benchmark.main(argv)
    assert exc.value.code.startswith(
        f"error: cannot write {out / 'episodes.jsonl'} (No space left on device); the records before it are kept"
    )
    assert "Traceback" not in capsys.readouterr().err
    monkeypatch.setattr(os, "fsync", real_fsync)
    run_benchmark.main(argv)  # room again: the torn second line set aside, the episode run again
    records = [line for line in (out / "episodes.jsonl").read_text().splitlines() if line]
    assert len(records) == 2


# ------------------------------------------------------------------------------- folders and caches that are not
def test_an_asset_cache_variable_naming_a_file_is_one_line_naming_the_variable(tmp_path):
    not_a_folder = tmp_path / "assets"
    not_a_folder.write_text("a file")
    proc = _one_line_error(
        [sys.executable, "eval/run_benchmark.py", *SMALL, "--out", str(tmp_path / "run")],
        ARTICULATED_GOAL_ASSETS=str(not_a_folder),
    )
    assert (
        proc.stderr.strip()
        .splitlines()[-1]
        .startswith(
            f"error: cannot write the bundled assets under ARTICULATED_GOAL_ASSETS={not_a_folder} (Not a directory"
        )
    )


def test_an_unwritable_asset_cache_is_one_line_naming_the_variable(tmp_path, monkeypatch):
    """A read-only place (simulated: this test may run as root, whom permissions do not stop)."""
    from articulated_goal.envs.assets import procedural

    monkeypatch.setenv("ARTICULATED_GOAL_ASSETS", str(tmp_path / "read-only"))

    def read_only(*args, **kwargs):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(tmp_path / "read-only"))

    monkeypatch.setattr(procedural, "build_spec", lambda category, instance: SimpleNamespace(write=read_only))
    with pytest.raises(
        ValueError,
        match=f"^cannot write the bundled assets under ARTICULATED_GOAL_ASSETS="
        f"{tmp_path / 'read-only'} \\(Permission denied: .*\\); point "
        f"ARTICULATED_GOAL_ASSETS at a writable folder$",
    ):
        procedural.ensure_instance("Door", 0)


def test_train_inverse_without_its_data_folder_is_one_usage_line(tmp_path):
    proc = _one_line_error(
        [
            sys.executable,
            "-m",
            "articulated_goal.baselines.inverse.train",
            "--data",
            str(tmp_path / "missing"),
            "--out",
            str(tmp_path / "run"),
        ]
    )
    assert proc.returncode == 2
    assert (
        proc.stderr.strip()
        .splitlines()[-1]
        .startswith(
            f"articulated-goal-train-inverse: error: --data: {tmp_path / 'missing'}: no ep_*.npz interaction files"
        )
    )


def test_plot_transporter_without_arguments_is_one_usage_line(tmp_path):
    proc = _one_line_error([sys.executable, "-m", "articulated_goal.eval.plots.plot_transporter"], cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.startswith("usage: articulated-goal-plot-transporter")
    assert proc.stderr.strip().splitlines()[-1] == (
        "articulated-goal-plot-transporter: error: --data: sequence root data/perception/test_unseen: no such "
        "directory (make it with articulated-goal-make-dataset)"
    )
