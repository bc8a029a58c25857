"""The mesh source's faster pieces give the episodes and observations of their plain forms, bit for bit.

The references below are the straightforward forms the fast ones replaced (``rng.choice`` of the triangles and a
gather per sample; every projection, test and weight as one expression; a fresh URDF parse per load; the unique rows
of the voxel keys and a balanced k-d tree of every point for the observability measure); they live here only to
pin the results: seeded resets and a step with them patched in must give identical observations, and the measure
the same counts.
"""

from __future__ import annotations

import zlib

import articulated_goal.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from articulated_goal.envs import mesh_points, observability
from articulated_goal.envs.cameras import NEAR, FusedCloud, above_ground
from articulated_goal.envs.mesh_points import (
    DENSITY_WEIGHT,
    DEPTH_TOLERANCE,
    MAX_SAMPLES,
    MAX_SLOPE,
    SAMPLE_DENSITY,
    MeshPointSource,
    MeshSamples,
    fill_holes,
    link_triangles,
)
from articulated_goal.policies.oracle import OraclePolicy
from scipy.spatial import cKDTree


def reference_sample_surface(obj, density: float = SAMPLE_DENSITY, max_samples: int = MAX_SAMPLES) -> MeshSamples:
    triangles = [link_triangles(link) for link in obj.links]
    owner = np.concatenate([np.full(len(t), i, dtype=np.int32) for i, t in enumerate(triangles)])
    tri = np.concatenate(triangles)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(cross, axis=1) / 2
    count = int(np.clip(round(area.sum() * density), 1, max_samples))
    rng = np.random.default_rng(zlib.crc32(f"{obj.instance.category}/{obj.instance.instance}".encode()))
    picked = np.sort(rng.choice(len(tri), size=count, p=area / area.sum()))
    a, b = rng.random((2, count, 1))
    root = np.sqrt(a)
    t = tri[picked]
    points = (1 - root) * t[:, 0] + root * (1 - b) * t[:, 1] + root * b * t[:, 2]
    normals = cross[picked] / np.maximum(2 * area[picked], 1e-30)[:, None]
    link = owner[picked]
    bounds = np.searchsorted(link, np.arange(len(obj.links) + 1))
    return MeshSamples(
        np.ascontiguousarray(points.T, np.float32),
        np.ascontiguousarray(normals.T, np.float32),
        link,
        rng.random(count).astype(np.float32),
        tuple(slice(int(bounds[i]), int(bounds[i + 1])) for i in range(len(obj.links))),
    )


def reference_linear(matrix, points, offset=None):
    out = np.empty_like(points)
    for k in range(3):
        row = matrix[k, 0] * points[0] + matrix[k, 1] * points[1] + matrix[k, 2] * points[2]
        out[k] = row if offset is None else row + offset[k]
    return out


def reference_project(self, points, normals, eye, axes):
    cam = reference_linear(axes, points, -(axes @ eye))
    z = cam[0]
    inverse = 1 / np.maximum(z, NEAR)
    col = np.floor(cam[1] * inverse * self.focal + self.width / 2).astype(np.intp)
    row = np.floor(cam[2] * inverse * self.focal + self.height / 2).astype(np.intp)
    valid = (z > NEAR) & (col >= 0) & (col < self.width) & (row >= 0) & (row < self.height)
    pixel = np.where(valid, row * self.width + col, self.width * self.height)
    r = np.sqrt(np.einsum("ij,ij->j", cam, cam))
    cos = np.abs(np.einsum("ij,ij->j", normals, points - eye[:, None])) / np.maximum(r, NEAR)
    slope = np.minimum(np.sqrt(np.maximum(1 - cos * cos, 0)) / np.maximum(cos, 1e-6), MAX_SLOPE)
    test = z - (DEPTH_TOLERANCE + z / self.focal * slope)
    return pixel, z, test, np.where(valid, cos * r * inverse**3, 0).astype(np.float32)


def reference_capture(self, obj) -> FusedCloud:
    """Every static and moving sample projected, tested and weighed in each capture."""
    s = self.samples(obj)
    static = [i for i, part in enumerate(obj.part_of_link) if part < 0]
    moving = [i for i, part in enumerate(obj.part_of_link) if part >= 0]
    clouds = [self.world_samples(obj, links) for links in (static, moving)]
    zbuffers, tests = [], []
    for eye, axes in self.views:
        projected = [reference_project(self, points, normals, eye, axes) for points, normals in clouds]
        zbuffer = np.full(self.width * self.height + 1, np.inf, dtype=np.float32)
        for pixel, z, _, _ in projected:
            np.minimum.at(zbuffer, pixel, z)
        zbuffer[:-1] = fill_holes(zbuffer[:-1].reshape(self.height, self.width)).reshape(-1)
        zbuffers.append(zbuffer)
        tests.append(projected)
    parts = []
    for k, (links, (points, _)) in enumerate(zip((static, moving), clouds)):
        weight = np.zeros(points.shape[1], dtype=np.float32)
        for zbuffer, projected in zip(zbuffers, tests):
            pixel, _, test, w = projected[k]
            weight += np.where(test <= zbuffer[pixel], np.where(above_ground(points.T), w, 0), 0)
        index = np.concatenate(
            [np.arange(s.slices[i].start, s.slices[i].stop) for i in links] or [np.zeros(0, np.intp)]
        )
        keep = np.flatnonzero((s.draw[index] * DENSITY_WEIGHT < weight) & above_ground(points.T))
        parts.append((points[:, keep], s.link[index][keep].astype(np.int32)))
    return FusedCloud(
        np.concatenate([p for p, _ in parts], axis=1).T.copy(), np.concatenate([labels for _, labels in parts])
    )


def _episode(env, seed: int) -> list[dict]:
    """The observations of a seeded reset and of the oracle's first two steps."""
    obs, _ = env.reset(seed=seed)
    policy = OraclePolicy(env)
    out = [obs]
    for _ in range(2):
        obs, _, terminated, truncated, _ = env.step(policy.act(obs))
        out.append(obs)
        if terminated or truncated:
            break
    return out


@pytest.mark.parametrize(
    "split,categories", [("test_seen", ["Refrigerator", "StorageFurniture"]), ("test_unseen", ["Door", "Safe"])]
)
def test_fast_mesh_source_gives_the_plain_forms_observations(split, categories, monkeypatch):
    env = gym.make(
        "ArticulatedGoal-v0",
        split=split,
        categories=categories,
        privileged=True,
        point_source="mesh",
        camera_resolution=(160, 120),
    )
    u = env.unwrapped
    try:
        fast = [_episode(env, seed) for seed in (3, 11, 42)]
        monkeypatch.setattr(mesh_points, "sample_surface", reference_sample_surface)
        monkeypatch.setattr(MeshPointSource, "capture", reference_capture)
        u.mesh_points = MeshPointSource((160, 120))  # samples drawn again, by the reference
        u.world._builders.clear()
        monkeypatch.setattr(type(u.world), "_builder", _parse_every_time(type(u.world)._builder))
        plain = [_episode(env, seed) for seed in (3, 11, 42)]
    finally:
        env.close()
    assert [len(e) for e in fast] == [len(e) for e in plain]
    for fast_episode, plain_episode in zip(fast, plain):
        for a, b in zip(fast_episode, plain_episode):
            assert a.keys() == b.keys()
            for key in a:
                assert np.array_equal(a[key], b[key]), key


def _parse_every_time(builder):
    def parse(self, instance, visuals):
        self._builders.clear()
        return builder(self, instance, visuals)

    return parse


def test_a_scene_parses_each_urdf_once(monkeypatch):
    from articulated_goal.envs.assets.loader import list_instances
    from articulated_goal.envs.scene import ArticulatedScene
    from sapien.wrapper.urdf_loader import URDFLoader

    parses = []
    parse = URDFLoader.load_file_as_articulation_builder
    monkeypatch.setattr(
        URDFLoader,
        "load_file_as_articulation_builder",
        lambda self, urdf, *a, **k: parses.append(urdf) or parse(self, urdf, *a, **k),
    )
    first, second = list_instances(None, "test_unseen", ["Door", "Safe"])[:2]
    world = ArticulatedScene(lights=False)
    objects = [world.load(instance, 0.3) for instance in (first, second, first)]
    assert parses == [str(first.urdf), str(second.urdf)]
    assert [o.limits.tolist() for o in objects[::2]] == [objects[0].limits.tolist()] * 2
    world.unload()


def reference_thin(points, voxel=observability.VOXEL):
    keys = np.floor(np.asarray(points, dtype=np.float64) / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.asarray(points)[np.sort(first)]


def reference_goal_difference(goal_points, start_points) -> tuple[int, int]:
    goal, start = reference_thin(goal_points), reference_thin(start_points)
    if not len(goal) or not len(start):
        return len(goal), len(start)
    d_goal, _ = cKDTree(start).query(goal, distance_upper_bound=observability.TOLERANCE)
    d_start, _ = cKDTree(goal).query(start, distance_upper_bound=observability.TOLERANCE)
    return int(np.isinf(d_goal).sum()), int(np.isinf(d_start).sum())


def test_observability_measure_counts_as_its_plain_form():
    rng = np.random.default_rng(0)
    for trial in range(60):  # points on and beside voxel faces, repeated points, moved and unmoved halves
        n = int(rng.integers(1, 2000))
        dtype = (np.float32, np.float64)[trial % 2]
        goal = (rng.integers(-50, 50, (n, 3)) * 0.0025 + rng.choice([0, 1e-9, 0.001], (n, 3))).astype(dtype)
        start = goal[rng.permutation(n)[: max(1, n // 2)]]
        start = start + (trial % 3 > 0) * rng.normal(0, 0.006, start.shape).astype(dtype)
        assert np.array_equal(observability.thin(goal), reference_thin(goal))
        difference = observability.goal_difference(goal, start)
        assert (difference.goal_voxels, difference.start_voxels) == reference_goal_difference(goal, start)
    empty = np.zeros((0, 3))
    assert observability.goal_difference(empty, goal).start_voxels == len(reference_thin(goal))
    env = gym.make(
        "ArticulatedGoal-v0",
        split="test_seen",
        categories=["Refrigerator", "Microwave"],
        point_source="mesh",
        camera_resolution=(160, 120),
    )
    try:
        for seed in range(3):
            env.reset(seed=seed)
            ep = env.unwrapped.episode
            difference = env.unwrapped.goal_difference()
            assert (difference.goal_voxels, difference.start_voxels) == reference_goal_difference(
                ep.goal_render, ep.start_render
            )
    finally:
        env.close()
