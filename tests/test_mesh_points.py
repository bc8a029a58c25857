"""``point_source="mesh"``: clouds sampled from the visual meshes match the rendered ones, see only what the cameras
see, and are deterministic (docs/design.md §3.14)."""

from __future__ import annotations

import json

import articulated_goal.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec
from articulated_goal.envs.episodes import EpisodeSpec
from articulated_goal.envs.mesh_points import MeshPointSource
from scipy.spatial import cKDTree

# Tolerances of the match with the rendered 640x480 cloud of the same state (module docstring of
# envs/mesh_points.py): mean distances each way, and the shares of points with a point of the other within 1 cm.
MEAN_DISTANCE = 0.006  # m
SHARE_WITHIN_1CM = 0.95
DOOR_OPEN = 1.2  # rad


def _box_with_a_door(spec: ArticulationSpec) -> None:
    """A cabinet open toward camera 0 (-y), a door hinged at its left edge, and a block inside that only an open
    door shows."""
    spec.add_hollow_box("base", (0.5, 0.4, 0.5), (0, 0, 0.25), 0.02, open_side="-y")
    spec.add_link("door", "base", "revolute", (-0.25, -0.21, 0.25), axis=(0, 0, -1), limits=(0.0, 1.6), semantic="door")
    spec.add_box("door", (0.5, 0.02, 0.5), (0, -0.21, 0.25))
    spec.add_link("block", "base", "fixed", (0, 0, 0.02))
    spec.add_box("block", (0.2, 0.2, 0.2), (0, 0, 0.12))


@pytest.fixture(scope="module")
def box_env(tmp_path_factory):
    root = tmp_path_factory.mktemp("mesh_points")
    spec = ArticulationSpec("Safe")
    _box_with_a_door(spec)
    spec.write(root / "Safe" / "box", {"source": "procedural", "instance": "box"})
    env = gym.make(
        "ArticulatedGoal-v0", split="test_unseen", asset_root=str(root), privileged=True, point_source="mesh"
    )
    yield env
    env.close()


def _at(env, door: float) -> None:
    """Start the door at ``door`` rad (the goal half-open), no yaw."""
    env.reset(seed=0, options={"episode": EpisodeSpec("Safe", "box", 0.0, 0, (door,), (0.8,))})


def _block(env) -> int:
    u = env.unwrapped
    return [link.entity.name for link in u.object.links].index("block")


@pytest.mark.parametrize("door", [0.0, DOOR_OPEN])
def test_mesh_cloud_matches_the_rendered_one(box_env, door):
    _at(box_env, door)
    u = box_env.unwrapped
    mesh, rendered = u.capture(), u.cameras.capture(u.object.link_index_of_entity)
    to_mesh, nearest = cKDTree(mesh.points).query(rendered.points)
    to_rendered, _ = cKDTree(rendered.points).query(mesh.points)
    assert to_mesh.mean() < MEAN_DISTANCE and to_rendered.mean() < MEAN_DISTANCE
    assert np.mean(to_mesh < 0.01) > SHARE_WITHIN_1CM and np.mean(to_rendered < 0.01) > SHARE_WITHIN_1CM
    assert np.mean(mesh.link_index[nearest] == rendered.link_index) > 0.99  # the same links, point by point
    assert mesh.points.dtype == np.float32 and mesh.link_index.dtype == np.int32
    assert mesh.points[:, 2].min() > 0.005  # the rendered cloud's ground crop


def test_a_part_hidden_behind_another_yields_no_points(box_env):
    _at(box_env, 0.0)  # the closed door hides the block
    u = box_env.unwrapped
    block = _block(box_env)
    assert not np.any(u.capture().link_index == block)
    assert not np.any(u.cameras.capture(u.object.link_index_of_entity).link_index == block)
    _at(box_env, DOOR_OPEN)  # the open door shows it, to both sources
    assert np.sum(u.capture().link_index == block) > 100
    assert np.sum(u.cameras.capture(u.object.link_index_of_entity).link_index == block) > 100


def test_observations_have_the_rendered_layout(box_env):
    _at(box_env, DOOR_OPEN)
    obs = box_env.unwrapped.observe()
    assert obs["pointcloud"].shape == obs["goal_pointcloud"].shape == (5000, 3)
    assert obs["pointcloud"].dtype == np.float32
    door = box_env.unwrapped.target_link
    assert set(np.unique(obs["segmentation"])) == {-1, door}  # the door and the static base (block included)


def test_same_seed_same_points(box_env, tmp_path):
    _at(box_env, DOOR_OPEN)
    u = box_env.unwrapped
    first = u.capture()
    fresh = MeshPointSource((640, 480)).capture(u.object)  # samples drawn again, by another source
    assert np.array_equal(first.points, fresh.points) and np.array_equal(first.link_index, fresh.link_index)
    obs_a, _ = box_env.reset(seed=4)
    obs_b, _ = box_env.reset(seed=4)
    assert np.array_equal(obs_a["pointcloud"], obs_b["pointcloud"])
    assert np.array_equal(obs_a["goal_pointcloud"], obs_b["goal_pointcloud"])


def test_unknown_point_source_is_refused():
    with pytest.raises(ValueError, match="point_source 'lidar'.*render, mesh"):
        gym.make("ArticulatedGoal-v0", split="test_unseen", categories=["Door"], point_source="lidar")


def test_a_benchmark_folder_pins_its_point_source(tmp_path):
    from articulated_goal.eval.benchmark.run_benchmark import run_benchmark

    out = tmp_path / "oracle"
    kwargs = dict(
        split="test_unseen", categories=["Door"], episodes_per_category=1, camera_resolution=(160, 120), out=out
    )
    rows = run_benchmark("oracle", point_source="mesh", **kwargs)
    assert rows[0]["success_rate"] == 1.0
    assert json.loads((out / "config.json").read_text())["env_kwargs"]["point_source"] == "mesh"
    with pytest.raises(SystemExit, match="different configuration"):
        run_benchmark("oracle", **kwargs)  # the rendered source into the mesh run's folder
    with pytest.raises(ValueError, match="point_source 'lidar'"):
        run_benchmark("oracle", point_source="lidar", **{**kwargs, "out": tmp_path / "other"})
