"""The 3D Implicit Transporter: self-supervised, temporally consistent 3D keypoints from point-cloud pairs."""

from __future__ import annotations

__all__ = ["TransporterDetector"]


def __getattr__(name: str):
    # Lazy, so that importing the data modules (transporter.sequences, make_dataset) does not import torch.
    if name == "TransporterDetector":
        from articulated_goal.transporter.detector import TransporterDetector

        return TransporterDetector
    raise AttributeError(f"module 'transporter' has no attribute {name!r}")
