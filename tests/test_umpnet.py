"""The UMPNet-style baseline: its labels, its model's outputs, that it learns, its checkpoint and its registry
policy."""

from dataclasses import asdict

import gymnasium as gym
import numpy as np
import pytest
import torch
from articulated_goal.baselines.fit import FitConfig, fit
from articulated_goal.baselines.interactions import InteractionData
from articulated_goal.baselines.umpnet import model as umpnet
from articulated_goal.baselines.where2act import model as where2act
from articulated_goal.common.checkpoint import CheckpointError, save_model_checkpoint
from articulated_goal.eval.benchmark import registry

CFG = umpnet.UMPNetConfig(num_points=128)


def joint_interactions(seed: int = 0, episodes: int = 3, steps: int = 4, points: int = 160) -> InteractionData:
    """Random clouds and actions on one joint of range [0, 1] whose value walks by ±0.2 per step."""
    rng = np.random.default_rng(seed)
    clouds = [rng.normal(size=(steps + 1, points, 3)).astype(np.float32) for _ in range(episodes)]
    qpos = [np.cumsum(np.r_[0.5, rng.choice([-0.2, 0.0, 0.2], steps)])[:, None] for _ in range(episodes)]
    k = episodes * steps
    d = rng.normal(size=(k, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    moved = np.concatenate([np.abs(np.diff(q[:, 0])) > 0.01 for q in qpos])
    return InteractionData(
        clouds=clouds,
        goal_clouds=[rng.normal(size=(points, 3)).astype(np.float32) for _ in range(episodes)],
        episode=np.repeat(np.arange(episodes), steps),
        step=np.tile(np.arange(steps), episodes),
        point_index=rng.integers(0, points, k),
        direction=d.astype(np.float32),
        length=rng.uniform(0.05, 0.3, k).astype(np.float32),
        reward=np.zeros(k),
        moved=moved,
        qpos=qpos,
        goal_qpos=[np.array([1.0]) for _ in range(episodes)],
        limits=[np.array([[0.0, 1.0]]) for _ in range(episodes)],
    )


def test_progress_and_arrow_of_time_labels():
    limits = np.array([[0.0, 2.0], [-1.0, 1.0]])
    # joint 0 moves 0.4 of 2.0 toward the reference, joint 1 0.2 of 2.0 away from it
    value = umpnet.progress(np.array([0.0, 0.0]), np.array([0.8, -0.4]), np.array([2.0, 0.5]), limits)
    assert value == pytest.approx(0.4 - 0.2)
    assert umpnet.arrow_class(value, 0.02) == umpnet.TOWARD
    assert umpnet.arrow_class(-value, 0.02) == umpnet.AWAY
    assert umpnet.arrow_class(0.01, 0.02) == umpnet.STATIC
    # a joint without a finite range counts in its own units
    assert umpnet.progress(np.array([0.0]), np.array([1.0]), np.array([3.0]), np.array([[-np.inf, np.inf]])) == 1.0


def test_references_are_never_the_interactions_own_states():
    data = joint_interactions()
    rng = np.random.default_rng(0)
    k = 5  # episode 1, step 1: its before and after are states 1 and 2
    seen = set()
    for _ in range(200):
        cloud, q = umpnet.reference_state(data, k, rng, goal_fraction=0.5)
        match = [r for r in range(5) if np.array_equal(cloud, data.clouds[1][r])]
        seen.add(match[0] if match else "goal")
        if match:
            assert np.array_equal(q, data.qpos[1][match[0]])
        else:
            assert np.array_equal(cloud, data.goal_clouds[1]) and np.array_equal(q, data.goal_qpos[1])
    assert seen == {0, 3, 4, "goal"}


def test_batches_need_joint_values():
    data = joint_interactions()
    data.qpos = []
    with pytest.raises(ValueError, match="joint values"):
        umpnet.make_batch(data, np.arange(2), np.random.default_rng(0), CFG)


def test_model_output_shapes():
    torch.manual_seed(0)
    model = umpnet.UMPNetModel(CFG)
    logits, joint = model(torch.randn(2, 128, 3), torch.randn(2, 128, 3))
    assert logits.shape == (2, 128) and joint.shape == (2, 128, model.joint_dim)
    arrow, magnitude = model.direction_heads(joint[:, :5], torch.randn(2, 5, 3), torch.rand(2, 5))
    assert arrow.shape == (2, 5, 3) and magnitude.shape == (2, 5)
    score = model.score(joint[0, :7], torch.randn(7, 3), torch.rand(7))
    assert score.shape == (7,) and torch.isfinite(score).all()


def test_loss_decreases_on_a_fixed_batch():
    data = joint_interactions()
    batch = umpnet.make_batch(data, np.arange(len(data)), np.random.default_rng(0), CFG)
    assert set(batch["arrow"].tolist()) <= {umpnet.AWAY, umpnet.STATIC, umpnet.TOWARD}
    torch.manual_seed(0)
    model = umpnet.UMPNetModel(CFG)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    losses = []
    for _ in range(30):
        terms = umpnet.loss(model, batch)
        optimizer.zero_grad()
        terms["loss"].backward()
        optimizer.step()
        losses.append(float(terms["loss"].detach()))
    assert all(np.isfinite(losses)) and losses[-1] < 0.5 * losses[0]


def test_balanced_position_weights():
    w = umpnet.balanced_weights(torch.tensor([1.0, 1.0, 1.0, 0.0]))
    assert w[:3].sum() == pytest.approx(w[3]) and w.sum() == pytest.approx(4)
    assert torch.equal(umpnet.balanced_weights(torch.ones(3)), torch.ones(3))


def test_checkpoint_round_trip_and_foreign_files(tmp_path):
    data = joint_interactions()
    train_idx, val_idx = np.flatnonzero(data.episode != 0), np.flatnonzero(data.episode == 0)
    best = fit(
        lambda: umpnet.UMPNetModel(CFG),
        umpnet.FORMAT,
        asdict(CFG),
        lambda ix, rng: umpnet.make_batch(data, ix, rng, CFG),
        umpnet.loss,
        train_idx,
        val_idx,
        FitConfig(steps=2, batch_size=2, val_every=2, val_batches=1, threads=1),
        tmp_path / "run",
    )
    assert umpnet.UMPNetModel.load(best).cfg == CFG
    other = where2act.Where2ActConfig(num_points=128)
    save_model_checkpoint(tmp_path / "w2a.pt", where2act.FORMAT, where2act.Where2ActModel(other), asdict(other), {})
    with pytest.raises(CheckpointError, match="not a articulated-goal/umpnet checkpoint"):
        umpnet.UMPNetModel.load(tmp_path / "w2a.pt")


def test_the_registry_policy_acts_in_the_env():
    entry = registry.policy_entry("umpnet")
    registry.check_checkpoint(entry, "umpnet", None)  # the shipped checkpoint loads as data
    env = gym.make("ArticulatedGoal-v0", split="test_unseen", categories=["Door"], camera_resolution=(160, 120))
    try:
        policy = registry.build_policy(entry, env, None, seed=0)
        obs, info = env.reset(seed=3)
        policy.reset(obs, info)
        action = policy.act(obs)
        assert env.action_space.shape == (6,) and env.action_space.contains(action)
        assert np.linalg.norm(action[3:]) <= 0.3 + 1e-6
        _, _, _, _, info = env.step(action)
        assert info["step"] == 1
    finally:
        env.close()


def _damping_run(tmp_path, monkeypatch, damping: bool) -> list[np.ndarray]:
    """Three steps of UMPNetPolicy with scripted drags (+x, -x, +x) on scripted observations: the second step's
    scene moved and lies farther from the goal than the first's, the third's moved and lies nearer."""
    from articulated_goal.baselines.pair_policy import DragSearchPolicy
    from articulated_goal.baselines.umpnet.policy import UMPNetPolicy
    from articulated_goal.policies.base import Decision

    path = tmp_path / "umpnet.pt"
    save_model_checkpoint(path, umpnet.FORMAT, umpnet.UMPNetModel(CFG), asdict(CFG), {})
    drags = iter([np.array([0.2, 0.0, 0.0]), np.array([-0.2, 0.0, 0.0]), np.array([0.2, 0.0, 0.0])])
    monkeypatch.setattr(
        DragSearchPolicy, "choose", lambda self, inputs, weight, points: Decision(points[0], next(drags))
    )
    rng = np.random.default_rng(0)
    goal = rng.uniform(0, 1, size=(400, 3))
    clouds = [goal + [0.0, 0.0, 0.05], goal + [0.0, 0.0, 0.3], goal + [0.0, 0.0, 0.02]]  # gap: small, grown, small
    policy = UMPNetPolicy(path, seed=0, damping=damping)
    policy.reset({"pointcloud": clouds[0], "goal_pointcloud": goal}, {})
    return [policy.act({"pointcloud": c, "goal_pointcloud": goal})[3:] for c in clouds]


def test_damping_halves_a_drag_that_reverses_one_which_took_the_scene_away_from_the_goal(tmp_path, monkeypatch):
    damped = _damping_run(tmp_path, monkeypatch, damping=True)
    # the third drag reverses too, but after a step that brought the scene nearer: no further halving
    np.testing.assert_allclose(damped, [[0.2, 0, 0], [-0.1, 0, 0], [0.1, 0, 0]], atol=1e-6)
    undamped = _damping_run(tmp_path, monkeypatch, damping=False)
    np.testing.assert_allclose(undamped, [[0.2, 0, 0], [-0.2, 0, 0], [0.2, 0, 0]], atol=1e-6)


def test_the_undamped_ablation_is_registered():
    assert registry.policy_entry("umpnet-undamped").description.startswith("umpnet without")
