"""Other checkouts of the project measured by this one's speed benchmarks (``--code DIR ...``).

A benchmark runs each measurement in a fresh spawned process whose initializer makes ``articulated_goal`` that
checkout's package, so ``articulated_goal.envs``, ``articulated_goal.transporter``, … come from it. The benchmark
script itself must import the project only inside the functions it runs there.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import types
from collections.abc import Callable
from multiprocessing.context import BaseContext
from pathlib import Path
from typing import Any

THIS_CHECKOUT = str(Path(__file__).resolve().parents[1])
NAMESPACE = "articulated_goal"


def use_code(code: str) -> None:
    """Pool initializer: import the project from the checkout ``code``.

    A checkout of this layout has ``articulated_goal/``, whose subpackages are its top-level folders (setup.cfg
    maps them so when installed): the package is loaded from there with the checkout as a second search location.
    An older checkout has only the top-level packages, imported by their own names: it goes first on ``sys.path``
    and ``articulated_goal`` becomes a bare package over it, so this checkout's benchmark code runs on either.
    """
    # The spawned process has imported this checkout's benchmark script (its parent's main module imports it) and
    # with it part of the project (common.cli, common.progress, ...), whose packages would resolve every later import
    # of theirs here: all but the benchmark scripts are forgotten, so the project comes from ``code`` alone.
    for name in [n for n in sys.modules if n.startswith(NAMESPACE + ".") and not _benchmark_script(n)]:
        del sys.modules[name]
    root = Path(code).resolve()
    init = root / NAMESPACE / "__init__.py"
    if init.is_file():
        spec = importlib.util.spec_from_file_location(
            NAMESPACE, init, submodule_search_locations=[str(init.parent), str(root)]
        )
        if spec is None or spec.loader is None:
            raise RuntimeError(f"{init}: cannot be imported as the {NAMESPACE} package")
        module = importlib.util.module_from_spec(spec)
        sys.modules[NAMESPACE] = module
        spec.loader.exec_module(module)
    else:
        sys.path.insert(0, str(root))
        module = types.ModuleType(NAMESPACE)
        module.__path__ = [str(root)]
        sys.modules[NAMESPACE] = module


def run_in_checkout(context: BaseContext, code: str, function: Callable, args: tuple = ()) -> Any:
    """``function(*args)`` in a fresh process of ``context`` that imports the project from the checkout ``code``
    (:func:`use_code`). The process is let exit by itself: a pool's ``terminate`` (what leaving ``with Pool`` does)
    can kill it while it exits, holding the semaphores its work made, which the resource tracker then reports as
    leaked at shutdown."""
    pool = context.Pool(1, initializer=use_code, initargs=(code,))
    try:
        return pool.apply(function, args)
    finally:
        pool.close()
        pool.join()


def _benchmark_script(module: str) -> bool:
    """Whether ``module`` is one of the benchmark scripts (``eval/speed/bench_*.py``, this module): what runs the
    measurement, from this checkout, importing the project only inside the functions it runs."""
    return module == __name__ or module.startswith(f"{NAMESPACE}.eval.speed.bench_")


def commit_of(code: str) -> str:
    """Short commit hash of the checkout, ``+changes`` when tracked files differ from it."""
    out = subprocess.run(["git", "-C", code, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(
        ["git", "-C", code, "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True
    ).stdout.strip()
    return (out.stdout.strip() or "?") + ("+changes" if dirty else "")
