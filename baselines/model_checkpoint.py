"""Loading a learned manipulation baseline's checkpoint: the Transporter's file layout under the baseline's format tag.

Files are written by :func:`transporter.checkpoint.save_model_checkpoint` and validated by
:func:`transporter.checkpoint.read_model_checkpoint`; a missing, corrupt, foreign or mismatched file raises
:class:`CheckpointError` naming the file and the problem.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import torch.nn as nn

from transporter.checkpoint import CheckpointError, read_model_checkpoint


def load_model_checkpoint(path: str | Path, fmt: str, build: Callable[[dict], nn.Module]) -> tuple[nn.Module, dict]:
    """(model in eval mode, payload) of a checkpoint; ``build(config)`` makes the empty model."""
    payload = read_model_checkpoint(path, fmt)
    try:
        model = build(payload["config"])
        model.load_state_dict(payload["model"])
    except (RuntimeError, ValueError, TypeError, KeyError) as exc:
        raise CheckpointError(f"{path}: weights do not match the stored config ({exc})") from exc
    return model.eval(), payload
