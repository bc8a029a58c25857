"""The bundled procedural assets: one generator module per category, deterministic in (category, id), cached."""

from __future__ import annotations

import hashlib
import importlib
import os
import re
import zlib
from pathlib import Path

import numpy as np
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec
from articulated_goal.envs.categories import check_category

ASSET_FORMAT = "v1"
GENERATORS = Path(__file__).resolve().parent / "generators"  # one module per category of envs/categories.py


def _source_digest() -> str:
    """A digest of the generator and writer sources: editing any of them invalidates the cache by itself."""
    here = GENERATORS.parent
    h = hashlib.sha1()
    for path in sorted([here / "urdf_writer.py", here / "procedural.py", *GENERATORS.glob("*.py")]):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:10]


ASSET_VERSION = f"{ASSET_FORMAT}-{_source_digest()}"


def generator_module(category: str) -> str:
    """The name of ``category``'s generator module, ``generators/<name>.py``: the category in snake case
    (``CoffeeMachine``: ``coffee_machine``, ``USB``: ``usb``), so a new category needs no list of modules."""
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", category).lower()


def default_cache_root() -> Path:
    """Where bundled assets are generated: ``$ARTICULATED_GOAL_ASSETS`` or ``~/.cache/articulated_goal/assets``."""
    base = os.environ.get("ARTICULATED_GOAL_ASSETS")
    root = Path(base) if base else Path.home() / ".cache" / "articulated_goal" / "assets"
    return root / ASSET_VERSION


def instance_seed(category: str, instance_id: int) -> int:
    """A stable seed for (category, id), independent of Python's hash randomization."""
    return zlib.crc32(f"{category}/{int(instance_id)}".encode())


def build_spec(category: str, instance_id: int) -> ArticulationSpec:
    """Run the category's generator for one instance (no disk I/O)."""
    check_category(category)
    name = generator_module(category)
    if not (GENERATORS / f"{name}.py").is_file():
        raise RuntimeError(
            f"category {category!r} (envs/categories.py) has no generator: {GENERATORS / name}.py is missing"
        )
    module = importlib.import_module(f"{__package__}.generators.{name}")
    spec = module.build(np.random.default_rng(instance_seed(category, instance_id)))
    if not spec.movable_links():
        raise RuntimeError(f"generator for {category} produced no movable joint (instance {instance_id})")
    return spec


def ensure_instance(category: str, instance_id: int, root: str | os.PathLike | None = None) -> Path:
    """Return the folder of a bundled instance, generating it on first use."""
    root = Path(root) if root is not None else default_cache_root()
    folder = root / category / str(int(instance_id))
    if not (folder / "mobility.urdf").exists():
        try:
            build_spec(category, instance_id).write(
                folder,
                {
                    "seed": instance_seed(category, instance_id),
                    "instance": str(instance_id),
                    "asset_version": ASSET_VERSION,
                },
            )
        except OSError as exc:  # a file, a read-only place, a full disk: one line naming what to change
            where = (
                f"ARTICULATED_GOAL_ASSETS={os.environ['ARTICULATED_GOAL_ASSETS']}"
                if root == default_cache_root() and os.environ.get("ARTICULATED_GOAL_ASSETS")
                else str(root)
            )
            raise ValueError(
                f"cannot write the bundled assets under {where} ({exc.strerror}: {exc.filename}); "
                f"point ARTICULATED_GOAL_ASSETS at a writable folder"
            ) from None
    return folder
