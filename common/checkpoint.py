"""One checkpoint file: config, weights and metadata (docs/design.md §3.5), plus the optimizer state of a run's last
save; the same layout for every learned model of the suite, told apart by a format tag.

Layout: {"format", "version", "config" (a plain dict), "model" (state_dict), "meta" {data, git_commit, step, wall_s,
metrics, ...}, optionally "train_state" {optimizer, step, best_val, ...}}. Only tensors and plain Python values are
stored, so files load with ``weights_only=True``. Anything unreadable, of another format or version, or whose
weights do not fit its config raises :class:`CheckpointError` naming the file and the problem.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable

import torch

VERSION = 1


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used: corrupt, foreign, or incompatible with this code."""


def save_model_checkpoint(path: str | Path, fmt: str, model: torch.nn.Module, config: dict, meta: dict,
                          train_state: dict | None = None) -> None:
    """Write any model's checkpoint in this layout under format tag ``fmt``, atomically (temporary file, then
    rename), so an interrupted save never leaves a broken file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": fmt, "version": VERSION, "config": config,
               "model": {k: v.detach().cpu() for k, v in model.state_dict().items()}, "meta": meta}
    if train_state is not None:
        payload["train_state"] = train_state
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def read_model_checkpoint(path: str | Path, fmt: str) -> dict[str, Any]:
    """The payload of a checkpoint of format ``fmt``, validated; ``CheckpointError`` naming the file and problem."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types (pickle, zip, EOF, unsupported global) for a bad file
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {first_line})") from exc
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        found = payload.get("format") if isinstance(payload, dict) else None
        raise CheckpointError(f"{path}: not a {fmt} checkpoint (format {found!r}: a bare state_dict or another "
                              f"model's file?)")
    if payload.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {payload.get('version')!r}, this code reads {VERSION}")
    for key in ("config", "model", "meta"):
        if key not in payload:
            raise CheckpointError(f"{path}: checkpoint has no {key!r} entry")
    return payload


def load_model_checkpoint(path: str | Path, fmt: str,
                          build: Callable[[dict], torch.nn.Module]) -> tuple[torch.nn.Module, dict]:
    """(model in eval mode, payload) of a checkpoint; ``build(config)`` makes the empty model."""
    payload = read_model_checkpoint(path, fmt)
    try:
        model = build(payload["config"])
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
