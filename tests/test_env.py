"""ArticulatedGoal-v0: API checkers, determinism, suction physics, bad inputs (docs/design.md §3.1)."""

import json

import gymnasium as gym
import numpy as np
import pytest
from articulated_goal.envs.articulated_goal_env import ArticulatedGoalEnv
from articulated_goal.policies.oracle import OraclePolicy
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env


@pytest.mark.parametrize("kwargs", [{}, {"privileged": True}, {"obs_mode": "state"}])
def test_gymnasium_and_sb3_checkers(kwargs):
    env = gym.make("ArticulatedGoal-v0", split="test_unseen", categories=["Box"], num_points=512, **kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)
    env.close()


def test_observation_contract(fridge_env):
    obs, info = fridge_env.reset(seed=3)
    assert obs["pointcloud"].shape == (5000, 3) and obs["pointcloud"].dtype == np.float32
    assert obs["goal_pointcloud"].shape == (5000, 3)
    assert obs["pointcloud"][:, 2].min() > 0.005  # floor removed
    assert set(np.unique(obs["segmentation"])) >= {-1}
    spec = fridge_env.unwrapped.episode_spec
    j = spec["target_joint"]
    assert obs["qpos"][j] == pytest.approx(spec["qpos_start"][j], abs=1e-5)
    assert obs["goal_qpos"][j] == pytest.approx(spec["qpos_goal"][j], abs=1e-5)
    for key in (
        "normalized_distance",
        "normalized_distance_paper",
        "success",
        "d0",
        "distance",
        "progress",
        "attached",
        "on_target_link",
        "category",
        "instance",
        "joint_type",
        "step",
    ):
        assert key in info
    assert info["normalized_distance"] == 1.0 and info["step"] == 0 and info["progress"] == 0.0
    frame = fridge_env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 1


def _rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [obs]
    infos = [info]
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        out.append(obs)
        infos.append(info)
        if te or tr:
            break
    return out, infos


def test_same_seed_same_episode_same_numbers(door_env):
    pol = OraclePolicy(door_env)
    obs, info = door_env.reset(seed=11)
    actions = [pol.act(obs)]
    spec = door_env.unwrapped.episode_spec
    a, ia = _rollout(door_env, 11, actions)
    b, ib = _rollout(door_env, 11, actions)
    assert door_env.unwrapped.episode_spec == spec
    for oa, ob in zip(a, b):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
    assert ia == ib
    # a different seed gives a different episode
    door_env.reset(seed=12)
    assert door_env.unwrapped.episode_spec != spec


def test_replay_from_spec_matches_seeded_reset(door_env):
    obs_seeded, _ = door_env.reset(seed=5)
    spec = door_env.unwrapped.episode_spec
    door_env.reset(seed=6)
    obs_replay, info = door_env.reset(seed=5, options={"episode": spec})
    for key in obs_seeded:
        np.testing.assert_array_equal(obs_replay[key], obs_seeded[key])
    assert door_env.unwrapped.episode_spec == spec
    assert info["category"] == "Door" and info["instance"] == spec["instance"]


def test_the_spec_is_json_and_replays_the_episode_alone(door_env):
    """``episode_spec`` is plain data holding the seed of its clouds: replayed without a seed, it is the episode."""
    obs_drawn, _ = door_env.reset()  # unseeded: the seed is drawn, and the spec keeps it
    spec = json.loads(json.dumps(door_env.unwrapped.episode_spec))
    assert isinstance(spec["seed"], int)
    door_env.reset(seed=6)
    obs_replay, _ = door_env.reset(options={"episode": spec})
    for key in obs_drawn:
        np.testing.assert_array_equal(obs_replay[key], obs_drawn[key])
    assert door_env.unwrapped.episode_spec == spec
    # a spec written before specs had a seed replays under the reset's seed, with the clouds it always had
    obs_seeded, _ = door_env.reset(seed=5)
    old = {k: v for k, v in door_env.unwrapped.episode_spec.items() if k != "seed"}
    obs_old, _ = door_env.reset(seed=5, options={"episode": old})
    for key in obs_seeded:
        np.testing.assert_array_equal(obs_old[key], obs_seeded[key])
    with pytest.raises(ValueError, match=r"reset\(seed=7\) contradicts the episode spec's seed 5"):
        door_env.reset(seed=7, options={"episode": {**old, "seed": 5}})


def test_suction_on_target_moves_joint_and_base_moves_nothing(door_env):
    obs, _ = door_env.reset(seed=7)
    j = int(obs["target_joint"])
    q0 = obs["qpos"].copy()
    base_pts = obs["pointcloud"][obs["segmentation"] == -1]
    assert len(base_pts) > 0
    obs, r, te, tr, info = door_env.step(np.concatenate([base_pts[0], [0.0, -0.25, 0.0]]).astype(np.float32))
    assert info["attached"] and not info["on_target_link"]
    np.testing.assert_allclose(obs["qpos"], q0, atol=1e-4)
    assert r == pytest.approx(0.0, abs=1e-4)

    pol = OraclePolicy(door_env)
    obs, r, te, tr, info = door_env.step(pol.act(obs))
    assert info["attached"] and info["on_target_link"]
    assert abs(obs["qpos"][j] - q0[j]) > 0.1
    assert r > 0.1 and info["normalized_distance"] < 0.9
    # the signed progress toward the goal: the normalized distance's complement while short of the goal
    assert info["progress"] == pytest.approx((obs["qpos"][j] - q0[j]) / (obs["goal_qpos"][j] - q0[j]), abs=1e-4)
    assert info["progress"] == pytest.approx(1 - info["normalized_distance"])


def test_no_attachment_far_from_the_object(door_env):
    obs, _ = door_env.reset(seed=8)
    q0 = obs["qpos"].copy()
    obs, r, te, tr, info = door_env.step(np.array([1.4, 1.4, 1.9, 0.0, -0.3, 0.0], dtype=np.float32))
    assert not info["attached"]
    np.testing.assert_array_equal(obs["qpos"], q0)


def test_unactuated_joints_do_not_drift(fridge_env):
    obs, _ = fridge_env.reset(seed=21)
    q0 = obs["qpos"].copy()
    u = fridge_env.unwrapped
    u.world.step(480)  # 2 s with zero action
    assert np.abs(u.world.qpos() - q0[: len(u.world.qpos())]).max() < 1e-4


def test_truncated_at_category_budget(door_env):
    obs, info = door_env.reset(seed=9)
    steps = 0
    while True:
        obs, r, te, tr, info = door_env.step(np.array([1.4, 1.4, 1.9, 0, 0, 0], dtype=np.float32))
        steps += 1
        if te or tr:
            break
    assert tr and not te and steps == info["max_steps"] == 11  # UMPNet Door budget 10 + first step
    with pytest.raises(RuntimeError, match="reset"):
        door_env.step(np.zeros(6, dtype=np.float32))


@pytest.mark.parametrize(
    "action, message",
    [
        (np.zeros(5, dtype=np.float32), "shape"),
        (np.zeros((2, 3), dtype=np.float32), "shape"),
        (np.array(["a"] * 6), "dtype"),
        (np.array([0, 0, 0.5, np.nan, 0, 0], dtype=np.float32), "NaN"),
        (np.array([0, 0, 0.5, 0, np.inf, 0], dtype=np.float64), "NaN or inf"),
    ],
)
def test_bad_actions_raise_and_change_nothing(door_env, action, message):
    obs, _ = door_env.reset(seed=4)
    u = door_env.unwrapped
    q0, steps = u.world.qpos().copy(), u.steps
    with pytest.raises(ValueError, match=message):
        u.step(action)
    np.testing.assert_array_equal(u.world.qpos(), q0)
    assert u.steps == steps


def test_unknown_split_category_and_kwargs_list_valid_ones():
    with pytest.raises(ValueError, match="test_unseen"):
        ArticulatedGoalEnv(split="validation")
    with pytest.raises(ValueError, match="Refrigerator"):
        ArticulatedGoalEnv(split="train", categories=["Fridge"])
    with pytest.raises(ValueError, match="Door"):  # a test category asked for in a train split
        ArticulatedGoalEnv(split="test_seen", categories=["Door"])
    with pytest.raises(ValueError, match="state"):
        ArticulatedGoalEnv(obs_mode="rgbd")
    with pytest.raises(ValueError, match="paper"):
        ArticulatedGoalEnv(scoring="lenient")


def test_episode_spec_for_another_object_is_rejected(door_env):
    door_env.reset(seed=1)
    spec = dict(door_env.unwrapped.episode_spec)
    with pytest.raises(ValueError, match="joint values"):
        door_env.reset(options={"episode": {**spec, "qpos_start": [0.1] * 7, "qpos_goal": [0.1] * 7}})


def test_state_mode_observation():
    env = gym.make("ArticulatedGoal-v0", split="test_unseen", categories=["Oven"], obs_mode="state")
    obs, info = env.reset(seed=0)
    spec = env.unwrapped.episode_spec
    j = spec["target_joint"]
    assert obs.shape == (14,) and obs.dtype == np.float32
    assert obs[0] == pytest.approx(spec["qpos_start"][j], abs=1e-5)
    assert obs[1] == pytest.approx(spec["qpos_goal"][j], abs=1e-5)
    assert np.linalg.norm(obs[5:8]) == pytest.approx(1.0, abs=1e-4)
    env.close()


# A refused reset used to leave the env on an object loaded before the spec was checked (a segfault on the
# next step), so this runs in its own process: a crash shows as a signal, not as a dead test session.
REFUSED_RESET_SCRIPT = r"""
import gymnasium as gym, numpy as np, envs
env = gym.make("ArticulatedGoal-v0", split="test_unseen", categories=["Door"], camera_resolution=(160, 120))
env.reset(seed=0)
spec = env.unwrapped.episode_spec
for bad in ({"target_joint": 5}, {"qpos_start": spec["qpos_start"] * 2, "qpos_goal": spec["qpos_goal"] * 2}):
    try:
        env.reset(seed=0, options={"episode": {**spec, **bad}})
    except ValueError as exc:
        print("refused:", exc)
    else:
        raise SystemExit("a bad spec was accepted")
assert env.unwrapped.episode_spec == spec  # the episode that was running still is
_, _, _, _, info = env.step(np.array([0.0, 0.0, 0.5, 0.0, 0.1, 0.0], dtype=np.float32))
assert info["step"] == 1, info
env.reset(seed=1)
env.step(np.zeros(6, dtype=np.float32))
env.close()
try:
    env.step(np.zeros(6, dtype=np.float32))
except RuntimeError as exc:
    assert "closed" in str(exc), exc
    print("after close:", exc)
print("OK")
"""


def test_refused_reset_leaves_the_env_usable_in_a_subprocess():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run(
        [sys.executable, "-c", REFUSED_RESET_SCRIPT], cwd=root, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr[-3000:]}"
    assert "not a movable joint" in proc.stdout and "joint values" in proc.stdout
    assert "after close: this env is closed" in proc.stdout and proc.stdout.rstrip().endswith("OK")


def test_close_lets_go_of_every_sapien_object_and_the_render_engine_stays_for_the_next_env():
    """What a closed env leaves behind. Its scene, cameras, gripper and object must be free (no
    reference of the project keeps them); SAPIEN's render engine must stay (envs/scene.py): without it every new env
    compiles the camera shaders again and SAPIEN/Mesa keep memory of each (docs/robustness.md)."""
    import gc
    import weakref

    from articulated_goal.envs.scene import held_render_engine, release_render_engine

    release_render_engine()  # as in a fresh process (another test's env may have taken it)
    env = gym.make("ArticulatedGoal-v0", split="test_unseen", categories=["Door"], camera_resolution=(160, 120))
    env.reset(seed=0)
    env.step(np.array([0.0, 0.0, 0.5, 0.0, 0.1, 0.0], dtype=np.float32))
    base = env.unwrapped
    engine = held_render_engine()
    assert engine is not None
    refs = [
        weakref.ref(o)
        for o in (
            base.world.scene,
            base.world.floor,
            *base.cameras.cameras,
            base.gripper.tip_entity,
            *base.gripper.drives,
            base.object.articulation,
            *base.object.links,
        )
    ]
    env.close()
    del env, base
    gc.collect()
    assert [type(r()).__name__ for r in refs if r() is not None] == []
    assert held_render_engine() is engine
    again = gym.make("ArticulatedGoal-v0", split="test_unseen", categories=["Door"], camera_resolution=(160, 120))
    again.reset(seed=0)
    assert held_render_engine() is engine  # the next env renders with the same engine
    again.close()


def _door_spec(env, **change):
    env.reset(seed=3)
    return {**env.unwrapped.episode_spec, **change}


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda s: {"qpos_start": [93.4] * len(s["qpos_start"])}, "outside joint 0's limits"),
        (lambda s: {"qpos_goal": list(s["qpos_start"])}, "at its goal"),
        (lambda s: {"target_joint": 0.7}, "target_joint must be an integer"),
        (
            lambda s: {"instance": "999"},
            "instance '999' is not a Door instance of split test_unseen; valid instances: 0",
        ),
        (lambda s: {"instance": -1}, "instance '-1' is not a Door instance"),
        (lambda s: {"instance": "abc"}, "instance 'abc' is not a Door instance"),
        (lambda s: {"category": "Laptop"}, "category 'Laptop' is not in this env.*valid categories: Door"),
    ],
)
def test_episode_spec_is_checked_against_the_object_and_the_split(door_env, change, message):
    spec = _door_spec(door_env)
    before = door_env.unwrapped.episode_spec
    with pytest.raises(ValueError, match=message):
        door_env.reset(options={"episode": {**spec, **change(spec)}})
    assert door_env.unwrapped.episode_spec == before  # refused before anything changed


@pytest.mark.parametrize(
    "bad, message",
    [
        (None, "must be a dict, a JSON string or an EpisodeSpec, got NoneType"),
        (42, "must be a dict.*got int"),
        ('{"category": "Door", ', "not valid JSON"),
        ([1, 2], "must be a dict"),
    ],
)
def test_malformed_episode_specs_give_clear_errors(door_env, bad, message):
    door_env.reset(seed=3)
    with pytest.raises(ValueError, match=message):
        door_env.reset(options={"episode": bad})


def test_render_before_the_first_reset_says_to_reset():
    env = gym.make(
        "ArticulatedGoal-v0",
        split="test_unseen",
        categories=["Door"],
        camera_resolution=(64, 48),
        render_mode="rgb_array",
    )
    with pytest.raises(RuntimeError, match=r"no episode yet; call reset\(\) first"):
        env.unwrapped.render()  # SAPIEN's own error was "IndexError: _Map_base::at"
    env.close()


FORKED_CHILD_SCRIPT = r"""
import os
import gymnasium as gym, envs
kwargs = dict(split="test_unseen", categories=["Door"], camera_resolution=(64, 48))
env = gym.make("ArticulatedGoal-v0", **kwargs)
pid = os.fork()
if pid == 0:
    refused = 0
    for use in (lambda: env.reset(seed=0), lambda: gym.make("ArticulatedGoal-v0", **kwargs)):
        try:
            use()
        except RuntimeError as exc:
            print("child:", exc, flush=True)
            refused += 1
    os._exit(0 if refused == 2 else 1)
_, status = os.waitpid(pid, 0)
assert os.waitstatus_to_exitcode(status) == 0, "the child rendered"
"""


def test_an_env_in_a_forked_child_refuses_to_render_naming_the_spawn_context(run_script):
    """The child would hang in its first picture (SAPIEN's render engine does not survive a fork)."""
    out = run_script(FORKED_CHILD_SCRIPT, timeout=180)
    assert out.count("is a fork of process") == 2 and 'multiprocessing.get_context("spawn")' in out


ASYNC_VECTOR_SCRIPT = r"""
import sys
import gymnasium as gym, numpy as np, envs
vec = gym.make_vec("ArticulatedGoal-v0", num_envs=2, vectorization_mode="async", split="test_unseen",
                   categories=["Door"], camera_resolution=(64, 48))  # the default context: fork on Linux
obs, _ = vec.reset(seed=[3, 4])
actions = np.concatenate([obs["pointcloud"][:, 0], np.full((2, 3), 0.05, np.float32)], axis=1)
stepped, reward, _, _, info = vec.step(actions)
vec.close()
np.savez(sys.argv[1], reset=obs["pointcloud"], goal=obs["goal_pointcloud"], stepped=stepped["pointcloud"],
         reward=reward, distance=info["normalized_distance"])
"""


def test_make_vec_async_with_the_default_context_matches_the_sync_vector_env(run_script, tmp_path):
    """Gymnasium's async mode builds one env in the parent (for its spaces), closes it, then forks the workers: the
    engine that env left held is let go before the fork, so each worker makes its own (envs/scene.py)."""
    run_script(ASYNC_VECTOR_SCRIPT, str(tmp_path / "async.npz"), timeout=300)
    got = np.load(tmp_path / "async.npz")
    vec = gym.make_vec(
        "ArticulatedGoal-v0",
        num_envs=2,
        vectorization_mode="sync",
        split="test_unseen",
        categories=["Door"],
        camera_resolution=(64, 48),
    )
    obs, _ = vec.reset(seed=[3, 4])
    actions = np.concatenate([obs["pointcloud"][:, 0], np.full((2, 3), 0.05, np.float32)], axis=1)
    stepped, reward, _, _, info = vec.step(actions)
    vec.close()
    assert not np.array_equal(got["reset"][0], got["reset"][1])  # two episodes, not one twice
    np.testing.assert_array_equal(got["reset"], obs["pointcloud"])
    np.testing.assert_array_equal(got["goal"], obs["goal_pointcloud"])
    np.testing.assert_array_equal(got["stepped"], stepped["pointcloud"])
    np.testing.assert_array_equal(got["reward"], reward)
    np.testing.assert_array_equal(got["distance"], info["normalized_distance"])


def test_a_huge_finite_displacement_is_clipped_like_any_long_one(door_env):
    u = door_env.unwrapped
    moved = []
    for length in (1.0, 1e200):  # both beyond the 0.3 m limit; 1e200 overflowed the norm to a drag of nothing
        obs, _ = door_env.reset(seed=4)
        action = OraclePolicy(door_env).act(obs).astype(np.float64)
        action[3:] *= length / np.linalg.norm(action[3:])
        door_env.step(action)
        moved.append(u.world.qpos().copy())
    np.testing.assert_array_equal(moved[0], moved[1])
    obs, _ = door_env.reset(seed=4)
    assert not np.array_equal(moved[0], u.world.qpos())  # the drag moved the door


def test_v0_is_not_called_out_of_date_by_v1s_registration(run_script):
    """ArticulatedGoal-v1 is registered with Gymnasium on import (so its id works without importing mani_skill);
    Gymnasium's version check would then warn that v0 is out of date on every make."""
    out = run_script(
        """
import warnings
import gymnasium as gym, articulated_goal
with warnings.catch_warnings(record=True) as caught:
    gym.make("ArticulatedGoal-v0", split="test_unseen", categories=["Door"], camera_resolution=(80, 60)).close()
print("ArticulatedGoal-v1" in gym.registry, [str(w.message) for w in caught])
""",
        timeout=120,
    )
    assert out.strip().splitlines()[-1] == "True []", out


def test_the_joints_read_without_visuals_are_the_loaded_objects(door_env):
    """The scratch scene that samples episodes reads joints with no meshes loaded: the same limits and movable
    joints as the object the episode loads with them."""
    from articulated_goal.envs.scene import read_joints

    door_env.reset(seed=3)
    obj = door_env.unwrapped.world.object
    limits, movable, names = read_joints(obj.instance)
    np.testing.assert_array_equal(limits, obj.limits)
    assert movable == list(obj.movable_joints)
    assert names == [j.name for j in obj.articulation.get_active_joints()]
