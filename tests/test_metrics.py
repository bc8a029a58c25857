"""Manipulation metrics on hand-made trajectories (docs/design.md §3.2)."""

import numpy as np
import pytest
from articulated_goal.envs.metrics import (
    EpisodeProgress,
    normalized_distance,
    reach_tolerance,
    reached_paper_rule,
    score_trajectory,
)


def test_no_motion_scores_one_and_fails():
    s = score_trajectory([0.5, 0.5, 0.5], q_goal=1.5, joint_type="revolute", joint_range=1.5)
    assert s["normalized_distance"] == 1.0 and s["normalized_distance_paper"] == 1.0
    assert not s["success"] and not s["success_paper"]


def test_moving_away_is_clipped_to_one():
    s = score_trajectory([0.5, 0.2], q_goal=1.5, joint_type="revolute", joint_range=1.5)
    assert s["normalized_distance"] == 1.0
    assert s["distance"] == pytest.approx(1.3)


def test_partial_progress_is_fraction_of_d0():
    s = score_trajectory([0.0, 0.5, 0.8], q_goal=1.0, joint_type="revolute", joint_range=2.0)
    assert s["normalized_distance"] == pytest.approx(0.2)
    assert not s["success"]


def test_signed_progress_tells_overshoot_and_moving_away_apart():
    progress = EpisodeProgress(q_goal=0.2, q_start=1.8, joint_type="revolute", joint_range=2.0)
    for q, expected in ((1.8, 0.0), (1.0, 0.5), (0.2, 1.0), (0.0, 1.125), (2.0, -0.125)):
        progress.update(q)
        assert progress.progress == pytest.approx(expected)
    assert EpisodeProgress(1.0, 1.0, "revolute", 2.0).progress == 0.0  # no way to go: no progress either


def test_strict_success_below_threshold():
    s = score_trajectory([0.0, 0.95], q_goal=1.0, joint_type="revolute", joint_range=2.0)
    assert s["normalized_distance"] == pytest.approx(0.05) and s["success"]


def test_overshoot_fails_strict_but_counts_under_paper_rule():
    # goal at lower + 0.1 range = 0.2, start at 1.8: the joint overshoots to 0.0 (d = 0.2 = 0.125 d0)
    s = score_trajectory([1.8, 0.0], q_goal=0.2, joint_type="revolute", joint_range=2.0)
    assert s["normalized_distance"] == pytest.approx(0.2 / 1.6)
    assert not s["success"]
    assert s["normalized_distance_paper"] == 0.0 and s["success_paper"]


def test_paper_rule_stays_reached_after_moving_back():
    s = score_trajectory([0.0, 0.30, 0.05], q_goal=0.3, joint_type="prismatic", joint_range=0.4)
    assert s["normalized_distance_paper"] == 0.0
    assert s["normalized_distance"] == pytest.approx(0.25 / 0.3)


def test_paper_tolerance_is_capped_at_range_over_3_5():
    assert reach_tolerance("revolute", 2.0) == pytest.approx(0.1)
    assert reach_tolerance("prismatic", 1.0) == pytest.approx(0.05)
    assert reach_tolerance("prismatic", 0.1) == pytest.approx(0.1 / 3.5)
    with pytest.raises(ValueError, match="joint_type"):
        reach_tolerance("spherical", 1.0)


def test_paper_rule_within_tolerance_without_crossing():
    assert reached_paper_rule(0.0, 0.92, 1.0, 0.1)
    assert not reached_paper_rule(0.0, 0.85, 1.0, 0.1)
    assert reached_paper_rule(0.0, 1.4, 1.0, 0.1)  # crossed from below
    assert reached_paper_rule(2.0, 0.3, 1.0, 0.1)  # crossed from above


def test_zero_d0_counts_as_failure():
    assert normalized_distance(0.0, 0.0) == 1.0
    p = EpisodeProgress(q_goal=1.0, q_start=1.0, joint_type="revolute", joint_range=1.0)
    p.update(1.0)
    assert not p.success and not p.success_paper


def test_progress_matches_score_trajectory():
    rng = np.random.default_rng(0)
    q = np.cumsum(rng.normal(0.1, 0.2, size=12))
    p = EpisodeProgress(q_goal=1.2, q_start=float(q[0]), joint_type="revolute", joint_range=1.5)
    for v in q[1:]:
        p.update(float(v))
    s = score_trajectory(q, 1.2, "revolute", 1.5)
    assert s["normalized_distance"] == p.normalized_distance
    assert s["normalized_distance_paper"] == p.normalized_distance_paper
