"""Optional dependencies: the heavy packages a few features need are extras of the package (``setup.cfg``), and a
feature that needs one names the extra that installs it."""

from __future__ import annotations

import importlib
from types import ModuleType

DISTRIBUTION = "articulated-goal"
EXTRA_OF = {"open3d": "open3d", "mani_skill": "maniskill", "ray": "ray"}  # module -> extra


def require(module: str, feature: str, hint: str = "") -> ModuleType:
    """Import ``module`` for ``feature``, or raise ``ImportError`` whose one line names the extra to install."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        extra = EXTRA_OF[module.split(".")[0]]
        raise ImportError(
            f"{feature} needs {module.split('.')[0]}: pip install '{DISTRIBUTION}[{extra}]'"
            f"{' ' + hint if hint else ''} ({exc})"
        ) from exc
