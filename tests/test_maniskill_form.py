"""``ArticulatedGoal-v1`` (the ManiSkill3 form) runs v0's episodes bit for bit: same clouds, rewards, success and
normalized distances under the oracle; ManiSkill's ``RecordEpisode`` records it (docs/design.md §3.10)."""

import json

import gymnasium as gym
import numpy as np
import pytest

mani_skill = pytest.importorskip("mani_skill", reason="mani_skill is not installed: ArticulatedGoal-v1 needs it")

from articulated_goal.envs.maniskill_env import make_cpu_vector_env, v0_observation  # noqa: E402  (registers ArticulatedGoal-v1)
from articulated_goal.policies.oracle import OraclePolicy  # noqa: E402  (after the importorskip above)

SMALL = dict(privileged=True, camera_resolution=(160, 120), num_points=1000)


@pytest.fixture(scope="module")
def forms():
    """(v0, v1) env pairs per split, made once."""
    made: dict[str, tuple[gym.Env, gym.Env]] = {}

    def get(split: str) -> tuple[gym.Env, gym.Env]:
        if split not in made:
            made[split] = (
                gym.make("ArticulatedGoal-v0", split=split, **SMALL),
                gym.make("ArticulatedGoal-v1", split=split, **SMALL),
            )
        return made[split]

    yield get
    for pair in made.values():
        for env in pair:
            env.close()


def _specs(env: gym.Env, count: int) -> list:
    """``count`` benchmark episodes, taken round-robin over the env's categories."""
    u = env.unwrapped
    per = -(-count // len(u.categories))
    by_category = [u.benchmark_episodes(c, per) for c in u.categories]
    return [by_category[i % len(u.categories)][i // len(u.categories)] for i in range(count)]


def _oracle_episode(env: gym.Env, spec, seed: int, view) -> list[tuple]:
    """(cloud, reward, success, normalized distances, step) after the reset and after each of the oracle's steps."""
    obs, info = env.reset(seed=seed, options={"episode": spec})
    policy = OraclePolicy(env)
    policy.reset(view(obs), info)
    trace, done = (
        [(view(obs)["pointcloud"], 0.0, info["success"], info["normalized_distance"], 0.0, 0, float(info["progress"]))],
        False,
    )
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy.act(view(obs)))
        done = bool(terminated) or bool(truncated)
        trace.append(
            (
                view(obs)["pointcloud"],
                float(reward),
                bool(info["success"]),
                float(info["normalized_distance"]),
                float(info["normalized_distance_paper"]),
                int(info["step"]),
                float(info["progress"]),
            )
        )
    return trace


def _assert_same_episodes(v0: gym.Env, v1: gym.Env, specs: list) -> None:
    for k, spec in enumerate(specs):
        a = _oracle_episode(v0, spec, k, lambda o: o)
        b = _oracle_episode(v1, spec, k, v0_observation)
        assert len(a) == len(b), (spec, len(a), len(b))
        for t, (x, y) in enumerate(zip(a, b)):
            np.testing.assert_array_equal(x[0], y[0], err_msg=f"episode {k} step {t}: clouds differ")
            assert np.float32(x[1]) == y[1] and x[2:] == y[2:], (k, t, x[1:], y[1:])


def test_v1_gives_v0_episodes_on_3_specs(forms):
    v0, v1 = forms("test_unseen")
    _assert_same_episodes(v0, v1, _specs(v0, 3))


@pytest.mark.slow
def test_v1_gives_v0_episodes_on_50_specs(forms):
    for split, count in (("test_seen", 25), ("test_unseen", 25)):
        v0, v1 = forms(split)
        _assert_same_episodes(v0, v1, _specs(v0, count))


def test_seeded_reset_draws_v0_episode(forms):
    v0, v1 = forms("test_unseen")
    obs0, _ = v0.reset(seed=11)
    obs1, info1 = v1.reset(seed=11)
    assert v1.unwrapped.episode_spec == v0.unwrapped.episode_spec
    np.testing.assert_array_equal(v0_observation(obs1)["goal_pointcloud"], obs0["goal_pointcloud"])
    xyzw = obs1["pointcloud"]["xyzw"]
    assert tuple(xyzw.shape) == (1, SMALL["num_points"], 4) and bool((xyzw[..., 3] == 1).all())
    assert tuple(obs1["pointcloud"]["rgb"].shape) == (1, SMALL["num_points"], 3)
    assert tuple(obs1["pointcloud"]["segmentation"].shape) == (1, SMALL["num_points"], 1)
    assert not bool(info1["success"][0]) and not bool(info1["fail"][0])


def test_unseeded_resets_draw_different_episodes(forms):
    _, v1 = forms("test_unseen")
    specs = set()
    for _ in range(3):
        v1.reset()
        specs.add(json.dumps(v1.unwrapped.episode_spec))
    assert len(specs) == 3


def test_state_mode_is_v0_state_vector(forms):
    v0, _ = forms("test_unseen")
    v1 = gym.make("ArticulatedGoal-v1", split="test_unseen", categories=["Door"], obs_mode="state", **SMALL)
    spec = v0.unwrapped.benchmark_episodes("Door", 1)[0]
    v0.reset(seed=2, options={"episode": spec})
    obs, _ = v1.reset(seed=2, options={"episode": spec})
    v1.close()
    np.testing.assert_array_equal(obs.numpy()[0], v0.unwrapped.state_vector())


def test_record_episode_writes_trajectory_and_video(tmp_path):
    from mani_skill.utils.wrappers.record import RecordEpisode

    h5py = pytest.importorskip("h5py")
    env = RecordEpisode(
        gym.make("ArticulatedGoal-v1", split="test_unseen", categories=["Door"], render_mode="rgb_array", **SMALL),
        str(tmp_path),
        trajectory_name="traj",
        save_video=True,
        video_fps=2,
    )
    obs, info = env.reset(seed=3)
    policy = OraclePolicy(env)
    actions, done = [], False
    while not done:
        actions.append(policy.act(v0_observation(obs)))
        obs, _, terminated, truncated, info = env.step(actions[-1])
        done = bool(terminated) or bool(truncated)
    env.close()
    with h5py.File(tmp_path / "traj.h5", "r") as f:
        np.testing.assert_array_equal(f["traj_0/actions"][:], np.stack(actions))
        assert f["traj_0/obs/pointcloud/xyzw"].shape == (len(actions) + 1, SMALL["num_points"], 4)
        assert f["traj_0/env_states/object/qpos"].shape == (len(actions) + 1, 64)
        assert bool(f["traj_0/success"][-1]) == bool(info["success"][0])
    episodes = json.loads((tmp_path / "traj.json").read_text())["episodes"]
    assert [e["episode_seed"] for e in episodes] == [3] and episodes[0]["elapsed_steps"] == len(actions)
    assert (tmp_path / "0.mp4").stat().st_size > 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            dict(num_envs=2),
            "num_envs=1.*make_cpu_vector_env \\(the docstring of articulated_goal.envs.maniskill_env\\)",
        ),
        (dict(sim_backend="gpu"), "CPU"),
        (dict(robot_uids="panda"), "no robot"),
        (dict(render_mode="human"), "render_mode"),
        (dict(obs_mode="rgb"), "serves obs_mode 'pointcloud', 'state', not 'rgb' \\(the docstring of"),
        (dict(obs_mode="sensor_data"), "serves obs_mode 'pointcloud', 'state', not 'sensor_data'"),
        (dict(reward_mode="normalized_dense"), "serves reward_mode 'dense', 'sparse', 'none', not 'normalized_dense'"),
    ],
)
def test_refuses_what_it_cannot_run(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("ArticulatedGoal-v1", split="test_unseen", **kwargs)


def test_made_by_its_id_from_the_package_alone(run_script):
    """``gym.make("articulated_goal:ArticulatedGoal-v1")`` in a process that imported nothing of the suite."""
    out = run_script(
        """
import gymnasium as gym
env = gym.make("articulated_goal:ArticulatedGoal-v1", split="test_unseen", categories=["Door"], num_points=100,
               camera_resolution=(80, 60))
obs, _ = env.reset(seed=0)
print(type(env.unwrapped).__name__, type(env).__name__, env._max_episode_steps, sorted(obs))
""",
        timeout=300,
    )
    assert "ArticulatedGoalManiSkillEnv TimeLimitWrapper 16 ['goal_pointcloud', 'pointcloud']" in out, out


def test_without_mani_skill_the_error_names_the_extra(run_script):
    out = run_script(
        """
import sys
sys.modules["mani_skill"] = None  # as if it were not installed
import gymnasium as gym
try:
    gym.make("articulated_goal:ArticulatedGoal-v1")
except ImportError as exc:
    print(exc)
""",
        timeout=120,
    )
    assert "ArticulatedGoal-v1 (the ManiSkill3 form) needs mani_skill: pip install 'articulated-goal[maniskill]'" in out


@pytest.mark.parametrize("kwargs", [dict(), dict(privileged=True), dict(obs_mode="state")])
def test_gymnasiums_env_checker_passes(kwargs):
    """Gymnasium's checker on v1 behind ManiSkill's ``CPUGymWrapper`` (numpy, unbatched): its determinism checks
    compare observations with ``==``, which batched torch tensors do not answer with one bool. The spec
    recreation of the close check is skipped: ManiSkill's time-limit wrapper records no constructor arguments."""
    from gymnasium.utils.env_checker import check_env
    from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

    env = gym.make(
        "ArticulatedGoal-v1",
        split="test_unseen",
        categories=["Door"],
        camera_resolution=(80, 60),
        num_points=100,
        **kwargs,
    )
    check_env(CPUGymWrapper(env.unwrapped), skip_render_check=True, skip_close_check=True)
    env.close()


def test_refused_episode_spec_keeps_the_running_episode(forms):
    _, v1 = forms("test_unseen")
    v1.reset(seed=4)
    spec = v1.unwrapped.episode_spec
    with pytest.raises(ValueError, match="not in this env"):
        v1.reset(seed=5, options={"episode": {**spec, "category": "Laptop"}})
    assert v1.unwrapped.episode_spec == spec


def test_scene_config_is_sapien_default(run_script):
    """ManiSkill's scene config is global PhysX state: v1 sets SAPIEN's defaults, so v0 envs made after a v1 env
    (in the same process) still simulate as v0 does alone. Read in a fresh process, before anything changes them."""
    code = """
import sapien.physx as px
scene, body, shape, mat = px.get_scene_config(), px.get_body_config(), px.get_shape_config(), px.get_default_material()
import numpy as np
import envs.maniskill_env as m
now = {k: getattr(scene, k, None) for k in m.SAPIEN_SCENE_CONFIG}
solver = ("solver_position_iterations", "solver_velocity_iterations", "sleep_threshold")
now.update({k: getattr(body, k) for k in solver})
now.update({k: getattr(shape, k) for k in ("contact_offset", "rest_offset")})
for k, v in m.SAPIEN_SCENE_CONFIG.items():
    assert np.isclose(now[k], v, rtol=1e-6), (k, now[k], v)
for k, v in m.SAPIEN_DEFAULT_MATERIAL.items():
    assert np.isclose(getattr(mat, k), v, rtol=1e-6), (k, getattr(mat, k), v)
print("ok")
"""
    assert "ok" in run_script(code, timeout=300)


@pytest.mark.slow
def test_cpu_vector_env_runs_v0_episodes(forms):
    v0, _ = forms("test_unseen")
    kwargs = dict(split="test_unseen", **SMALL)
    venv = make_cpu_vector_env(2, **kwargs)
    try:
        obs, _ = venv.reset(seed=[21, 22])
    finally:
        venv.close()
    for i, seed in enumerate((21, 22)):
        expected, _ = v0.reset(seed=seed)
        np.testing.assert_array_equal(obs["pointcloud"]["xyzw"][i, :, :3], expected["pointcloud"])
        np.testing.assert_array_equal(obs["extra"]["qpos"][i], expected["qpos"])


def test_bench_script_measures_v1_against_v0(tmp_path, capsys):
    from articulated_goal.eval.speed.bench_maniskill import main

    main(["--episodes", "2", "--rounds", "1", "--split", "test_unseen", "--out", str(tmp_path)])
    table = (tmp_path / "summary.md").read_text()
    assert "| v0 | 1 | 2 |" in table and "| v1 | 1 | 2 |" in table and "| 2/2 |" in table
    assert "CPU backend" in capsys.readouterr().out
