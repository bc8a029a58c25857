"""The depth cameras' own shader pack gives the clouds of SAPIEN's default pack, bit for bit (docs/design.md §3.1)."""

import numpy as np
import pytest
from articulated_goal.envs.cameras import (
    DEFAULT_CAMERA_RESOLUTION,
    GROUND_CROP_Z,
    DepthCameraRig,
    FusedCloud,
    world_to_pixel,
)


def _reference_capture(rig: DepthCameraRig, link_index_of_entity: dict[int, int]) -> FusedCloud:
    """The capture as the suite first wrote it, on SAPIEN's default pack: one camera at a time, geometry hit where
    the Position target's depth is < 1, ids matched with ``np.isin`` on an int64 copy of the image."""
    rig.scene.update_render()
    keys = np.array(list(link_index_of_entity), dtype=np.int64)
    values = np.array([link_index_of_entity[k] for k in keys], dtype=np.int64)
    points, labels = [], []
    for cam in rig.cameras:
        cam.take_picture()
        position = cam.get_picture("Position")
        entity = cam.get_picture("Segmentation")[..., 1].astype(np.int64)
        hit = (position[..., 3] < 1.0) & np.isin(entity, keys)
        model = cam.get_model_matrix()
        xyz = position[..., :3][hit] @ model[:3, :3].T + model[:3, 3]
        keep = xyz[:, 2] > GROUND_CROP_Z
        points.append(xyz[keep])
        order = np.argsort(keys)
        labels.append(values[order][np.searchsorted(keys[order], entity[hit][keep])])
    return FusedCloud(np.concatenate(points).astype(np.float32), np.concatenate(labels).astype(np.int32))


@pytest.mark.parametrize("resolution", [DEFAULT_CAMERA_RESOLUTION, (320, 240)])
def test_capture_is_bit_for_bit_the_default_packs(fridge_env, resolution):
    env = fridge_env.unwrapped
    env.reset(seed=5)
    obj = env.episode.object
    ours = DepthCameraRig(env.world.scene, resolution)
    default = DepthCameraRig(env.world.scene, resolution, shader_dir="default")
    try:
        expected = _reference_capture(default, obj.link_index_of_entity)
        for rig in (ours, default):  # the new capture on both packs: the pack and the numpy path change nothing
            cloud = rig.capture(obj.link_index_of_entity)
            assert len(cloud.points) == len(expected.points) > 1000
            assert np.array_equal(cloud.points.view(np.uint32), expected.points.view(np.uint32))
            assert np.array_equal(cloud.link_index, expected.link_index)
    finally:  # the fixture's scene is shared by other tests
        for cam in ours.cameras + default.cameras:
            cam.entity.remove_from_scene()
    assert len(np.unique(expected.link_index)) > 1  # more than one link in view: the labels are tested


def test_capture_reports_its_stages(fridge_env):
    env = fridge_env.unwrapped
    env.reset(seed=5)
    timings: dict[str, float] = {}
    env.cameras.capture(env.episode.object.link_index_of_entity, timings)
    assert {
        "update_render",
        "render wait + Segmentation read-back",
        "Position read-back",
        "object mask",
        "transform + ground crop",
        "concatenate",
    } <= set(timings)
    assert all(t >= 0 for t in timings.values())


def test_color_image_needs_a_color_camera(door_env):
    with pytest.raises(RuntimeError, match="no colour camera"):
        door_env.unwrapped.cameras.color_image()


def test_world_to_pixel_puts_each_rendered_point_at_its_pixel_centre(fridge_env):
    env = fridge_env.unwrapped
    env.reset(seed=5)
    cam = env.cameras.color_camera
    env.world.scene.update_render()
    cam.take_picture()
    position = cam.get_picture("Position")  # camera-frame xyz (OpenGL) of what each pixel sees
    rows, cols = np.nonzero(position[..., 3] < 1.0)
    model = cam.get_model_matrix()
    world = position[rows, cols, :3] @ model[:3, :3].T + model[:3, 3]
    pixels, depth = env.render_pixels(world)  # world_to_pixel of render()'s camera
    assert len(rows) > 1000
    np.testing.assert_allclose(pixels, np.stack([cols + 0.5, rows + 0.5], axis=1), atol=1e-3)
    np.testing.assert_allclose(depth, -position[rows, cols, 2], atol=1e-4)  # OpenGL looks down -z
    _, behind = world_to_pixel(cam, 2 * cam.entity.pose.p[None] - world[:1])  # mirrored through the eye
    assert behind[0] < 0


def test_render_pixels_needs_a_render_camera(door_env):
    door_env.reset(seed=0)
    with pytest.raises(RuntimeError, match="render_mode='rgb_array'"):
        door_env.unwrapped.render_pixels(np.zeros((1, 3)))
