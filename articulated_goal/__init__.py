"""articulated-goal: goal-conditioned articulated-object manipulation on SAPIEN 3 and the 3D Implicit Transporter.

Importing the package registers ``ArticulatedGoal-v0`` with Gymnasium, so both ``import articulated_goal;
gym.make("ArticulatedGoal-v0")`` and ``gym.make("articulated_goal:ArticulatedGoal-v0")`` work. The subpackages are
the repository's top-level folders (``envs``, ``transporter``, ``policies``, ``baselines``, ``eval``, ``common``),
mapped under this name by ``setup.cfg``; the Python API is loaded on first use, so registering the env imports
neither torch nor the policies.
"""

from __future__ import annotations

from importlib import metadata

from articulated_goal.envs import ENV_ID  # registers the env

try:
    __version__ = metadata.version("articulated-goal")
except metadata.PackageNotFoundError:  # imported from a checkout that was never installed
    __version__ = "0+unknown"

__all__ = ["ENV_ID", "RecordEpisode", "__version__", "register_policy", "run_benchmark"]
_API = {
    "run_benchmark": "articulated_goal.eval.benchmark.run_benchmark",
    "register_policy": "articulated_goal.eval.benchmark.registry",
    "RecordEpisode": "articulated_goal.envs.recording",
}


def __getattr__(name: str):
    if name in _API:
        import importlib

        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'articulated_goal' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The public API (the lazily loaded names too) beside the module's own names."""
    return sorted(set(globals()) | set(__all__))
