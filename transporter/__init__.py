"""The 3D Implicit Transporter: self-supervised, temporally consistent 3D keypoints from point-cloud pairs."""
from __future__ import annotations

__all__ = ["KeypointDetector"]


def __getattr__(name: str):
    # Lazy, so that importing the data modules (transporter.sequences, make_dataset) does not import torch.
    if name == "KeypointDetector":
        from transporter.detector import KeypointDetector
        return KeypointDetector
    raise AttributeError(f"module 'transporter' has no attribute {name!r}")
