"""Learned manipulation baselines: interaction collection, the inverse and Where2Act-style models, the SB3 agent."""

import json
import shutil
from dataclasses import asdict

import gymnasium as gym
import numpy as np
import pytest
import torch
from articulated_goal.baselines import collect
from articulated_goal.baselines.directions import cem_directions, fibonacci_sphere
from articulated_goal.baselines.fit import FitConfig, fit, split_by_episode
from articulated_goal.baselines.interactions import InteractionData, load_interactions
from articulated_goal.baselines.inverse import model as inverse
from articulated_goal.baselines.inverse import train as inverse_train
from articulated_goal.baselines.inverse.policy import InversePolicy
from articulated_goal.baselines.sb3_agent.agent import env_kwargs, load_agent, save_agent
from articulated_goal.baselines.sb3_agent.features import PointCloudPairExtractor
from articulated_goal.baselines.where2act import model as where2act
from articulated_goal.baselines.where2act import train as where2act_train
from articulated_goal.baselines.where2act.policy import Where2ActPolicy
from articulated_goal.common.checkpoint import CheckpointError, save_model_checkpoint
from articulated_goal.common.resources import shipped_checkpoint
from articulated_goal.envs.wrappers import REACH_HIGH, REACH_LOW, NormalizedSuctionActions, to_env_action

TINY = dict(num_points=256, resolution=(160, 120))


@pytest.fixture(scope="module")
def interactions(tmp_path_factory):
    out = tmp_path_factory.mktemp("interactions")
    collect.collect(out, episodes=3, steps=3, seed=5, **TINY)
    return out


def test_fibonacci_directions_are_unit_and_spread():
    d = fibonacci_sphere(64)
    assert d.shape == (64, 3) and np.allclose(np.linalg.norm(d, axis=1), 1)
    assert abs(d.mean(axis=0)).max() < 0.05  # balanced over the sphere
    assert (d @ d.T - 2 * np.eye(64)).max() < 0.95  # no two directions nearly coincide


def test_cem_finds_the_best_direction_of_a_known_score():
    target = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    best, value = cem_directions(lambda dirs: dirs @ target, np.random.default_rng(0))
    assert best @ target > 0.97 and value == pytest.approx(best @ target)


def test_collection_writes_labelled_episodes_and_resumes(interactions, capsys):
    files = sorted(interactions.glob("ep_*.npz"))
    assert len(files) == 3
    with np.load(files[0]) as d:
        t = len(d["point_index"])
        assert 1 <= t <= 3 and d["clouds"].shape == (t + 1, 256, 3) and d["action"].shape == (t, 6)
        # the action's point is the recorded cloud point, its displacement a Fibonacci direction × length
        assert np.allclose(d["action"][:, :3], d["clouds"][np.arange(t), d["point_index"]])
        dirs = fibonacci_sphere()[d["direction_index"]] * d["length"][:, None]
        assert np.allclose(d["action"][:, 3:], dirs, atol=1e-6)
        assert d["qpos"].shape[0] == t + 1 and np.isfinite(d["reward"]).all()
    collect.collect(interactions, episodes=3, steps=3, seed=5, **TINY)
    assert "collecting 0 episodes" in capsys.readouterr().out


def test_collection_is_deterministic_and_shards_partition(interactions, tmp_path):
    collect.collect(tmp_path, episodes=3, steps=3, seed=5, shard=(1, 2), **TINY)
    assert sorted(p.name for p in tmp_path.glob("ep_*.npz")) == ["ep_000001.npz"]
    with np.load(tmp_path / "ep_000001.npz") as a, np.load(interactions / "ep_000001.npz") as b:
        assert all(np.array_equal(a[k], b[k]) for k in ("clouds", "action", "qpos", "reward"))


def test_collection_reruns_a_truncated_episode_file(interactions, tmp_path, capsys):
    copy = tmp_path / "copy"
    shutil.copytree(interactions, copy)
    damaged = copy / "ep_000001.npz"
    damaged.write_bytes(damaged.read_bytes()[:1000])  # a full disk, a copy cut short
    with pytest.raises(ValueError, match="unreadable interaction file"):
        collect.read_episode(damaged)
    collect.collect(copy, episodes=3, steps=3, seed=5, **TINY)
    captured = capsys.readouterr()
    assert "collecting 1 episodes (2 already in" in captured.out and "regenerating" in captured.err
    again, original = collect.read_episode(damaged), collect.read_episode(interactions / "ep_000001.npz")
    assert all(np.array_equal(again[k], original[k]) for k in ("clouds", "action", "qpos", "reward"))


def test_collection_refuses_another_configuration(interactions):
    with pytest.raises(SystemExit, match="different configuration"):
        collect.collect(interactions, episodes=3, steps=2, seed=5, **TINY)


def test_collection_and_training_refuse_test_splits(interactions, tmp_path):
    for split in ("test_seen", "test_unseen"):
        with pytest.raises(SystemExit, match=f"--split: '{split}' is a test split; never train") as exc:
            collect.main(["--split", split, "--episodes", "1", "--out", str(tmp_path / split)])
        assert "\n" not in str(exc.value.code) and not (tmp_path / split).exists()
    leaked = tmp_path / "leaked"
    shutil.copytree(interactions, leaked)  # as if collected on a test split
    config = json.loads((leaked / "collect_config.json").read_text())
    (leaked / "collect_config.json").write_text(json.dumps({**config, "split": "test_unseen"}))
    for main in (inverse_train.main, where2act_train.main):
        with pytest.raises(SystemExit, match=r"leaked/collect_config.json: 'test_unseen' is a test split"):
            main(["--data", str(interactions), str(leaked), "--out", str(tmp_path / "run"), "--steps", "1"])
    assert not (tmp_path / "run").exists()


def test_loading_interactions_labels_motion(interactions, tmp_path):
    data = load_interactions(interactions)
    assert len(data) == len(data.moved) == len(data.reward) >= 3
    with np.load(sorted(interactions.glob("ep_*.npz"))[0]) as d:
        t = len(d["point_index"])
        assert np.array_equal(data.before(t - 1), d["clouds"][t - 1])
        assert np.array_equal(data.after(t - 1), d["clouds"][t])
        moved = np.abs(d["qpos"][1:] - d["qpos"][:-1]).max(axis=1) > 0.01
        assert np.array_equal(data.moved[:t], moved)
        assert np.allclose(data.direction[:t] * data.length[:t, None], d["action"][:, 3:], atol=1e-6)
    with pytest.raises(FileNotFoundError, match="articulated-goal-collect"):
        load_interactions(tmp_path)
    (tmp_path / "ep_000000.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="unreadable interaction file"):
        load_interactions(tmp_path)


MODELS = {
    "inverse": (
        inverse,
        inverse.InverseModel,
        inverse.InverseConfig(num_points=128),
        inverse.InverseModel.load,
        InversePolicy,
    ),
    "where2act": (
        where2act,
        where2act.Where2ActModel,
        where2act.Where2ActConfig(num_points=128),
        where2act.Where2ActModel.load,
        Where2ActPolicy,
    ),
}


@pytest.fixture(scope="module", params=sorted(MODELS))
def trained(request, interactions, tmp_path_factory):
    """A model of each kind trained for a few steps on the tiny collection."""
    module, cls, cfg, loader, policy = MODELS[request.param]
    data = load_interactions(interactions)
    eligible = np.ones(len(data), dtype=bool)
    train_idx, val_idx = split_by_episode(data, eligible)
    if len(val_idx) == 0:  # three episodes: episode 0 is the only validation episode
        pytest.skip("no validation interactions")
    out = tmp_path_factory.mktemp(request.param)
    fit_cfg = FitConfig(steps=3, batch_size=2, val_every=3, val_batches=1, threads=1)
    batch_fn = lambda ix, rng: module.make_batch(data, ix, rng, cfg)  # noqa: E731
    best = fit(lambda: cls(cfg), module.FORMAT, asdict(cfg), batch_fn, module.loss, train_idx, val_idx, fit_cfg, out)
    return request.param, best, out, (module, cls, cfg, loader, policy, data, batch_fn, train_idx, val_idx)


def test_model_forward_and_loss_are_finite_and_trainable(trained):
    name, _, _, (module, cls, cfg, _, _, data, batch_fn, train_idx, _) = trained
    torch.manual_seed(0)
    model = cls(cfg)
    batch = batch_fn(train_idx[:2], np.random.default_rng(0))
    terms = module.loss(model, batch)
    assert all(torch.isfinite(v) for v in terms.values())
    terms["loss"].backward()
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    assert any(g.abs().sum() > 0 for g in grads)


def test_training_writes_checkpoints_and_a_log_and_resumes(trained):
    name, best, out, (module, cls, cfg, loader, *_rest, data, batch_fn, train_idx, val_idx) = trained
    assert best.exists() and (out / "last.pt").exists()
    assert "val" in (out / "log.csv").read_text()
    model = loader(best)
    assert model.cfg == cfg
    with pytest.raises(SystemExit, match="--resume"):
        fit(
            lambda: cls(cfg),
            module.FORMAT,
            asdict(cfg),
            batch_fn,
            module.loss,
            train_idx,
            val_idx,
            FitConfig(steps=3, batch_size=2, val_every=3, val_batches=1, threads=1),
            out,
        )
    fit(
        lambda: cls(cfg),
        module.FORMAT,
        asdict(cfg),
        batch_fn,
        module.loss,
        train_idx,
        val_idx,
        FitConfig(steps=4, batch_size=2, val_every=2, val_batches=1, threads=1),
        out,
        resume=True,
    )
    assert torch.load(out / "last.pt", weights_only=True)["train_state"]["step"] == 4


def test_missing_corrupt_or_foreign_checkpoints_fail_clearly(trained, tmp_path):
    name, best, *_, (module, cls, cfg, loader, *_rest) = trained
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        loader(tmp_path / "missing.pt")
    (tmp_path / "bad.pt").write_bytes(b"\x00garbage")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        loader(tmp_path / "bad.pt")
    other = "where2act" if name == "inverse" else "inverse"
    o_module, o_cls, o_cfg = MODELS[other][:3]
    save_model_checkpoint(tmp_path / "other.pt", o_module.FORMAT, o_cls(o_cfg), asdict(o_cfg), {})
    with pytest.raises(CheckpointError, match=f"not a {module.FORMAT} checkpoint"):
        loader(tmp_path / "other.pt")
    wrong = cls(cfg)
    save_model_checkpoint(tmp_path / "wrong.pt", module.FORMAT, wrong, {**asdict(cfg), "hidden": 7}, {})
    with pytest.raises(CheckpointError, match="do not match"):
        loader(tmp_path / "wrong.pt")


def _episode(env, policy, seed=3):
    obs, info = env.reset(seed=seed)
    policy.seed(seed)
    policy.reset(obs, info)
    actions, infos, done = [], [], False
    while not done:
        action = policy.act(obs)
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        infos.append(info)
        done = terminated or truncated
    return np.array(actions), infos


def test_learned_policies_run_episodes_deterministically(trained, door_env):
    *_, (_, _, _, _, policy_cls, *_rest) = trained
    policy = policy_cls(trained[1], seed=0)
    a1, infos = _episode(door_env, policy)
    a2, _ = _episode(door_env, policy)
    assert a1.shape[1] == 6 and np.isfinite(a1).all() and infos[-1]["step"] == len(a1)
    assert np.array_equal(a1, a2)
    # every drag within the env's limit
    assert (np.linalg.norm(a1[:, 3:], axis=1) <= 0.3 + 1e-6).all()


# ------------------------------------------------------------------------------------------------ SB3 agent


def test_action_adapter_snaps_onto_the_surface_and_checks_input():
    surface = np.random.default_rng(0).uniform(-0.3, 0.3, size=(100, 3)) + [0, -0.2, 0.5]
    a = to_env_action(np.array([0.1, -0.2, 0.3, 1.0, -1.0, 0.5]), surface)
    assert any(np.allclose(a[:3], p) for p in surface)
    assert np.allclose(a[3:], [0.3, -0.3, 0.15])
    with pytest.raises(ValueError, match="shape"):
        to_env_action(np.zeros(5), surface)
    with pytest.raises(ValueError, match="NaN"):
        to_env_action(np.array([np.nan, 0, 0, 0, 0, 0]), surface)


def test_action_adapter_snaps_to_the_point_a_kd_tree_finds():
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(1)
    for _ in range(50):
        surface = (rng.uniform(-0.6, 0.6, size=(int(rng.integers(10, 5000)), 3)) + [0, -0.2, 0.5]).astype(np.float32)
        action = rng.uniform(-1.2, 1.2, 6)
        target = REACH_LOW + (np.clip(action[:3], -1, 1) + 1) / 2 * (REACH_HIGH - REACH_LOW)
        assert np.array_equal(to_env_action(action, surface)[:3], surface[cKDTree(surface).query(target)[1]])


def test_features_extractor_output_and_errors():
    space = gym.spaces.Dict(
        {k: gym.spaces.Box(-np.inf, np.inf, (64, 3), np.float32) for k in ("pointcloud", "goal_pointcloud")}
    )
    ex = PointCloudPairExtractor(space, width=32)
    obs = {k: torch.randn(5, 64, 3) for k in space.spaces}
    out = ex(obs)
    assert out.shape == (5, ex.features_dim) == (5, 67) and torch.isfinite(out).all()
    # the goal matters: moving part of the goal cloud changes the features
    moved = {**obs, "goal_pointcloud": obs["goal_pointcloud"].clone()}
    moved["goal_pointcloud"][:, :10] += 0.5
    assert not torch.allclose(ex(moved), out)
    with pytest.raises(ValueError, match="pointcloud"):
        PointCloudPairExtractor(gym.spaces.Dict({"pointcloud": space["pointcloud"]}))


@pytest.fixture(scope="module")
def sb3_env():
    env = gym.make(
        "ArticulatedGoal-v0",
        split="test_unseen",
        categories=["Door"],
        camera_resolution=(160, 120),
        **env_kwargs("pointcloud"),
    )
    yield env
    env.close()


def test_sb3_agent_saves_loads_and_acts_as_a_policy(sb3_env, tmp_path):
    from articulated_goal.baselines.sb3_agent.policy import SB3Policy
    from articulated_goal.baselines.sb3_agent.train import build_model
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: NormalizedSuctionActions(sb3_env)])
    model = build_model("pointcloud", venv, seed=0)
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(1)  # PPO collects one full rollout (n_steps), then runs its update epochs
    assert any(not torch.equal(a, b.detach()) for a, b in zip(before, model.policy.parameters()))
    save_agent(model, tmp_path / "agent.zip", {"algorithm": "PPO", "obs_mode": "pointcloud"})
    policy = SB3Policy(sb3_env, tmp_path / "agent.zip")
    actions, infos = _episode(sb3_env, policy)
    again, _ = _episode(sb3_env, policy)
    assert np.array_equal(actions, again)
    assert all(i["attached"] for i in infos)  # the adapter puts every suction point on the surface


def test_sb3_checkpoint_errors_are_clear(sb3_env, tmp_path):
    from articulated_goal.baselines.sb3_agent.policy import SB3Policy

    with pytest.raises(FileNotFoundError, match="articulated-goal-train-sb3"):
        SB3Policy(sb3_env, tmp_path / "none.zip")
    (tmp_path / "bad.zip").write_bytes(b"junk")
    with pytest.raises(CheckpointError, match="not an articulated-goal SB3 checkpoint"):
        load_agent(tmp_path / "bad.zip")


def test_sb3_agent_refuses_an_env_with_other_observations(sb3_env, door_env, tmp_path):
    from articulated_goal.baselines.sb3_agent.policy import SB3Policy
    from articulated_goal.baselines.sb3_agent.train import build_model
    from stable_baselines3.common.vec_env import DummyVecEnv

    model = build_model("pointcloud", DummyVecEnv([lambda: NormalizedSuctionActions(sb3_env)]), seed=0)
    save_agent(model, tmp_path / "agent.zip", {"algorithm": "PPO", "obs_mode": "pointcloud"})
    with pytest.raises(CheckpointError, match="trained on observations"):
        SB3Policy(door_env, tmp_path / "agent.zip")
    save_agent(model, tmp_path / "sac.zip", {"algorithm": "SAC"})
    with pytest.raises(CheckpointError, match="SAC"):
        load_agent(tmp_path / "sac.zip")


def test_training_is_reproducible_from_its_seed(trained, tmp_path):
    *_, (module, cls, cfg, *_rest, data, batch_fn, train_idx, val_idx) = trained
    fit_cfg = FitConfig(steps=2, batch_size=2, val_every=2, val_batches=1, threads=1, seed=3)
    weights = []
    for run in ("a", "b"):
        best = fit(
            lambda: cls(cfg),
            module.FORMAT,
            asdict(cfg),
            batch_fn,
            module.loss,
            train_idx,
            val_idx,
            fit_cfg,
            tmp_path / run,
        )
        weights.append(torch.load(best, weights_only=True)["model"])
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])


def synthetic_interactions(seed: int = 0, episodes: int = 4, steps: int = 3, points: int = 160) -> InteractionData:
    """Random clouds and actions: examples whose batches depend on numpy alone, the same on every machine."""
    rng = np.random.default_rng(seed)
    clouds = [rng.normal(size=(steps + 1, points, 3)).astype(np.float32) for _ in range(episodes)]
    goals = [rng.normal(size=(points, 3)).astype(np.float32) for _ in range(episodes)]
    k = episodes * steps
    d = rng.normal(size=(k, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return InteractionData(
        clouds=clouds,
        goal_clouds=goals,
        episode=np.repeat(np.arange(episodes), steps),
        step=np.tile(np.arange(steps), episodes),
        point_index=rng.integers(0, points, k),
        direction=d.astype(np.float32),
        length=rng.uniform(0.05, 0.2, k).astype(np.float32),
        reward=rng.normal(0, 0.2, k),
        moved=rng.random(k) < 0.6,
    )


# Training losses of the first four steps and the validation losses at steps 2 and 4 of a tiny fit (seed 3) on
# ``synthetic_interactions()`` by the trainer from before common.training (commit 721dc31): a change of the batch
# stream, of the update order or of the validation batches changes them (the four steps' losses differ from each
# other by 20-60%). They were recorded on an AVX512 CPU; other CPUs' kernels round differently, which three Adam steps
# of batch 2 grow to ~0.1% (an AVX2 CPU), hence CROSS_CPU_REL; a resumed run is compared with the whole one of the
# same machine, tightly.
CROSS_CPU_REL = 5e-3
PREVIOUS_FIT_LOSSES = {
    "inverse": (
        [5.889916896820068, 6.282370567321777, 6.396976947784424, 5.383512020111084],
        [6.046558380126953, 6.067744731903076],
    ),
    "where2act": (
        [1.2105332612991333, 1.5571117401123047, 0.6640186905860901, 0.9891090989112854],
        [0.74564129114151, 0.7511853575706482],
    ),
}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_fit_matches_the_previous_trainer_and_resumes_its_last_pt(name, tmp_path):
    module, cls, cfg = MODELS[name][:3]
    data = synthetic_interactions()
    train_idx, val_idx = np.flatnonzero(data.episode != 0), np.flatnonzero(data.episode == 0)
    seen = []

    def loss(model, batch):
        terms = module.loss(model, batch)
        if model.training:
            seen.append(float(terms["loss"].detach()))
        return terms

    def run(out, steps: int, resume: bool = False) -> None:
        fit(
            lambda: cls(cfg),
            module.FORMAT,
            asdict(cfg),
            lambda ix, rng: module.make_batch(data, ix, rng, cfg),
            loss,
            train_idx,
            val_idx,
            FitConfig(steps=steps, batch_size=2, val_every=2, val_batches=1, threads=1, seed=3),
            out,
            resume,
        )

    losses, val_losses = PREVIOUS_FIT_LOSSES[name]
    run(tmp_path / "whole", 4)
    assert seen == pytest.approx(losses, rel=CROSS_CPU_REL)
    whole = list(seen)
    rows = [r.split(",") for r in (tmp_path / "whole" / "log.csv").read_text().splitlines()]
    val = [float(r[rows[0].index("loss")]) for r in rows[1:] if r[1] == "val"]
    assert val == pytest.approx(val_losses, rel=CROSS_CPU_REL)

    cut = tmp_path / "cut"  # stopped at step 2, its last.pt rewritten in the layout of baselines.fit before
    run(cut, 2)
    payload = torch.load(cut / "last.pt", weights_only=True)
    state = payload["train_state"]
    payload["train_state"] = {k: state[k] for k in ("optimizer", "step", "best_val")}
    payload["meta"] = {
        "fit": payload["meta"]["fit"],
        "train_examples": len(train_idx),
        "val_examples": len(val_idx),
        "commit": None,
        "step": 2,
        "wall_s": 0.5,
        "val_loss": state["best_val"],
    }
    torch.save(payload, cut / "last.pt")
    seen.clear()
    run(cut, 4, resume=True)
    assert seen == pytest.approx(whole[2:], rel=1e-6)
    assert torch.load(cut / "last.pt", weights_only=True)["meta"]["wall_s"] > 0.5  # counts on from the old file


@pytest.mark.parametrize("name", sorted(MODELS))
def test_the_shipped_checkpoints_load(name):
    model = MODELS[name][3](shipped_checkpoint(f"{name}.pt"))
    assert not model.training and model.cfg.num_points > 0


@pytest.mark.parametrize("name", sorted(MODELS))
def test_training_command_lines_train_keep_snapshots_and_resume(name, interactions, tmp_path, capsys):
    main = {"inverse": inverse_train.main, "where2act": where2act_train.main}[name]
    args = [
        "--data",
        str(interactions),
        "--out",
        str(tmp_path),
        "--steps",
        "2",
        "--batch-size",
        "2",
        "--val-every",
        "2",
        "--num-points",
        "128",
        "--threads",
        "1",
        "--keep-every",
        "1",
    ]
    try:
        main(args)
    except ValueError as exc:  # the inverse model needs interactions of the validation episode that moved a joint
        if "need training and validation examples" not in str(exc):
            raise
        pytest.skip("no validation examples in the tiny collection")
    assert "val examples" in capsys.readouterr().out
    assert MODELS[name][3](tmp_path / "best.pt").cfg.num_points == 128
    assert sorted(p.name for p in tmp_path.glob("step_*.pt")) == ["step_1.pt", "step_2.pt"]
    main([*args, "--steps", "3", "--resume"])
    assert torch.load(tmp_path / "last.pt", weights_only=True)["train_state"]["step"] == 3


def test_sb3_monitor_segments_are_read_in_time_order(tmp_path):
    from articulated_goal.baselines.sb3_agent.learning_curve import read_monitor

    # Two segments of a resumed run in SB3's Monitor format; the second started 100 s after the first.
    (tmp_path / "monitor-01.monitor.csv").write_text(
        '#{"t_start": 1100.0, "env_id": "x"}\nr,l,t,success\n0.5,3,2.0,True\n'
    )
    (tmp_path / "monitor-00.monitor.csv").write_text(
        '#{"t_start": 1000.0, "env_id": "x"}\nr,l,t,success\n0.1,5,1.5,False\n0.9,2,4.0,True\n'
    )
    m = read_monitor(tmp_path)
    assert m["steps"].tolist() == [5, 7, 10] and m["return"].tolist() == [0.1, 0.9, 0.5]
    assert m["success"].tolist() == [0.0, 1.0, 1.0] and m["time"].tolist() == [1.5, 4.0, 102.0]
    (tmp_path / "monitor-02.monitor.csv").write_text("r,l,t\n")
    with pytest.raises(ValueError, match="monitor-02.monitor.csv: not an SB3 monitor file"):
        read_monitor(tmp_path)
    with pytest.raises(FileNotFoundError, match="no monitor"):
        read_monitor(tmp_path / "missing")


@pytest.mark.parametrize("steps", [64, 160])  # under one rollout of 128; one rollout and a short one
def test_sb3_training_trains_exactly_the_steps_asked_with_a_progress_bar(steps, tmp_path, capsys):
    from articulated_goal.baselines.sb3_agent.agent import read_meta
    from articulated_goal.baselines.sb3_agent.train import train

    model = train(tmp_path / "run", "state", timesteps=steps, envs=1, save_every=10**6, resolution=(80, 60))
    assert read_meta(model)["timesteps"] == steps
    err = capsys.readouterr().err
    assert f"{steps}/{steps}" in err  # the tqdm bar, with or without rich installed


def test_sb3_training_refuses_a_step_count_the_envs_cannot_reach(tmp_path, capsys):
    from articulated_goal.baselines.sb3_agent.train import main

    with pytest.raises(SystemExit, match=r"--steps 63 is not a multiple of --workers 2 .*take 62 or 64"):
        main(["--steps", "63", "--workers", "2", "--out", str(tmp_path)])
