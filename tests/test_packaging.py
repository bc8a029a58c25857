"""The package installed as a user would (``pip install .`` into a fresh virtualenv, run outside the checkout) finds
its checkpoints and runs the benchmark from its console script; every console script starts."""
import configparser
import os
import site
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _scripts() -> list[str]:
    setup = configparser.ConfigParser()
    setup.read(ROOT / "setup.cfg")
    lines = setup["options.entry_points"]["console_scripts"].strip().splitlines()
    return [line.split("=")[0].strip() for line in lines]


@pytest.mark.slow
def test_pip_install_into_a_fresh_venv_runs_the_benchmark_outside_the_checkout(tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    # A venv made from the project's venv sees the base interpreter's packages, not the project venv's: reuse those
    # (pip and setuptools included, so the venv's own older copies cannot shadow them) through a .pth. Nothing is
    # downloaded: --no-deps, --no-build-isolation and no index.
    purelib = subprocess.check_output([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                      text=True).strip()
    Path(purelib, "_project_dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "ARTICULATED_GOAL_CHECKPOINTS")}
    env["PIP_NO_INDEX"] = "1"
    work = tmp_path / "elsewhere"
    work.mkdir()
    t0 = time.perf_counter()
    subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", str(ROOT)], cwd=work,
                   env=env, check=True)
    where = subprocess.check_output([py, "-c", "import eval.registry, common.resources as r; "
                                     "print(eval.registry.__file__); print(r.checkpoints_dir())"],
                                    cwd=work, env=env, text=True).split()
    assert all(Path(p).is_relative_to(venv) for p in where), where  # the installed copy, not the checkout
    assert (Path(where[1]) / "transporter_cpu.pt").is_file()
    subprocess.run([venv / "bin" / "articulated-goal-benchmark", "--policy", "keypoint", "--episodes-per-category",
                    "1", "--categories", "Door", "--out", "out"], cwd=work, env=env, check=True)
    assert "| Door | 1 |" in (work / "out" / "summary.md").read_text()
    # Every console script is installed and its entry point loads (in one process: each would import torch).
    assert all((venv / "bin" / script).is_file() for script in _scripts())
    loaded = subprocess.check_output([py, "-c", "from importlib.metadata import entry_points; print(sum(callable("
                                      "e.load()) for e in entry_points(group='console_scripts') "
                                      "if e.name.startswith('articulated-goal-')))"], cwd=work, env=env, text=True)
    assert int(loaded) == len(_scripts())
    print(f"install, benchmark and {len(_scripts())} entry points: {time.perf_counter() - t0:.0f} s")
