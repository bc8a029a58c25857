"""The package as a library: shipped checkpoints as package data, a console script for every CLI, the Python API
(``run_benchmark``, ``register_policy``) and the README's "add my own policy" example, scipy's intervals."""

import ast
import configparser
import re
from pathlib import Path

import numpy as np
import pytest
from articulated_goal.common.resources import CHECKPOINTS_ENV, checkpoints_dir, shipped_checkpoint
from articulated_goal.eval.benchmark import registry, run_benchmark
from articulated_goal.eval.metrics.summary import bootstrap_interval, read_episodes, wilson_interval
from articulated_goal.transporter.checkpoint import CheckpointError

ROOT = Path(__file__).resolve().parents[1]
SETUP = configparser.ConfigParser()
SETUP.read(ROOT / "setup.cfg")
EPISODE = dict(split="test_unseen", categories=["Door"], episodes_per_category=1, camera_resolution=(160, 120))


# ------------------------------------------------------------------------------------------------ checkpoints
def test_shipped_checkpoints_are_package_data_and_an_override_wins(tmp_path, monkeypatch):
    shipped = sorted(p.name for p in checkpoints_dir().iterdir() if p.suffix in (".pt", ".zip"))
    assert shipped == [
        "inverse.pt",
        "sb3_ppo.zip",
        "sb3_ppo_state.zip",
        "transporter_cpu.pt",
        "umpnet.pt",
        "where2act.pt",
    ]
    globs = [g.strip() for g in SETUP["options.package_data"]["articulated_goal_data"].split(",")]
    assert all(any(Path("checkpoints", name).match(g) for g in globs) for name in shipped)  # all go in the wheel
    monkeypatch.setenv(CHECKPOINTS_ENV, str(tmp_path))
    assert shipped_checkpoint("inverse.pt") == tmp_path / "inverse.pt"
    with pytest.raises(CheckpointError, match=str(tmp_path)):  # the learned baselines look there
        registry.policy_entry("inverse").factory(None, None, 0)


# ------------------------------------------------------------------------------------------------ console scripts
def _console_scripts() -> dict[str, str]:
    lines = SETUP["options.entry_points"]["console_scripts"].strip().splitlines()
    return dict(tuple(part.strip() for part in line.split("=")) for line in lines)


def test_every_cli_has_a_console_script_that_points_at_its_main():
    targets = set(_console_scripts().values())
    clis = set()
    for package in ("common", "envs", "transporter", "policies", "baselines", "eval"):
        for path in (ROOT / package).rglob("*.py"):
            text = path.read_text()
            if 'if __name__ == "__main__":' in text:
                module = ".".join(("articulated_goal",) + path.relative_to(ROOT).with_suffix("").parts)
                imported = re.search(r"^from (\S+) import main$", text, re.M)  # a script that runs another's main
                clis.add(f"{imported.group(1) if imported else module}:main")
    assert clis <= targets, f"CLIs without a console script: {sorted(clis - targets)}"
    for target in targets:
        module, func = target.split(":")
        tree = ast.parse((ROOT / (module.removeprefix("articulated_goal.").replace(".", "/") + ".py")).read_text())
        assert func in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}, target
    assert all(name.startswith("articulated-goal-") for name in _console_scripts())


# ------------------------------------------------------------------------------------------------ Python API
class StayPut:
    """A policy that presses on the first point and drags nothing: a short, deterministic episode."""

    def seed(self, seed):
        pass

    def reset(self, obs, info):
        pass

    def act(self, obs):
        return np.concatenate([obs["pointcloud"][0], np.zeros(3)])


def stay_put(env, checkpoint, seed):
    return StayPut()


@pytest.fixture
def registered():
    registry.register_policy("test-stay-put", stay_put, {"num_points": 256}, "does nothing")
    yield "test-stay-put"
    registry.POLICIES.pop("test-stay-put")


def test_a_registered_policy_runs_through_the_api_and_the_cli(registered, tmp_path):
    rows = run_benchmark.run_benchmark(registered, out=tmp_path / "api", record=tmp_path / "rec", **EPISODE)
    assert [r["category"] for r in rows] == ["Door", "Mean test", "Mean all"] and rows[0]["episodes"] == 1
    (record,) = read_episodes(tmp_path / "api")
    assert record["policy"] == registered and record["steps"] == record["max_steps"]
    assert sorted(p.name for p in (tmp_path / "rec").iterdir()) == ["test_unseen_Door_0.gif", "test_unseen_Door_0.npz"]
    run_benchmark.main(
        [
            "--policy",
            registered,
            "--split",
            "test_unseen",
            "--categories",
            "Door",
            "--episodes-per-category",
            "1",
            "--camera-resolution",
            "160x120",
            "--out",
            str(tmp_path / "cli"),
        ]
    )
    assert read_episodes(tmp_path / "cli")[0]["normalized_distance"] == record["normalized_distance"]


def test_register_policy_and_run_benchmark_refuse_bad_input(registered, tmp_path):
    with pytest.raises(ValueError, match="already registered"):
        registry.register_policy(registered, stay_put)
    with pytest.raises(TypeError, match="callable"):
        registry.register_policy("test-other", "not a function")
    with pytest.raises(ValueError, match="unknown policy 'telepathy'"):
        run_benchmark.run_benchmark("telepathy", out=tmp_path)
    with pytest.raises(ValueError, match="unknown split"):
        run_benchmark.run_benchmark(registered, split="test", out=tmp_path)
    registry.register_policy("test-lambda", lambda env, checkpoint, seed: StayPut())
    try:
        with pytest.raises(ValueError, match="module-level function"):
            run_benchmark.run_benchmark("test-lambda", workers=2, out=tmp_path)
    finally:
        registry.POLICIES.pop("test-lambda")
    entry = registry.PolicyEntry(lambda env, checkpoint, seed: object())
    with pytest.raises(ValueError, match="lacks the Policy methods"):
        registry.build_policy(entry, None)


def test_the_readme_python_example_runs(tmp_path, monkeypatch):
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("**…add my own policy?**") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    try:
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    finally:
        registry.POLICIES.pop("push-anywhere", None)
    assert (tmp_path / "results/benchmark/push-anywhere/summary.md").is_file()


# ------------------------------------------------------------------------------------------------ intervals
def test_scipy_intervals_give_the_numbers_of_the_former_hand_written_ones():
    # Outputs of the hand-written Wilson interval (z = 1.959964) and seeded percentile bootstrap they replace.
    wilson = {
        (0, 1): (0.0, 0.7934506882081973),
        (1, 1): (0.2065493117918027, 1.0),
        (0, 20): (0.0, 0.16112516018512965),
        (20, 20): (0.8388748398148705, 1.0),
        (7, 10): (0.3967781453459709, 0.892208733443606),
        (3, 10): (0.10779126655639398, 0.6032218546540291),
        (11, 19): (0.362759033831258, 0.7685810883382846),
        (50, 100): (0.40383152963549296, 0.596168470364507),
    }
    for (k, n), expected in wilson.items():
        assert wilson_interval(k, n) == pytest.approx(expected, abs=1e-8)  # z to 7 digits before, exact now
    bootstrap = {
        (0.5,): (0.5, 0.5),
        (0.1, 0.9): (0.1, 0.9),
        (0.0, 0.2, 0.4, 1.0, 0.03): (0.052, 0.68),
        tuple(np.linspace(0, 1, 20) ** 2): (0.2067832409972299, 0.4806232686980608),
    }
    for values, expected in bootstrap.items():
        assert bootstrap_interval([float(v) for v in values]) == pytest.approx(expected, abs=1e-12)
    assert all(np.isnan(wilson_interval(0, 0))) and all(np.isnan(bootstrap_interval([])))
