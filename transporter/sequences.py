"""The on-disk format of perception sequences (docs/design.md §3.4) and the functions that list and read them.

One ``.npz`` file per sequence at ``<root>/<Category>/<instance>_<k>.npz`` (k = sequence index within the instance),
written by ``transporter.make_dataset``. Keys (T frames, N points per frame, J active joints):

- ``points`` (T, N, 3) float16: world-frame fused cloud of the three cameras, sampled to N points (float16 keeps
  ~1 mm resolution at the scene's 1–2 m scale and halves the size; :func:`load_sequence` returns float32);
- ``link_index`` (T, N) int16: the env's part label per point (``part_of_link``: index of the moving link that
  carries it, -1 for the static base);
- ``qpos`` (T, J) float32: all active joint values;
- ``moving_link_pose`` (T, 4, 4) float32: world pose of the swept joint's child link;
- ``joint_index`` int: the swept active joint; ``moving_link`` int: its child link index (the label used in
  ``link_index``); ``joint_type`` str: 'revolute' | 'prismatic';
- ``category`` str, ``instance`` str, ``yaw`` float (radians), ``fractions`` (T,) float32: the swept joint's value
  per frame as a fraction of its range.
"""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np
from articulated_goal.common.paths import inside

ARRAY_KEYS = ("points", "link_index", "qpos", "moving_link_pose", "fractions")
SCALAR_KEYS = ("joint_index", "moving_link", "joint_type", "category", "instance", "yaw")
SEQUENCE_KEYS = ARRAY_KEYS + SCALAR_KEYS
SUFFIX = ".npz"


def sequence_path(root: str | Path, category: str, instance: str, k: int) -> Path:
    """Where sequence ``k`` of (category, instance) lives under ``root``; ``ValueError`` for names that lead out."""
    return inside(
        root,
        Path(root) / category / f"{instance}_{int(k)}{SUFFIX}",
        f"sequence file of category {category!r}, instance {instance!r}",
    )


def list_sequences(root: str | Path, categories: list[str] | tuple[str, ...] | None = None) -> list[Path]:
    """All sequence files under ``root`` (optionally only ``categories``), sorted by path."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"sequence root {root}: no such directory")
    if categories is None:
        dirs = [d for d in root.iterdir() if d.is_dir()]
    else:
        dirs = [root / c for c in categories]
        missing = [str(d) for d in dirs if not d.is_dir()]
        if missing:
            raise FileNotFoundError(f"sequence root {root}: no folder for categories {missing}")
    return sorted(p for d in dirs for p in d.glob(f"*{SUFFIX}") if not p.name.startswith("."))


def load_sequence(path: str | Path) -> dict:
    """Read one sequence as numpy arrays (points as float32) and Python scalars; ``ValueError`` if corrupt."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such sequence file")
    try:
        with np.load(path, allow_pickle=False) as f:
            missing = [k for k in SEQUENCE_KEYS if k not in f.files]
            raw = {k: f[k] for k in SEQUENCE_KEYS if k in f.files}
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as exc:
        raise ValueError(f"{path}: unreadable sequence file ({exc})") from exc
    if missing:
        raise ValueError(f"{path}: not a sequence file, missing keys {missing}")
    out = {
        "points": raw["points"].astype(np.float32),
        "link_index": raw["link_index"].astype(np.int64),
        "qpos": raw["qpos"].astype(np.float32),
        "moving_link_pose": raw["moving_link_pose"].astype(np.float32),
        "fractions": raw["fractions"].astype(np.float32),
        "joint_index": int(raw["joint_index"]),
        "moving_link": int(raw["moving_link"]),
        "joint_type": str(raw["joint_type"]),
        "category": str(raw["category"]),
        "instance": str(raw["instance"]),
        "yaw": float(raw["yaw"]),
    }
    t = out["points"].shape[0]
    shapes_ok = (
        out["points"].ndim == 3
        and out["points"].shape[2] == 3
        and out["link_index"].shape == out["points"].shape[:2]
        and out["qpos"].ndim == 2
        and out["qpos"].shape[0] == t
        and out["moving_link_pose"].shape == (t, 4, 4)
        and out["fractions"].shape == (t,)
    )
    if not shapes_ok:
        raise ValueError(f"{path}: inconsistent shapes { {k: tuple(out[k].shape) for k in ARRAY_KEYS} }")
    return out


def save_sequence(path: str | Path, seq: dict) -> None:
    """Write ``seq`` atomically (temporary file, then rename) so an interrupted run never leaves a half file."""
    path = Path(path)
    missing = [k for k in SEQUENCE_KEYS if k not in seq]
    if missing:
        raise ValueError(f"{path}: sequence is missing keys {missing}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{SUFFIX}")
    arrays = {
        "points": np.asarray(seq["points"], dtype=np.float16),
        "link_index": np.asarray(seq["link_index"], dtype=np.int16),
        "qpos": np.asarray(seq["qpos"], dtype=np.float32),
        "moving_link_pose": np.asarray(seq["moving_link_pose"], dtype=np.float32),
        "fractions": np.asarray(seq["fractions"], dtype=np.float32),
        "joint_index": np.int64(seq["joint_index"]),
        "moving_link": np.int64(seq["moving_link"]),
        "joint_type": np.str_(seq["joint_type"]),
        "category": np.str_(seq["category"]),
        "instance": np.str_(seq["instance"]),
        "yaw": np.float64(seq["yaw"]),
    }
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    tmp.replace(path)
