"""Shared fixtures: environments are expensive to build (SAPIEN compiles shaders once per process); scripts that may
hang run in a process of their own."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import articulated_goal.envs  # noqa: F401  (registers ArticulatedGoal-v0)
import gymnasium as gym
import pytest
from articulated_goal.common.cli import setup_logging


@pytest.fixture(autouse=True)
def console_logging():
    """The library's log lines on the console at INFO, as a console script sets them up, before every test (a test
    of ``--quiet`` leaves no quieter level behind)."""
    setup_logging()


@pytest.fixture(scope="session")
def door_env():
    env = gym.make(
        "ArticulatedGoal-v0", split="test_unseen", categories=["Door"], privileged=True, camera_resolution=(320, 240)
    )
    yield env
    env.close()


@pytest.fixture(scope="session")
def fridge_env():
    env = gym.make(
        "ArticulatedGoal-v0", split="test_seen", categories=["Refrigerator"], privileged=True, render_mode="rgb_array"
    )
    yield env
    env.close()


@pytest.fixture
def run_script():
    """``run_script(code, *args, timeout=s)``: the output of ``python -c code args`` run in a session of its own;
    fails the test if it exits non-zero, runs past ``timeout`` (a hang: it is killed) or leaves a process behind."""
    return _script


def _script(code: str, *args: str, timeout: float) -> str:
    """Run ``code`` in a Python process of its own session; fail if it (or a process it left) outlives ``timeout``."""
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *args],
        cwd=root,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail(f"still running after {timeout} s (a hang):\n{out}")
    finally:
        left = _wait_for_group_end(proc.pid)
        if left:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, out
    assert not left, "a process of the script outlived it"
    return out


def _wait_for_group_end(pgid: int, seconds: float = 10.0) -> bool:
    """Whether a process of group ``pgid`` is still alive after ``seconds``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return False
        time.sleep(0.1)
    return True
