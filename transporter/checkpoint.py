"""The Transporter's checkpoints: the layout of ``common.checkpoint`` (docs/design.md §3.5) under the Transporter's
format tag, with the config as a :class:`TransporterConfig`.

An unusable file, or one whose config or weights do not fit this code, raises :class:`CheckpointError` naming the
file and the problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from articulated_goal.common.checkpoint import CheckpointError, read_model_checkpoint, save_model_checkpoint
from articulated_goal.transporter.config import TransporterConfig
from articulated_goal.transporter.model import Transporter

FORMAT = "articulated-goal/transporter"


def save_checkpoint(
    path: str | Path, model: Transporter, config: TransporterConfig, meta: dict, train_state: dict | None = None
) -> None:
    save_model_checkpoint(path, FORMAT, model, config.to_dict(), meta, train_state)


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checkpoint's payload, validated; ``CheckpointError`` if it is not a usable Transporter checkpoint."""
    payload = read_model_checkpoint(path, FORMAT)
    try:
        payload["config"] = TransporterConfig.from_dict(payload["config"])
    except (ValueError, TypeError) as exc:
        raise CheckpointError(f"{path}: incompatible config ({exc})") from exc
    return payload


def build_model(payload: dict[str, Any], path: str | Path = "checkpoint") -> Transporter:
    """A model with the payload's config and weights; ``CheckpointError`` if they do not fit together."""
    model = Transporter(payload["config"].model)
    state = {k.removeprefix("module."): v for k, v in payload["model"].items()}  # DDP-wrapped saves
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not match the stored config ({exc})") from exc
    return model


@dataclass(frozen=True)
class CheckpointSettings:
    """What a checkpoint tells the tools that use it: its preset and keypoint count (from its config) and the camera
    resolution (W, H) of the sequences it was trained on (its metadata; None where a run did not record one)."""

    preset: str
    num_keypoints: int
    resolution: tuple[int, int] | None

    def describe(self) -> str:
        seen = "at an unrecorded resolution" if self.resolution is None else "at {}x{}".format(*self.resolution)
        return f"preset {self.preset}, {self.num_keypoints} keypoints, trained on clouds rendered {seen}"


def checkpoint_settings(config: TransporterConfig, meta: dict) -> CheckpointSettings:
    resolution = meta.get("resolution")
    return CheckpointSettings(
        config.name,
        config.model.num_keypoints,
        None if resolution is None else (int(resolution[0]), int(resolution[1])),
    )


def load_model(path: str | Path) -> tuple[Transporter, TransporterConfig, dict]:
    """(model in eval mode, config, metadata) from a checkpoint file."""
    payload = read_checkpoint(path)
    model = build_model(payload, path)
    return model.eval(), payload["config"], payload["meta"]
