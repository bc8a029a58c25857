"""Paths built from names that come from files (asset metadata, URDFs, specs, record names) stay under their roots:
a ``..`` or an absolute name in someone else's file must not make the suite read or write elsewhere."""

from __future__ import annotations

import os
from pathlib import Path


def inside(root: str | Path, path: str | Path, what: str) -> Path:
    """``path`` as given when, made absolute with its ``..`` resolved, it lies under ``root``; ``ValueError`` naming
    ``what`` otherwise. The names are resolved, not the links: a tree the user links together (an instance folder
    of symbolic links to a read-only copy) is theirs to build, a name in a file may not climb out of it."""
    base, resolved = Path(os.path.abspath(root)), Path(os.path.abspath(path))
    if not resolved.is_relative_to(base):
        raise ValueError(f"{what} leads outside {base} (to {resolved})")
    return Path(path)


def plain_name(name: object, what: str) -> str:
    """``name`` when it can name one file or folder (a non-empty string, no path separator, not ``.`` or ``..``);
    ``ValueError`` naming ``what`` otherwise."""
    if not isinstance(name, str) or not name or name in (".", "..") or "/" in name or "\\" in name or "\0" in name:
        raise ValueError(f"{what} must be a plain name (no path separators, not . or ..), got {name!r}")
    return name
