"""Episode specs and the UMPNet manipulation protocol that samples them (docs/paper_notes.md §8.1, §8.2).

An episode is a JSON-able :class:`EpisodeSpec`. Sampling, given the object's joint limits:
- the target joint is uniform among the movable joints;
- the goal is at its upper limit or at lower + 0.1·range (UMPNet's test pickles: 1001 vs 1198 of 2199 episodes);
- the start lies in the opposite half, 0.45–0.9 of the range from the goal (measured range of the pickles);
- every other joint takes UMPNet's initial-value rule (15% lower + 0.1·range, 15% upper, 70% uniform) and has the
  same value in start and goal;
- the object gets a uniform yaw in ±45°.
"""

from __future__ import annotations

import json
import zlib
from dataclasses import asdict, dataclass, replace

import numpy as np

YAW_RANGE = np.deg2rad(45.0)
GOAL_AT_UPPER_PROB = 0.5
GOAL_LOW_FRACTION = 0.1  # goal "closed" end: lower + 0.1·range (UMPNet's "not fully closed" hack)
START_DISTANCE_FRACTION = (0.45, 0.9)
OTHER_JOINT_RULE = (0.15, 0.15)  # P(lower + 0.1·range), P(upper); otherwise uniform
SPEC_VERSION = 1
LIMIT_TOLERANCE = 1e-6  # fraction of a joint's range a spec's value may exceed its limits by (rounding)
MAX_ABS_YAW = 2 * np.pi  # rad: a full turn either way holds every orientation about z; 1e300 is a corrupt spec


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that defines an episode; ``reset(options={"episode": spec})`` replays it exactly.

    ``seed`` seeds the episode's observation sampling (the seed of the reset that started it): a spec with one
    replays its clouds too, without a seed given to ``reset``. Specs written before it existed have none (None) and
    replay their clouds under the reset's seed, as they always did.
    """

    category: str
    instance: str
    yaw: float
    target_joint: int
    qpos_start: tuple[float, ...]
    qpos_goal: tuple[float, ...]
    version: int = SPEC_VERSION
    seed: int | None = None

    def to_dict(self) -> dict:
        """The spec in plain types (``seed`` only when it has one)."""
        d = asdict(self)
        d["qpos_start"], d["qpos_goal"] = list(self.qpos_start), list(self.qpos_goal)
        if self.seed is None:
            del d["seed"]
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    def sampling_key(self) -> int:
        """What, with the seed, seeds the observation sampling: the CRC-32 of the spec's JSON without its seed (so
        a spec's clouds under a seed are those of the specs written before the seed was part of them)."""
        return zlib.crc32(replace(self, seed=None).to_json().encode())

    @classmethod
    def from_dict(cls, d: dict | str | EpisodeSpec) -> EpisodeSpec:
        """A spec from a dict, a JSON string or a spec; ``ValueError`` naming the field for anything malformed.

        This checks the spec on its own (types, finiteness, lengths, a yaw within ``MAX_ABS_YAW``);
        :func:`check_spec_joints` checks it against the object, and the env checks its category and instance against
        its split.
        """
        if isinstance(d, EpisodeSpec):
            d = d.to_dict()  # a spec built by hand gets the same checks as a parsed one
        if isinstance(d, str):
            try:
                d = json.loads(d)
            except json.JSONDecodeError as exc:
                raise ValueError(f"episode spec is not valid JSON ({exc})") from exc
        if not isinstance(d, dict):
            raise ValueError(
                f"episode spec must be a dict, a JSON string or an EpisodeSpec, got {type(d).__name__} {d!r:.60}"
            )
        missing = [k for k in SPEC_FIELDS if k not in d]
        if missing:
            raise ValueError(f"episode spec is missing {missing}")
        unknown = sorted(set(d) - set(SPEC_FIELDS) - set(OPTIONAL_FIELDS))
        if unknown:
            raise ValueError(
                f"episode spec has unknown keys {unknown}; valid: {', '.join(SPEC_FIELDS)}, "
                f"{', '.join(OPTIONAL_FIELDS)}"
            )
        version = _integer(d.get("version", SPEC_VERSION), "version")
        if version != SPEC_VERSION:
            raise ValueError(f"episode spec version {version} is not supported (expected {SPEC_VERSION})")
        for key in ("category", "instance"):
            if not isinstance(d[key], (str, int)) or isinstance(d[key], bool) or str(d[key]) == "":
                raise ValueError(f"episode spec {key} must be a non-empty string (or an integer id), got {d[key]!r}")
        start, goal = _numbers(d["qpos_start"], "qpos_start"), _numbers(d["qpos_goal"], "qpos_goal")
        if len(start) != len(goal):
            raise ValueError(f"episode spec: qpos_start has {len(start)} values, qpos_goal {len(goal)}")
        yaw = _numbers([d["yaw"]], "yaw")[0]
        if abs(yaw) > MAX_ABS_YAW:
            raise ValueError(
                f"episode spec yaw {yaw:.6g} rad is outside [-2π, 2π] (±{MAX_ABS_YAW:.4f}): every "
                f"orientation about z has a yaw inside it"
            )
        seed = None if d.get("seed") is None else _integer(d["seed"], "seed")
        if seed is not None and seed < 0:
            raise ValueError(f"episode spec seed must be non-negative, got {seed}")
        return cls(
            str(d["category"]),
            str(d["instance"]),
            yaw,
            _integer(d["target_joint"], "target_joint"),
            start,
            goal,
            seed=seed,
        )


SPEC_FIELDS = ("category", "instance", "yaw", "target_joint", "qpos_start", "qpos_goal")
OPTIONAL_FIELDS = ("version", "seed")


def reset_seed(spec: EpisodeSpec | None, seed: int | None) -> int | None:
    """The seed a reset with ``seed`` (None: none given) and ``spec`` (None: a drawn episode) runs under: the given
    one, else the spec's; ``ValueError`` when both name one and they differ."""
    if spec is None or spec.seed is None:
        return seed
    if seed is not None and int(seed) != spec.seed:
        raise ValueError(
            f"reset(seed={seed}) contradicts the episode spec's seed {spec.seed} (the seed its clouds "
            f"were sampled with): pass one of them, or drop 'seed' from the spec to sample anew"
        )
    return spec.seed


def _integer(value, name: str) -> int:
    """An integer field: ints and integral floats (JSON writers may emit 2.0), never bools or 0.7."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float, np.integer, np.floating))
        or not float(value).is_integer()
    ):
        raise ValueError(f"episode spec {name} must be an integer, got {value!r}")
    return int(value)


def _numbers(values, name: str) -> tuple[float, ...]:
    if isinstance(values, (str, bytes, dict)) or not hasattr(values, "__iter__"):
        raise ValueError(f"episode spec {name} must be a list of numbers, got {values!r:.60}")
    values = list(values)
    if any(isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) for v in values):
        raise ValueError(f"episode spec {name} must hold numbers only, got {values!r:.80}")
    if not all(np.isfinite(values)):
        raise ValueError(f"episode spec {name} holds a non-finite number: {values}")
    return tuple(float(v) for v in values)


def check_spec_joints(spec: EpisodeSpec, limits: np.ndarray, movable: list[int], where: str) -> None:
    """Refuse (``ValueError``) a spec that does not fit an object with these joint ``limits`` (J, 2) and
    ``movable`` joints: wrong joint count, a target that is not movable, values outside the limits, or a start
    equal to the goal (an episode nobody can succeed in; docs/design.md §3.2). ``where`` names the object."""
    limits = np.asarray(limits, dtype=float)
    if len(spec.qpos_start) != len(limits):
        raise ValueError(
            f"episode spec has {len(spec.qpos_start)} joint values but {where} has {len(limits)} active joints"
        )
    if spec.target_joint not in movable:
        raise ValueError(
            f"episode spec target_joint {spec.target_joint} is not a movable joint of {where} "
            f"(movable: {list(movable)})"
        )
    lo, hi = limits[:, 0], limits[:, 1]
    slack = LIMIT_TOLERANCE * np.where(np.isfinite(hi - lo), hi - lo, 0.0) + 1e-9
    for name, values in (("qpos_start", spec.qpos_start), ("qpos_goal", spec.qpos_goal)):
        q = np.asarray(values)
        bad = np.flatnonzero((q < lo - slack) | (q > hi + slack))
        if len(bad):
            j = int(bad[0])
            raise ValueError(
                f"episode spec {name}[{j}] = {q[j]:.6g} is outside joint {j}'s limits "
                f"[{lo[j]:.6g}, {hi[j]:.6g}] of {where}"
            )
    j = spec.target_joint
    if abs(spec.qpos_start[j] - spec.qpos_goal[j]) <= 1e-9:
        raise ValueError(
            f"episode spec starts the target joint {j} at its goal ({spec.qpos_goal[j]:.6g}): "
            f"nothing to do, the episode could never succeed"
        )


def sample_initial_qpos(rng: np.random.Generator, limits: np.ndarray, movable: list[int]) -> np.ndarray:
    """UMPNet's initial-value rule for every movable joint (others at their lower limit); also used by the
    perception data (``transporter.make_dataset``) for the joints that are not swept."""
    limits = np.asarray(limits, dtype=float)
    lo, hi = limits[:, 0], limits[:, 1]
    qpos = lo.copy()
    for j in movable:
        r = rng.random()
        if r < OTHER_JOINT_RULE[0]:
            qpos[j] = lo[j] + GOAL_LOW_FRACTION * (hi[j] - lo[j])
        elif r < OTHER_JOINT_RULE[0] + OTHER_JOINT_RULE[1]:
            qpos[j] = hi[j]
        else:
            qpos[j] = rng.uniform(lo[j], hi[j])
    return qpos


def sample_joint_values(
    rng: np.random.Generator, limits: np.ndarray, movable: list[int]
) -> tuple[int, np.ndarray, np.ndarray]:
    """(target joint, start qpos, goal qpos) per the protocol above."""
    limits = np.asarray(limits, dtype=float)
    lo, hi = limits[:, 0], limits[:, 1]
    span = hi - lo
    qpos = sample_initial_qpos(rng, limits, movable)
    target = int(movable[rng.integers(len(movable))])
    frac = rng.uniform(*START_DISTANCE_FRACTION)
    goal, start = qpos.copy(), qpos.copy()
    if rng.random() < GOAL_AT_UPPER_PROB:
        goal[target] = hi[target]
        start[target] = hi[target] - frac * span[target]
    else:
        goal[target] = lo[target] + GOAL_LOW_FRACTION * span[target]
        start[target] = goal[target] + frac * span[target]
    return target, start, goal


def sample_yaw(rng: np.random.Generator) -> float:
    return float(rng.uniform(-YAW_RANGE, YAW_RANGE))


def benchmark_seed(split: str, category: str, index: int, base_seed: int = 0) -> int:
    """The seed of benchmark episode ``index`` of (split, category): fixed, independent of how many are drawn."""
    return zlib.crc32(f"{base_seed}/{split}/{category}/{int(index)}".encode())
