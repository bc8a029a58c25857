"""One checkpoint file for each learned manipulation baseline: format tag, config, weights, metadata.

Layout (as the Transporter's, DESIGN §3.5): {"format", "version", "config", "model", "meta"[, "train_state"]}, plain
tensors and Python values only (``weights_only=True``). A missing, corrupt, foreign or mismatched file raises
:class:`CheckpointError` naming the file and the problem.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable

import torch
import torch.nn as nn

from transporter.checkpoint import CheckpointError

VERSION = 1


def save_model_checkpoint(path: str | Path, fmt: str, model: nn.Module, config: dict, meta: dict,
                          train_state: dict | None = None) -> None:
    """Write atomically (temporary file, then rename)."""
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
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle, zip, EOF, unsupported global: torch raises many types
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {first})") from exc
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(f"{path}: not a {fmt} checkpoint (found {found!r})")
    if payload.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {payload.get('version')!r}, this code reads {VERSION}")
    for key in ("config", "model", "meta"):
        if key not in payload:
            raise CheckpointError(f"{path}: checkpoint has no {key!r} entry")
    return payload


def load_model_checkpoint(path: str | Path, fmt: str, build: Callable[[dict], nn.Module]) -> tuple[nn.Module, dict]:
    """(model in eval mode, payload) of a checkpoint; ``build(config)`` makes the empty model."""
    payload = read_model_checkpoint(path, fmt)
    try:
        model = build(payload["config"])
        model.load_state_dict(payload["model"])
    except (RuntimeError, ValueError, TypeError, KeyError) as exc:
        raise CheckpointError(f"{path}: weights do not match the stored config ({exc})") from exc
    return model.eval(), payload
