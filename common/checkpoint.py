"""One checkpoint file: config, weights and metadata (docs/design.md §3.5), plus the optimizer state of a run's last
save; the same layout for every learned model of the suite, told apart by a format tag.

Layout: {"format", "version", "config" (a plain dict), "model" (state_dict), "meta" {data, git_commit, step, wall_s,
metrics, ...}, optionally "train_state" {optimizer, step, best_val, ...}}. Only tensors and plain Python values are
stored, so files load with ``weights_only=True``. Anything unreadable, of another format or version, or whose
weights do not fit its config raises :class:`CheckpointError` naming the file and the problem. A checkpoint is a zip
archive, so :func:`check_archive` bounds what loading it inflates (``common/limits.py``) before a byte of it is read;
weights that are not finite numbers are refused at load, not at the first action.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any, TypeVar

import torch
from articulated_goal.common.limits import MAX_CHECKPOINT_MEMBER_BYTES, MAX_CHECKPOINT_TOTAL_BYTES, MiB

VERSION = 1
M = TypeVar("M", bound=torch.nn.Module)  # the model class a checkpoint's build function makes


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used: corrupt, foreign, or incompatible with this code."""


def save_model_checkpoint(
    path: str | Path, fmt: str, model: torch.nn.Module, config: dict, meta: dict, train_state: dict | None = None
) -> None:
    """Write any model's checkpoint in this layout under format tag ``fmt``, atomically (temporary file, then
    rename), so an interrupted save never leaves a broken file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": fmt,
        "version": VERSION,
        "config": config,
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "meta": meta,
    }
    if train_state is not None:
        payload["train_state"] = train_state
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def check_archive(source: str | Path | IO[bytes], name: str | Path) -> None:
    """Refuse (``CheckpointError`` naming ``name`` and the member) a zip archive whose central directory declares a
    member or a total past ``MAX_CHECKPOINT_MEMBER_BYTES`` / ``MAX_CHECKPOINT_TOTAL_BYTES``, or that is not a zip
    archive: checked before anything is inflated, since readers (``zipfile``, ``torch.load``) allocate a member's
    declared size and inflate it whole. Neither reads past a member's declared size, so the declared sizes bound
    what loading the file takes."""
    try:
        with zipfile.ZipFile(source) as archive:
            members = archive.infolist()
    except (zipfile.BadZipFile, OSError, ValueError) as exc:  # ValueError: a negative offset in a damaged directory
        raise CheckpointError(f"{name}: not a readable checkpoint (not a zip archive: {exc})") from exc
    check_members(members, name)


def check_members(members: list[zipfile.ZipInfo], name: str | Path) -> None:
    """:func:`check_archive` of an archive already open, given its central directory (``ZipFile.infolist()``)."""
    for member in members:
        if member.file_size > MAX_CHECKPOINT_MEMBER_BYTES:
            raise CheckpointError(
                f"{name}: member {member.filename!r} inflates to {member.file_size / MiB:.0f} MiB, "
                f"past the limit of {MAX_CHECKPOINT_MEMBER_BYTES // MiB} MiB per member "
                f"(common/limits.py)"
            )
    total = sum(member.file_size for member in members)
    if total > MAX_CHECKPOINT_TOTAL_BYTES:
        raise CheckpointError(
            f"{name}: its {len(members)} members inflate to {total / MiB:.0f} MiB, past the limit "
            f"of {MAX_CHECKPOINT_TOTAL_BYTES // MiB} MiB per checkpoint (common/limits.py)"
        )


def check_finite(name: str | Path, weights: Mapping[str, Any]) -> None:
    """Refuse (``CheckpointError`` naming ``name`` and the tensor) weights holding NaN or infinity: a model built
    from them would act on NaNs, far from the file."""
    for key, value in weights.items():
        if isinstance(value, torch.Tensor) and value.is_floating_point() and not bool(torch.isfinite(value).all()):
            raise CheckpointError(f"{name}: weight {key!r} holds NaN or infinite values")


def read_model_checkpoint(path: str | Path, fmt: str) -> dict[str, Any]:
    """The payload of a checkpoint of format ``fmt``, validated; ``CheckpointError`` naming the file and problem."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    check_archive(path, path)  # torch.save writes zip archives; the legacy format declares its sizes in the pickle
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types (pickle, zip, EOF, unsupported global) for a bad file
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {first_line})") from exc
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        found = payload.get("format") if isinstance(payload, dict) else None
        raise CheckpointError(
            f"{path}: not a {fmt} checkpoint (format {found!r}: a bare state_dict or another model's file?)"
        )
    if payload.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {payload.get('version')!r}, this code reads {VERSION}")
    for key in ("config", "model", "meta"):
        if key not in payload:
            raise CheckpointError(f"{path}: checkpoint has no {key!r} entry")
    if not isinstance(payload["model"], dict):
        raise CheckpointError(f"{path}: its 'model' entry is a {type(payload['model']).__name__}, not a state_dict")
    check_finite(path, payload["model"])
    return payload


def load_model_checkpoint(path: str | Path, fmt: str, build: Callable[[dict], M]) -> tuple[M, dict]:
    """(model in eval mode, payload) of a checkpoint; ``build(config)`` makes the empty model."""
    payload = read_model_checkpoint(path, fmt)
    try:
        model = build(payload["config"])
    except (ValueError, TypeError, KeyError) as exc:  # a config of other fields, or a size past common/limits.py
        raise CheckpointError(f"{path}: incompatible config ({exc})") from exc
    try:
        model.load_state_dict(payload["model"])
    except (RuntimeError, ValueError, TypeError, KeyError) as exc:
        raise CheckpointError(f"{path}: weights do not match the stored config ({exc})") from exc
    return model.eval(), payload


def git_commit(repo: str | Path | None = None) -> str | None:
    """The checkout's HEAD commit, read from ``.git`` directly (no git process), or None outside a checkout; a
    ``git worktree`` checkout's ``.git`` file points at its own HEAD and at the shared refs."""
    git = Path(repo or Path(__file__).resolve().parents[1]) / ".git"
    try:
        if git.is_file():  # a worktree: "gitdir: <main>/.git/worktrees/<name>", whose commondir holds the refs
            git = Path(git.read_text().strip().removeprefix("gitdir: "))
        common = git / (git / "commondir").read_text().strip() if (git / "commondir").is_file() else git
        head = (git / "HEAD").read_text().strip()
        if not head.startswith("ref: "):
            return head
        ref = head[5:]
        if (common / ref).is_file():
            return (common / ref).read_text().strip()
        for line in (common / "packed-refs").read_text().splitlines():
            if line.endswith(" " + ref):
                return line.split()[0]
    except OSError:
        return None
    return None
