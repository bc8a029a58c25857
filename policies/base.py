"""The policy interface every controller and baseline implements (DESIGN §3.5)."""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """``seed`` and ``reset`` at the start of an episode, then ``act`` once per step."""

    def seed(self, seed: int) -> None: ...

    def reset(self, obs: Any, info: dict) -> None: ...

    def act(self, obs: Any) -> np.ndarray: ...
