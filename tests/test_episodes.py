"""The UMPNet manipulation protocol's statistics, and episode specs as JSON."""

import json

import numpy as np
import pytest
from articulated_goal.envs.episodes import (
    EpisodeSpec,
    benchmark_seed,
    check_spec_joints,
    sample_joint_values,
    sample_yaw,
)

LIMITS = np.array([[0.0, 1.6], [0.0, 0.4], [-0.5, 1.0], [0.0, 0.001]])
MOVABLE = [0, 1, 2]


def test_goal_at_an_extreme_and_start_in_range():
    rng = np.random.default_rng(0)
    at_upper = 0
    for _ in range(2000):
        j, start, goal = sample_joint_values(rng, LIMITS, MOVABLE)
        assert j in MOVABLE
        lo, hi = LIMITS[j]
        rng_ = hi - lo
        upper = np.isclose(goal[j], hi)
        low = np.isclose(goal[j], lo + 0.1 * rng_)
        assert upper or low
        at_upper += upper
        frac = abs(start[j] - goal[j]) / rng_
        assert 0.45 - 1e-9 <= frac <= 0.9 + 1e-9
        assert lo - 1e-9 <= start[j] <= hi + 1e-9
        # start lies in the half opposite the goal
        s = (start[j] - lo) / rng_
        assert (s <= 0.55 + 1e-9) if upper else (s >= 0.55 - 1e-9)
        others = [k for k in range(len(LIMITS)) if k != j]
        np.testing.assert_array_equal(start[others], goal[others])
        assert np.all(start >= LIMITS[:, 0] - 1e-9) and np.all(start <= LIMITS[:, 1] + 1e-9)
        assert start[3] == LIMITS[3, 0]  # a non-movable joint stays at its lower limit
    assert 0.45 < at_upper / 2000 < 0.55


def test_other_joints_follow_umpnet_initial_rule():
    rng = np.random.default_rng(1)
    lows = ups = total = 0
    for _ in range(3000):
        j, start, _ = sample_joint_values(rng, LIMITS, MOVABLE)
        for k in MOVABLE:
            if k == j:
                continue
            lo, hi = LIMITS[k]
            lows += np.isclose(start[k], lo + 0.1 * (hi - lo))
            ups += np.isclose(start[k], hi)
            total += 1
    assert 0.12 < lows / total < 0.18 and 0.12 < ups / total < 0.18


def test_yaw_within_45_degrees():
    rng = np.random.default_rng(2)
    yaws = np.array([sample_yaw(rng) for _ in range(1000)])
    assert np.all(np.abs(yaws) <= np.deg2rad(45)) and yaws.std() > 0.3


def test_spec_json_round_trip_and_errors():
    spec = EpisodeSpec("Door", "3", 0.25, 0, (0.3, 0.0), (1.2, 0.0))
    again = EpisodeSpec.from_dict(json.loads(spec.to_json()))
    assert again == spec
    assert EpisodeSpec.from_dict(spec.to_json()) == spec
    with pytest.raises(ValueError, match="missing"):
        EpisodeSpec.from_dict({"category": "Door"})
    with pytest.raises(ValueError, match="non-finite"):
        EpisodeSpec.from_dict({**spec.to_dict(), "yaw": float("nan")})
    with pytest.raises(ValueError, match="qpos_goal"):
        EpisodeSpec.from_dict({**spec.to_dict(), "qpos_goal": [1.0]})


@pytest.mark.parametrize("yaw", [1e300, -1e300, 7.0, float("inf")])
def test_a_yaw_beyond_a_full_turn_is_refused(yaw):
    spec = EpisodeSpec("Door", "3", 0.25, 0, (0.3, 0.0), (1.2, 0.0)).to_dict()
    with pytest.raises(ValueError, match=r"episode spec yaw .*(outside \[-2π, 2π\]|non-finite)"):
        EpisodeSpec.from_dict({**spec, "yaw": yaw})
    assert EpisodeSpec.from_dict({**spec, "yaw": -6.28}).yaw == -6.28  # within a turn: kept as given


def test_benchmark_seeds_are_stable_and_distinct():
    assert benchmark_seed("test_seen", "Laptop", 3) == benchmark_seed("test_seen", "Laptop", 3)
    seeds = {
        benchmark_seed(s, c, i) for s in ("test_seen", "test_unseen") for c in ("Laptop", "Door") for i in range(50)
    }
    assert len(seeds) == 200


def test_spec_fields_are_typed_and_checked_against_joints():
    spec = EpisodeSpec("Door", "3", 0.25, 0, (0.3, 0.0), (1.2, 0.0))
    for change, message in [
        ({"target_joint": 0.7}, "target_joint must be an integer"),
        ({"target_joint": True}, "target_joint must be an integer"),
        ({"qpos_start": "0.3"}, "qpos_start must be a list"),
        ({"qpos_goal": [1.2, None]}, "numbers only"),
        ({"instance": None}, "instance must be a non-empty string"),
        ({"colour": "red"}, "unknown keys"),
        ({"version": 7}, "version 7"),
    ]:
        with pytest.raises(ValueError, match=message):
            EpisodeSpec.from_dict({**spec.to_dict(), **change})
    assert EpisodeSpec.from_dict({**spec.to_dict(), "target_joint": 0.0, "instance": 3}) == spec
    limits, movable = np.array([[0.0, 1.5], [0.0, 0.4]]), [0, 1]
    check_spec_joints(spec, limits, movable, "door.urdf")
    for bad, message in [
        (EpisodeSpec("Door", "3", 0.0, 0, (93.4, 0.0), (1.2, 0.0)), r"qpos_start\[0\] = 93.4"),
        (EpisodeSpec("Door", "3", 0.0, 1, (0.3, 0.5), (0.3, 0.0)), r"qpos_start\[1\] .* \[0, 0.4\]"),
        (EpisodeSpec("Door", "3", 0.0, 0, (0.3, 0.0), (0.3, 0.0)), "at its goal"),
        (EpisodeSpec("Door", "3", 0.0, 2, (0.3, 0.0), (1.2, 0.0)), "not a movable joint"),
        (EpisodeSpec("Door", "3", 0.0, 0, (0.3,), (1.2,)), "1 joint values but door.urdf has 2"),
    ]:
        with pytest.raises(ValueError, match=message):
            check_spec_joints(bad, limits, movable, "door.urdf")
