"""The novel categories beyond the paper's 19: their fixed groups, splits and budgets, and the observability rule
that drops episodes whose goal a point cloud cannot show (docs/design.md §3.12)."""

from __future__ import annotations

import articulated_goal.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from articulated_goal.envs import observability
from articulated_goal.envs.assets.loader import split_of_user_category
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec
from articulated_goal.envs.categories import (
    DEFAULT_STEP_BUDGET,
    NOVEL_CATEGORIES,
    PAPER_CATEGORIES,
    SPLITS,
    TEST_CATEGORIES,
    TEST_NOVEL_CATEGORIES,
    TEST_SPLITS,
    TRAIN_CATEGORIES,
    VAL_NOVEL_CATEGORIES,
    categories_for_split,
    check_training_split,
    evaluation_split,
    procedural_instance_ids,
    step_budget,
)
from articulated_goal.envs.episodes import EpisodeSpec
from articulated_goal.eval.benchmark.config import benchmark_splits


def test_novel_groups_are_fixed_and_disjoint():
    assert len(PAPER_CATEGORIES) == 19 and len(NOVEL_CATEGORIES) >= 13
    assert {"Switch", "Bucket"} <= set(TEST_NOVEL_CATEGORIES)  # UMPNet's, which the paper leaves out
    assert not set(VAL_NOVEL_CATEGORIES) & set(TEST_NOVEL_CATEGORIES)
    assert not set(NOVEL_CATEGORIES) & set(PAPER_CATEGORIES)
    assert 0.25 <= len(VAL_NOVEL_CATEGORIES) / len(NOVEL_CATEGORIES) <= 0.4  # about a third to tune on
    assert categories_for_split("val_novel") == VAL_NOVEL_CATEGORIES
    assert categories_for_split("test_novel") == TEST_NOVEL_CATEGORIES
    for c in NOVEL_CATEGORIES:
        split = evaluation_split(c)
        assert split == ("val_novel" if c in VAL_NOVEL_CATEGORIES else "test_novel")
        assert procedural_instance_ids(c, split) == list(range(8))
        assert all(procedural_instance_ids(c, s) == [] for s in SPLITS if s != split)
    for c in TRAIN_CATEGORIES + TEST_CATEGORIES:
        assert procedural_instance_ids(c, "val_novel") == procedural_instance_ids(c, "test_novel") == []


def test_test_novel_is_never_training_data():
    assert "test_novel" in TEST_SPLITS and "val_novel" not in TEST_SPLITS
    with pytest.raises(ValueError, match="test_novel.*test split"):
        check_training_split("test_novel", "--split")
    check_training_split("val_novel", "--split")  # the group to tune on


def test_budgets_are_umpnets_where_it_has_one():
    assert step_budget("Switch") == 7 + 1 and step_budget("Bucket") == 13 + 1  # UMPNet step_num_dict
    assert step_budget("Faucet") == DEFAULT_STEP_BUDGET + 1 == 10


def test_user_trees_route_novel_categories():
    assert split_of_user_category("Bucket", "test_novel") and not split_of_user_category("Bucket", "test_unseen")
    assert split_of_user_category("Bottle", "val_novel") and not split_of_user_category("Bottle", "test_novel")
    assert split_of_user_category("Globe", "test_novel")  # a category of no group is novel
    assert split_of_user_category("Door", "test_unseen") and split_of_user_category("Laptop", "test_seen")
    assert not split_of_user_category("Laptop", "test_novel")


def test_benchmark_runs_test_novel_with_all_and_val_novel_only_when_named():
    assert list(benchmark_splits("all", None)) == ["test_seen", "test_unseen", "test_novel"]
    assert benchmark_splits("val_novel", None) == {"val_novel": VAL_NOVEL_CATEGORIES}
    assert benchmark_splits("paper", None) == {"test_seen": TRAIN_CATEGORIES, "test_unseen": TEST_CATEGORIES}
    with pytest.raises(ValueError, match="valid: .*val_novel"):
        benchmark_splits("novel", None)


# ------------------------------------------------------------------------------------------------ observability
def _write(root, category: str, name: str, build) -> None:
    spec = ArticulationSpec(category)
    build(spec)
    spec.write(root / category / name, {"source": "procedural", "instance": name})


def _round_cap(spec: ArticulationSpec) -> None:
    """A bottle whose round cap screws about its own axis: any turn leaves the cloud as it was."""
    spec.add_cylinder("base", 0.15, 0.4, (0, 0, 0.2), sections=32)
    spec.add_link("cap", "base", "revolute", (0, 0, 0.4), axis=(0, 0, 1), limits=(0.0, 2 * np.pi), semantic="lid")
    spec.add_cylinder("cap", 0.08, 0.08, (0, 0, 0.44), sections=32)


def _hinged_lid(spec: ArticulationSpec) -> None:
    """A box whose lid is hinged at its back edge: lifting it changes what the cameras see."""
    spec.add_hollow_box("base", (0.4, 0.3, 0.3), (0, 0, 0.15), 0.01, open_side="+z")
    spec.add_link("lid", "base", "revolute", (0, 0.15, 0.3), axis=(-1, 0, 0), limits=(0.0, 1.5), semantic="lid")
    spec.add_box("lid", (0.4, 0.3, 0.02), (0, 0, 0.31))


@pytest.fixture(scope="module")
def hand_made(tmp_path_factory):
    root = tmp_path_factory.mktemp("observability")
    _write(root, "Bottle", "cap", _round_cap)
    _write(root, "Bottle", "lid", _hinged_lid)
    env = gym.make("ArticulatedGoal-v0", split="val_novel", asset_root=str(root))
    yield env
    env.close()


def _difference(env, instance: str, start: float, goal: float) -> observability.GoalDifference:
    spec = EpisodeSpec("Bottle", instance, 0.3, 0, (start,), (goal,))
    env.reset(seed=0, options={"episode": spec})
    return env.unwrapped.goal_difference()


def test_a_symmetric_cap_turned_about_its_axis_is_not_observable(hand_made):
    d = _difference(hand_made, "cap", 0.5, 2 * np.pi)
    assert not d.observable
    assert d.area < observability.MIN_DIFFERING_AREA / 5  # not near the threshold: nothing differs


def test_an_asymmetric_lid_is_observable_even_for_a_short_turn(hand_made):
    assert _difference(hand_made, "lid", 0.0, 1.5).observable
    assert _difference(hand_made, "lid", 0.0, 0.2).observable  # its front edge rises 6 cm
    d = _difference(hand_made, "lid", 0.0, 0.0001)  # a tenth of a millimetre: nothing to see
    assert not d.observable


def test_reset_observable_drops_and_counts(hand_made, monkeypatch):
    env = hand_made
    counts = []
    for k in range(6):
        obs, info, spec, dropped = observability.reset_observable(env, np.random.default_rng(k), "Bottle", seed=5)
        assert spec.instance == "lid" and env.unwrapped.goal_difference().observable
        counts.append(dropped)
    assert max(counts) >= 1  # some draws were of the cap, and were set aside
    k = int(np.argmax(counts))
    first = observability.reset_observable(env, np.random.default_rng(k), "Bottle", seed=5)
    again = observability.reset_observable(env, np.random.default_rng(k), "Bottle", seed=5)
    assert again[2] == first[2] and again[3] == first[3] == counts[k]  # deterministic in the rng
    np.testing.assert_array_equal(again[0]["pointcloud"], first[0]["pointcloud"])
    rng = np.random.default_rng(0)
    # A category with no observable goal at all fails by name instead of looping forever.
    monkeypatch.setattr(
        env.unwrapped, "sample_episode_spec", lambda rng, category: EpisodeSpec("Bottle", "cap", 0.0, 0, (0.5,), (6.0,))
    )
    monkeypatch.setattr(observability, "MAX_DRAWS", 3)
    with pytest.raises(RuntimeError, match="Bottle: no observable goal in 3"):
        observability.reset_observable(env, rng, "Bottle", seed=5)
