"""The closed loop shared by the learned baselines' policies; suction points that moved nothing are not tried again.

``DragSearchPolicy`` is the search of the models that score (point, direction, length), the Where2Act-style and the
UMPNet-style ones: the ``TOP_POINTS`` best points by the model's per-point score × the step's weight, each scored over
the Fibonacci directions × the model's drag lengths, refined by one CEM round (UMPNet's, ``baselines.directions``).

UMPNet bans directions that did not move the object until something moves (docs/paper_notes.md §8.4); with a
per-point suction choice the analogue is to ban the neighbourhood of a suction point after a step that changed
nothing near it (the keypoint policy's change test, :func:`policies.keypoint.changed`).
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Protocol, cast

import numpy as np
import torch
from articulated_goal.baselines.directions import cem_directions
from articulated_goal.baselines.pair_encoder import PairModel, prepare_pair
from articulated_goal.common.goal_mask import goal_difference_weight
from articulated_goal.common.resources import checkpoint_path
from articulated_goal.policies.base import Decision
from articulated_goal.policies.keypoint import changed
from articulated_goal.policies.registration import PolicyEntry

BAN_RADIUS = 0.05  # m around a failed suction point
TOP_POINTS = 8  # points a DragSearchPolicy scores over directions each step


class FailedPoints:
    def __init__(self, radius: float = BAN_RADIUS):
        self.radius = radius
        self.reset()

    def reset(self) -> None:
        self.banned: list[np.ndarray] = []
        self.moved = False  # the last step changed the scene near its suction point
        self._prev_cloud: np.ndarray | None = None
        self._prev_point: np.ndarray | None = None

    def observe(self, cloud: np.ndarray) -> None:
        """Call with each new observation before choosing: bans the last point if nothing changed around it."""
        if self._prev_cloud is not None and self._prev_point is not None:
            self.moved = changed(self._prev_cloud, cloud, self._prev_point)
            if self.moved:
                self.banned.clear()
            else:
                self.banned.append(self._prev_point)

    def allowed(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of ``points`` (n, 3) away from every banned point (all True when that would leave none)."""
        ok = np.ones(len(points), dtype=bool)
        for b in self.banned:
            ok &= np.linalg.norm(points - b, axis=1) > self.radius
        return ok if ok.any() else np.ones(len(points), dtype=bool)

    def record_choice(self, cloud: np.ndarray, point: np.ndarray) -> None:
        """Remember the step's cloud and suction point, for the next ``observe`` to judge."""
        self._prev_cloud, self._prev_point = np.asarray(cloud, np.float64), np.asarray(point, np.float64)


class PairPolicy:
    """What the learned baselines' policies share: seeding, the failed-point memory, resampling the (current, goal)
    pair, UMPNet's goal-difference mask (``goal_mask=False`` for the ablation without it), the action. Subclasses
    choose the point and the drag (``choose``) and name their model (``model_class``), loaded from ``checkpoint``.
    ``decision`` is what the last ``act`` did (``policies.base.Decision``)."""

    model_class: type[PairModel]

    def __init__(self, checkpoint: str | Path, seed: int = 0, goal_mask: bool = True):
        self.model = self.model_class.load(checkpoint)
        self.goal_mask = goal_mask
        self.failed = FailedPoints()
        self.seed(seed)
        self.decision: Decision | None = None

    def seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, obs: dict, info: dict) -> None:
        self.failed.reset()
        self.decision = None

    def act(self, obs: dict) -> np.ndarray:
        cloud = np.asarray(obs["pointcloud"], dtype=np.float64)
        goal = np.asarray(obs["goal_pointcloud"], dtype=np.float64)
        self.failed.observe(cloud)
        pair = prepare_pair(cloud, goal, self.model.cfg.num_points, self.rng)
        points = cloud[pair.current_index]
        weight = self.failed.allowed(points).astype(np.float64)
        if self.goal_mask:
            weight *= goal_difference_weight(points, goal)
        inputs = torch.from_numpy(pair.current)[None], torch.from_numpy(pair.goal)[None]
        with torch.no_grad():
            decision = self.choose(inputs, weight, points)
        if decision.point is None or decision.displacement is None:
            raise RuntimeError(f"{type(self).__name__}.choose decided no action: it must hold a point and drag it")
        self.decision = decision
        self.failed.record_choice(cloud, decision.point)
        return np.concatenate([decision.point, decision.displacement]).astype(np.float32)

    def choose(self, inputs: tuple[torch.Tensor, torch.Tensor], weight: np.ndarray, points: np.ndarray) -> Decision:
        """The step's decision: which of ``points`` (the resampled current cloud, world frame, a row per input point)
        to hold, the drag (3,), and what the model said of it."""
        raise NotImplementedError


class ScoresDrags(Protocol):
    """A model that rates drags: ``score`` of joint features (N, C), unit directions (N, 3) and lengths (N,), (N,)."""

    def score(self, joint_features: torch.Tensor, directions: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor: ...


class DragSearchPolicy(PairPolicy):
    """A PairPolicy on a model whose ``forward`` gives per-point logits and joint features and whose
    ``score(features, directions, lengths)`` rates drags (higher: closer to the goal), with ``cfg.lengths``."""

    def choose(self, inputs: tuple[torch.Tensor, torch.Tensor], weight: np.ndarray, points: np.ndarray) -> Decision:
        model = cast(ScoresDrags, self.model)  # the subclasses' model classes (where2act's, umpnet's) define score
        logits, joint = self.model(*inputs)
        lengths = torch.tensor(self.model.cfg.lengths, dtype=torch.float32)
        score = torch.sigmoid(logits[0]).numpy() * weight
        best = (-np.inf, 0, np.zeros(3), 0.0)
        for row in np.argsort(-score, kind="stable")[:TOP_POINTS]:
            feature = joint[0, row]

            def values(dirs: np.ndarray, feature: torch.Tensor = feature) -> torch.Tensor:
                """The model's score of each direction (k) × each length (m), (k, m), for the point's ``feature``."""
                d = torch.from_numpy(dirs.astype(np.float32))
                k, m = len(d), len(lengths)
                return model.score(feature.expand(k * m, -1), d.repeat_interleave(m, 0), lengths.repeat(k)).view(k, m)

            direction, value = cem_directions(lambda dirs: values(dirs).max(dim=1).values.numpy(), self.rng)
            if value > best[0]:
                length = float(lengths[int(values(direction[None]).argmax())])
                best = (value, int(row), direction, length)
        value, row, direction, length = best
        return Decision(points[row], direction * length, predicted_score=value)


def pair_policy_entry(
    policy_class: type[PairPolicy], shipped: str, description: str, baseline: bool = False, **options
) -> PolicyEntry:
    """The registry entry of ``policy_class(checkpoint, seed, **options)`` (``goal_mask=False``: the ablation
    without the mask), on a checkpoint of its model that defaults to the shipped file ``shipped``
    (``common.resources``)."""
    return PolicyEntry(
        partial(_pair_policy, policy_class, shipped, **options),
        {},
        description,
        partial(_pair_model, policy_class, shipped),
        baseline=baseline,
    )


def _pair_policy(
    policy_class: type[PairPolicy], shipped: str, env, checkpoint: str | None, seed: int, **options
) -> PairPolicy:
    return policy_class(checkpoint_path(checkpoint, shipped), seed, **options)


def _pair_model(policy_class: type[PairPolicy], shipped: str, checkpoint: str | None) -> PairModel:
    """What the policy loads, for the benchmark to check before it builds an env."""
    return policy_class.model_class.load(checkpoint_path(checkpoint, shipped))
