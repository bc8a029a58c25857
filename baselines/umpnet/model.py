"""UMPNet (Xu et al., RA-L 2022) on point clouds: a position affordance per point and an arrow-of-time direction score.

UMPNet (docs/paper_notes.md §8.4, §11): a position network scores where suction moves a part (trained on the move flag
with positives and negatives balanced); a direction network, given the current and a reference observation, classifies
a candidate direction's arrow of time (toward the reference, static, away from it) and regresses the magnitude of the
motion; a direction's score is sign × relu(magnitude). UMPNet's reference is the first observation of the sequence,
which in manipulation mode is the goal, so its labels need no goal supervision: every state the episode passed through
is a reference. Here both networks share :class:`baselines.pair_encoder.PairModel` (the Where2Act-style model's
encoder); the direction head also takes the drag length, the magnitude is the progress toward the reference (so the
length choice can stop at it), and the reference is the episode's goal (``make_batch``; ``goal_fraction`` < 1 also
draws other states of the same random episode, which measured far worse: docs/results.md, "umpnet").
docs/paper_notes.md §11 lists every difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from articulated_goal.baselines.interactions import InteractionData, drag_batch
from articulated_goal.baselines.pair_encoder import PairModel, mlp, prepare_pair

FORMAT = "articulated-goal/umpnet"
AWAY, STATIC, TOWARD = 0, 1, 2  # arrow-of-time classes, UMPNet's (its sign −1, 0, +1 relative to the reference)


@dataclass(frozen=True)
class UMPNetConfig:
    num_points: int = 512
    hidden: int = 128
    # progress is O(0.1-0.5) of the range, so its MSE is small beside the CEs (UMPNet weighs it 100); 30 measured
    # above 10 and 100 on a development episode set (docs/results.md, "umpnet")
    magnitude_weight: float = 30.0
    static_progress: float = 0.02  # |progress| below this fraction of the joint ranges is the static class
    goal_fraction: float = 1.0  # share of examples referenced to the episode's goal, the rest to another state
    lengths: tuple[float, ...] = (0.05, 0.1, 0.15, 0.2, 0.3)  # m, drag lengths the policy scores (where2act's)


class UMPNetModel(PairModel, format=FORMAT, config=UMPNetConfig):
    def __init__(self, cfg: UMPNetConfig = UMPNetConfig()):
        super().__init__(cfg)
        self.position = mlp(self.joint_dim, cfg.hidden, 1)
        self.arrow = mlp(self.joint_dim + 4, cfg.hidden, cfg.hidden, 3)
        self.magnitude = mlp(self.joint_dim + 4, cfg.hidden, cfg.hidden, 1)

    def forward(self, current: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """-> position logits (B, n) (does suction here move a part), per-point joint features (B, n, C + G)."""
        _, _, joint = self.features(current, goal)
        return self.position(joint).squeeze(-1), joint

    def direction_heads(
        self, joint_features: torch.Tensor, directions: torch.Tensor, lengths: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Arrow-of-time logits (…, 3) and predicted |progress| (…,) of dragging the point(s) of ``joint_features``
        (…, C + G) by ``directions`` (…, 3) × ``lengths`` (…,)."""
        x = torch.cat([joint_features, directions, lengths[..., None]], dim=-1)
        return self.arrow(x), self.magnitude(x).squeeze(-1)

    def score(self, joint_features: torch.Tensor, directions: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """UMPNet's direction score, sign × relu(magnitude), with the expected sign P(toward) − P(away) in place of
        the arg-max class, so that candidates of one class still rank by their confidence."""
        logits, magnitude = self.direction_heads(joint_features, directions, lengths)
        p = torch.softmax(logits, dim=-1)
        return (p[..., TOWARD] - p[..., AWAY]) * F.relu(magnitude)


def progress(before: np.ndarray, after: np.ndarray, reference: np.ndarray, limits: np.ndarray) -> float:
    """Decrease of the distance to the ``reference`` joint values from ``before`` to ``after``, each joint in
    fractions of its range (a joint without a finite, positive range counts in its own units)."""
    span = limits[:, 1] - limits[:, 0]
    span = np.where(np.isfinite(span) & (span > 1e-6), span, 1.0)
    return float(np.sum((np.abs(before - reference) - np.abs(after - reference)) / span))


def arrow_class(value: float, static: float) -> int:
    return TOWARD if value > static else AWAY if value < -static else STATIC


def reference_state(
    data: InteractionData, k: int, rng: np.random.Generator, goal_fraction: float
) -> tuple[np.ndarray, np.ndarray]:
    """(reference cloud, its joint values) for interaction ``k``: the episode's goal, or with probability
    1 − ``goal_fraction`` a state of the episode other than the interaction's own before and after (those would
    label every direction away, resp. toward)."""
    e, t = int(data.episode[k]), int(data.step[k])
    others = [r for r in range(len(data.clouds[e])) if r not in (t, t + 1)]
    if others and rng.random() >= goal_fraction:
        r = others[int(rng.integers(len(others)))]
        return data.clouds[e][r], data.qpos[e][r]
    return data.goal(k), data.goal_qpos[e]


def make_batch(
    data: InteractionData, indices: np.ndarray, rng: np.random.Generator, cfg: UMPNetConfig
) -> dict[str, torch.Tensor]:
    if not data.qpos:
        raise ValueError("UMPNet's labels need the joint values of every state (load_interactions reads them)")
    cur, goal, point, arrow, magnitude = [], [], [], [], []
    for k in indices:
        e, t, p = int(data.episode[k]), int(data.step[k]), int(data.point_index[k])
        reference, q_ref = reference_state(data, k, rng, cfg.goal_fraction)
        pair = prepare_pair(data.before(k), reference, cfg.num_points, rng, include=p)
        cur.append(pair.current)
        goal.append(pair.goal)
        point.append(int(np.flatnonzero(pair.current_index == p)[0]))
        value = progress(data.qpos[e][t], data.qpos[e][t + 1], q_ref, data.limits[e])
        arrow.append(arrow_class(value, cfg.static_progress))
        magnitude.append(min(abs(value), 1.0))
    return {
        **drag_batch(data, indices, cur, goal, point),
        "arrow": torch.tensor(arrow),
        "magnitude": torch.tensor(magnitude, dtype=torch.float32),
    }


def balanced_weights(moved: torch.Tensor) -> torch.Tensor:
    """Per-example BCE weights giving the moved and the unmoved examples of a batch equal total weight (UMPNet
    balances positives and negatives of its position network); uniform when the batch holds one kind."""
    positives = moved.sum()
    if positives == 0 or positives == len(moved):
        return torch.ones_like(moved)
    return torch.where(moved > 0, 0.5 / positives, 0.5 / (len(moved) - positives)) * len(moved)


def loss(model: UMPNetModel, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    logits, joint = model(batch["current"], batch["goal"])
    rows = torch.arange(len(logits))
    chosen = logits[rows, batch["point"]]
    position = F.binary_cross_entropy_with_logits(chosen, batch["moved"], weight=balanced_weights(batch["moved"]))
    arrow_logits, magnitude = model.direction_heads(joint[rows, batch["point"]], batch["direction"], batch["length"])
    arrow = F.cross_entropy(arrow_logits, batch["arrow"])
    mag = F.mse_loss(magnitude, batch["magnitude"])
    with torch.no_grad():
        position_acc = ((chosen > 0).float() == batch["moved"]).float().mean()
        arrow_acc = (arrow_logits.argmax(-1) == batch["arrow"]).float().mean()
    return {
        "loss": position + arrow + model.cfg.magnitude_weight * mag,
        "position": position,
        "arrow": arrow,
        "magnitude": mag,
        "position_acc": position_acc,
        "arrow_acc": arrow_acc,
    }
