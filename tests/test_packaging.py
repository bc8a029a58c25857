"""The package as a user installs it: one name in site-packages (``articulated_goal`` and its data package), usable
from a folder with its own ``envs/`` and ``eval/``, no CUDA package beside a CPU torch, no heavy extra by default;
installed into a fresh virtualenv it finds its checkpoints and runs the benchmark from its console script."""

import configparser
import os
import subprocess
import sys
import tarfile
import time
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SETUP = configparser.ConfigParser()
SETUP.read(ROOT / "setup.cfg")
TOP_LEVEL = {"articulated_goal", "articulated_goal_data"}
CUDA_PACKAGES = ("nvidia-", "triton", "cuda-")  # what pip pulls in with a CUDA build of torch
EXTRAS_ONLY = ("mani-skill", "mani_skill", "open3d", "ray")


def _scripts() -> list[str]:
    lines = SETUP["options.entry_points"]["console_scripts"].strip().splitlines()
    return [line.split("=")[0].strip() for line in lines]


def _requirements() -> list[str]:
    return [
        line.split(";")[0].strip()
        for line in SETUP["options"]["install_requires"].strip().splitlines()
        if line.strip() and not line.strip().startswith("#")
    ]


def test_every_package_folder_is_in_the_namespace():
    mapped = dict(line.split(" = ") for line in SETUP["options"]["package_dir"].strip().splitlines())
    listed = set(SETUP["options"]["packages"].split())
    found = {"articulated_goal", "articulated_goal_data"}
    for name, folder in mapped.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            found.add(".".join([name, *init.parent.relative_to(ROOT / folder).parts]))
    assert listed == found, f"setup.cfg packages: missing {sorted(found - listed)}, extra {sorted(listed - found)}"


def test_the_requirements_hold_no_cuda_package_and_no_extra():
    names = [r.split("=")[0].split(">")[0].split("<")[0].strip().lower() for r in _requirements()]
    assert not [n for n in names if n.startswith(CUDA_PACKAGES) or n.startswith(EXTRAS_ONLY)], names
    extras = SETUP["options.extras_require"]
    assert "mani-skill" in extras["maniskill"] and "open3d" in extras["open3d"]


def test_import_from_a_folder_with_its_own_envs_and_eval(tmp_path):
    for clash in ("envs", "eval", "baselines"):
        (tmp_path / clash).mkdir()
        (tmp_path / clash / "__init__.py").write_text("MINE = True\n")
    code = (
        "import gymnasium as gym, envs, eval\n"
        "assert envs.MINE and eval.MINE\n"
        "env = gym.make('articulated_goal:ArticulatedGoal-v0', split='test_unseen', categories=['Door'],"
        " camera_resolution=(80, 60))\n"
        "obs, info = env.reset(seed=0)\n"
        "import articulated_goal\n"
        "assert gym.make is not None and callable(articulated_goal.run_benchmark)\n"
        "assert callable(articulated_goal.register_policy) and articulated_goal.RecordEpisode\n"
        "print(type(env.unwrapped).__module__, obs['pointcloud'].shape)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split() == ["articulated_goal.envs.articulated_goal_env", "(5000,", "3)"]


def _wheel(tmp_path: Path, source: Path = ROOT) -> Path:
    """The wheel pip builds of ``source`` (the checkout, or an sdist), offline: no build isolation, no dependencies."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp_path / "dist"),
            str(source),
        ],
        check=True,
    )
    return next((tmp_path / "dist").glob("articulated_goal-*.whl"))


def _sdist(tmp_path: Path) -> Path:
    """The sdist setuptools builds of the checkout (its egg-info kept out of the checkout)."""
    subprocess.run(
        [
            sys.executable,
            "-c",
            "from setuptools import setup; setup()",
            "-q",
            "egg_info",
            "--egg-base",
            str(tmp_path),
            "sdist",
            "-d",
            str(tmp_path / "sdist"),
        ],
        cwd=ROOT,
        check=True,
    )
    return next((tmp_path / "sdist").glob("articulated[-_]goal-*.tar.gz"))


WHEEL_DATA = (
    "articulated_goal/py.typed",  # PEP 561: type checkers read the package's hints
    "articulated_goal/envs/shaders/depth_segmentation/gbuffer.frag",
    "articulated_goal/envs/shaders/depth_segmentation/gbuffer.vert",
    "articulated_goal_data/checkpoints/transporter_cpu.pt",
    "articulated_goal_data/checkpoints/sb3_ppo.zip",
    "articulated_goal_data/umpnet_manipulation_test.jsonl",
    "articulated_goal_data/UMPNET_LICENSE",
)


def _check_wheel(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == TOP_LEVEL, tops
    assert [d for d in WHEEL_DATA if d not in names] == []
    assert any(n.endswith((".dist-info/licenses/LICENSE", ".dist-info/LICENSE")) for n in names)


@pytest.mark.slow
def test_the_wheel_adds_only_the_namespace(tmp_path):
    _check_wheel(_wheel(tmp_path))


@pytest.mark.slow
def test_the_sdist_holds_the_docs_tests_and_data_and_builds_the_same_wheel(tmp_path):
    """``pip install`` of the sdist: it unpacks into a tree pip builds the wheel of, with every data file."""
    sdist = _sdist(tmp_path)
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    shipped = {
        "LICENSE",
        "README.md",
        "Makefile",
        "setup.cfg",
        "pyproject.toml",
        "MANIFEST.in",
        "docs/design.md",
        "docs/results.md",
        "docs/keypoint_noise.png",
        "tests/conftest.py",
        "tests/test_packaging.py",
        "tests/umpnet_pickles/umpnet_Box_0.pkl",
        "scripts/install_open3d_libs.sh",
        "envs/shaders/depth_segmentation/gbuffer.frag",
        "articulated_goal_data/checkpoints/transporter_cpu.pt",
        "articulated_goal_data/umpnet_manipulation_test.jsonl",
        "eval/run_benchmark.py",
    }
    assert sorted(shipped - names) == []
    assert not [n for n in names if n.startswith((".venv", "results/", "runs/", "data/"))]
    _check_wheel(_wheel(tmp_path, sdist))


def test_the_version_and_the_public_api_are_visible():
    import configparser

    import articulated_goal

    version = configparser.ConfigParser()
    version.read(ROOT / "setup.cfg")
    assert articulated_goal.__version__ == version["metadata"]["version"]
    assert {"run_benchmark", "register_policy", "RecordEpisode", "__version__"} <= set(dir(articulated_goal))
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


def _fresh_venv(tmp_path: Path) -> tuple[Path, dict[str, str], Path]:
    """A new venv, the environment to run it in (no PYTHONPATH, no checkpoint folder of the checkout) and a working
    folder outside the checkout."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "ARTICULATED_GOAL_CHECKPOINTS")}
    work = tmp_path / "elsewhere"
    work.mkdir()
    return venv, env, work


def _pip_install(py: Path, wheel: Path, work: Path, env: dict[str, str]) -> list[str]:
    """A CPU torch first, then the wheel with its dependencies resolved by pip; returns the installed packages."""
    torch_pin = f"torch=={__import__('torch').__version__.split('+')[0]}"  # the CPU build the project venv tested
    subprocess.run([py, "-m", "pip", "install", "-q", torch_pin], cwd=work, env=env, check=True)
    subprocess.run([py, "-m", "pip", "install", "-q", str(wheel)], cwd=work, env=env, check=True)
    installed = subprocess.check_output([py, "-m", "pip", "list", "--format=freeze"], env=env, text=True).lower()
    return [line.split("==")[0] for line in installed.split()]


def _python_output(py: Path, code: str, work: Path, env: dict[str, str]) -> str:
    """What ``code`` prints, run by the venv's ``py`` in ``work``."""
    return subprocess.check_output([py, "-c", code], cwd=work, env=env, text=True)


@pytest.mark.slow
def test_pip_install_into_a_fresh_venv_runs_the_benchmark_outside_the_checkout(tmp_path):
    """A CPU torch first, then the wheel with its dependencies resolved by pip, as the README tells a pip user."""
    wheel = _wheel(tmp_path)
    venv, env, work = _fresh_venv(tmp_path)
    py = venv / "bin" / "python"
    t0 = time.perf_counter()
    packages = _pip_install(py, wheel, work, env)
    assert not [p for p in packages if p.startswith(CUDA_PACKAGES)], packages
    assert not [p for p in packages if p.startswith(EXTRAS_ONLY)], packages
    where = _python_output(
        py,
        "import articulated_goal.eval.benchmark.registry as g, articulated_goal.common.resources as r; "
        "print(g.__file__); print(r.checkpoints_dir())",
        work,
        env,
    ).split()
    assert all(Path(p).is_relative_to(venv) for p in where), where  # the installed copy, not the checkout
    assert (Path(where[1]) / "transporter_cpu.pt").is_file()
    benchmark = [venv / "bin" / "articulated-goal-benchmark", "--policy", "keypoint", "--episodes-per-category", "1"]
    subprocess.run([*benchmark, "--categories", "Door", "--out", "out"], cwd=work, env=env, check=True)
    assert "| Door | 1 |" in (work / "out" / "summary.md").read_text()
    # Every console script is installed and its entry point loads (in one process: each would import torch).
    assert all((venv / "bin" / script).is_file() for script in _scripts())
    loaded = _python_output(
        py,
        "from importlib.metadata import entry_points; print(sum(callable("
        "e.load()) for e in entry_points(group='console_scripts') "
        "if e.name.startswith('articulated-goal-')))",
        work,
        env,
    )
    assert int(loaded) == len(_scripts())
    size = sum(f.stat().st_size for f in venv.rglob("*") if f.is_file() and not f.is_symlink())
    print(
        f"fresh venv: {len(packages)} packages, {size / 2**30:.2f} GiB; install, benchmark and "
        f"{len(_scripts())} entry points: {time.perf_counter() - t0:.0f} s"
    )


def test_registering_the_env_imports_neither_torch_nor_an_extra(tmp_path):
    code = (
        "import sys, articulated_goal\n"
        "print(sorted(m for m in ('torch', 'mani_skill', 'open3d', 'ray') if m in sys.modules))"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr[-2000:]
