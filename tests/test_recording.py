"""envs.recording: an episode recorded to .npz (+ GIF/mp4) replays through reset(options={"episode": spec}) to the same
outcome, and a replay that diverges says so; its video shows the goal, each step's suction point and drag, and the
final state; run_benchmark's --video N and --record DIR write the same files (envs/frames.py)."""

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest
from articulated_goal.envs.frames import (
    DRAG_COLOUR,
    GOAL_COLOUR,
    GOAL_TINT,
    KEYPOINT_COLOURS,
    Drag,
    annotate_frame,
    goal_region,
)
from articulated_goal.envs.recording import RecordEpisode, ReplayMismatch, load_episode, replay_episode
from articulated_goal.envs.scene import SIM_TIMESTEP
from articulated_goal.envs.suction import clip_displacement
from articulated_goal.eval.benchmark import run_benchmark
from articulated_goal.policies.oracle import OraclePolicy
from PIL import Image

KWARGS = dict(split="test_unseen", categories=["Door"], camera_resolution=(160, 120), privileged=True)
HEIGHT, WIDTH = 120, 160
GIF_TOLERANCE = 8  # mean |GIF - frame| grey levels a GIF's 256-colour palette leaves on a lit render


@pytest.fixture(scope="module")
def base_env():
    """One env for the module (closed by the last test, through its recorder)."""
    return gym.make("ArticulatedGoal-v0", render_mode="rgb_array", **KWARGS)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, base_env):
    """One oracle episode recorded with a GIF (written when the episode ends), with the renders of the scene before
    each step and at the end, and where the goal cloud falls in them."""
    out = tmp_path_factory.mktemp("records")
    env = RecordEpisode(base_env, out)
    policy = OraclePolicy(env)
    obs, info = env.reset(seed=3)
    policy.reset(obs, info)
    goal_pixels, _ = base_env.unwrapped.render_pixels(obs["goal_pointcloud"])
    infos, renders, actions, done = [info], [], [], False
    while not done:
        renders.append(env.render())
        actions.append(policy.act(obs))
        obs, _, terminated, truncated, info = env.step(actions[-1])
        infos.append(info)
        done = terminated or truncated
    renders.append(env.render())
    return out, infos, {"renders": renders, "actions": actions, "goal_pixels": goal_pixels}


def _pictures(path) -> np.ndarray:
    """The frames of a recorded GIF without their caption strip, as int (differences do not wrap)."""
    return iio.imread(path, index=None)[:, :HEIGHT].astype(int)


def _green_excess(image: np.ndarray) -> np.ndarray:
    image = image.astype(int)
    return image[..., 1] - (image[..., 0] + image[..., 2]) / 2


def test_an_episode_is_saved_with_everything_a_replay_or_imitation_needs(recorded):
    out, infos, _ = recorded
    assert sorted(p.name for p in out.iterdir()) == ["episode_00000.gif", "episode_00000.npz"]
    ep = load_episode(out / "episode_00000.npz")
    steps = len(infos) - 1
    assert ep.seed == 3 and ep.spec["category"] == "Door"
    assert ep.env_kwargs == {**KWARGS, "camera_resolution": [160, 120]}  # JSON: the tuple comes back a list
    assert ep.actions.shape == (steps, 6) and ep.rewards.shape == (steps,)
    assert ep.terminated[-1] == infos[-1]["success"] and not ep.truncated[:-1].any()
    assert ep.observations["pointcloud"].shape == (steps + 1, 5000, 3)
    assert ep.observations["segmentation"].shape == (steps + 1, 5000)
    np.testing.assert_allclose(ep.infos["normalized_distance"], [i["normalized_distance"] for i in infos])
    assert list(ep.infos["is_success"]) == [i["success"] for i in infos]  # strict scoring: the same flag
    frames = iio.imread(out / "episode_00000.gif", index=None)
    assert frames.shape[0] == steps + 1 and frames.shape[2:] == (WIDTH, 3)  # a frame per step, then the final state
    assert frames.shape[1] > HEIGHT  # the render, and a caption strip under it
    durations = []
    with Image.open(out / "episode_00000.gif") as gif:
        for k in range(gif.n_frames):
            gif.seek(k)
            durations.append(gif.info["duration"])
    assert durations == [500] * steps + [1500]  # 2 fps (render_fps), the final state held three frame times


def test_the_last_frame_is_the_final_state_after_the_object_settled(recorded, base_env):
    out, infos, seen = recorded
    frames, renders, goal = _pictures(out / "episode_00000.gif"), seen["renders"], seen["goal_pixels"]
    scene = base_env.unwrapped.world.scene
    for _ in range(round(1.0 / SIM_TIMESTEP)):  # one more second of free motion: nothing left to move
        scene.step()
    settled = base_env.render()
    moved = np.abs(renders[-1].astype(int) - renders[-2]).max(axis=2) > 40  # what the last step changed
    assert moved.sum() > 50
    drawn_final = annotate_frame(settled, goal, "")[:HEIGHT]  # the same overlay; the caption is not compared
    drawn_before = annotate_frame(renders[-2], goal, "")[:HEIGHT]
    assert np.abs(frames[-1] - drawn_final)[moved].mean() < GIF_TOLERANCE
    assert np.abs(frames[-1] - drawn_before)[moved].mean() > 3 * GIF_TOLERANCE
    assert np.abs(frames[-2] - drawn_before)[moved].mean() < 3 * GIF_TOLERANCE  # frame T-1: before the last step
    assert infos[-1]["success"]


def test_the_goal_is_drawn_where_its_points_fall_and_nowhere_else(recorded, base_env):
    out, _, seen = recorded
    frame, render, goal = _pictures(out / "episode_00000.gif")[0], seen["renders"][0], seen["goal_pixels"]
    cols, rows = np.floor(goal).astype(int).T
    inside = (cols >= 0) & (cols < WIDTH) & (rows >= 0) & (rows < HEIGHT)
    assert inside.mean() > 0.99  # the goal is in view
    greener = _green_excess(frame)[rows[inside], cols[inside]] - _green_excess(render)[rows[inside], cols[inside]]
    assert (greener > 30).mean() > 0.9  # all but the pixels under the drag arrow
    p, u = seen["actions"][0][:3].astype(float), clip_displacement(seen["actions"][0][3:].astype(float))
    ends, _ = base_env.unwrapped.render_pixels(np.stack([p, p + u]))
    (left, top), (right, bottom) = np.floor(ends.min(axis=0)) - 6, np.ceil(ends.max(axis=0)) + 6
    outside = goal_region(goal, (HEIGHT, WIDTH)) == 0
    outside[max(0, int(top)) : int(bottom), max(0, int(left)) : int(right)] = False  # the drag's box
    assert outside.mean() > 0.5
    assert np.abs(frame - render)[outside].mean() < GIF_TOLERANCE


def test_each_step_frame_shows_its_suction_point_and_drag(recorded, base_env):
    out, infos, seen = recorded
    frames = _pictures(out / "episode_00000.gif")
    red = np.array(DRAG_COLOUR)
    for k, action in enumerate(seen["actions"]):
        p, u = action[:3].astype(float), clip_displacement(action[3:].astype(float))
        (start, middle), depth = base_env.unwrapped.render_pixels(np.stack([p, p + u / 2]))
        assert (depth > 0).all() and infos[k + 1]["attached"]
        for x, y in (start, middle):  # the dot at p, the arrow halfway to p + u
            c, r = int(x), int(y)
            near = frames[k][r - 1 : r + 2, c - 1 : c + 2].reshape(-1, 3)
            assert (np.abs(near - red).max(axis=1) < 60).any(), (k, x, y)
            assert not (
                np.abs(seen["renders"][k][r - 1 : r + 2, c - 1 : c + 2].reshape(-1, 3) - red).max(axis=1) < 60
            ).any()  # red because drawn, not in the scene


def test_replay_reaches_the_recorded_outcome_and_a_divergence_is_reported(recorded, base_env):
    out, infos, _ = recorded
    info = replay_episode(out / "episode_00000.npz")  # in a new env made with the recorded arguments
    assert info["success"] == infos[-1]["success"] and info["step"] == infos[-1]["step"]
    assert info["normalized_distance"] == pytest.approx(infos[-1]["normalized_distance"], abs=1e-6)
    ep = load_episode(out / "episode_00000.npz")
    ep.actions = ep.actions[:-1]  # one action short: another final step and distance
    with pytest.raises(ReplayMismatch, match="replay ended with"):
        replay_episode(ep, base_env)


def test_annotate_frame_draws_keypoint_pairs_drag_and_caption():
    image = np.full((HEIGHT, WIDTH, 3), 128, dtype=np.uint8)
    keypoints = (np.array([[20.5, 30.5], [60.5, 30.5]]), np.array([[20.5, 90.5], [60.5, 90.5]]))
    start, end = np.array([100.5, 60.5]), np.array([150.5, 60.5])
    held = annotate_frame(image, np.empty((0, 2)), "step 1", Drag(start, end, attached=True), keypoints)
    missed = annotate_frame(image, np.empty((0, 2)), "step 1", Drag(start, end, attached=False))
    assert held.shape[0] > HEIGHT and held.shape[1:] == (WIDTH, 3)
    assert (held[:HEIGHT][:, :10] == 128).all()  # no goal given: nothing drawn away from the marks
    for i, x in enumerate((20, 60)):  # current keypoints filled, goal keypoints ringed, one colour per pair
        assert (held[30, x] == KEYPOINT_COLOURS[i]).all()
        assert (held[90, x] == 128).all() and (held[90, x - 2] == KEYPOINT_COLOURS[i]).all()
    assert (held[60, 125] == DRAG_COLOUR).all() and (missed[60, 125] == DRAG_COLOUR).all()  # the arrow
    assert (held[58, 100] == DRAG_COLOUR).all() and (missed[58, 100] == 128).all()  # p: a dot, or a ring if missed
    strip = held[HEIGHT:]
    assert (strip.min(axis=2) > 180).any() and (strip == 0).all(axis=2).mean() > 0.5  # white caption on black
    goal = annotate_frame(image, np.array([[80.5, 60.5]]), "")
    tinted = np.round((1 - GOAL_TINT) * 128 + GOAL_TINT * np.array(GOAL_COLOUR))
    assert (goal[60, 80] == tinted).all() and (goal[61, 81] == GOAL_COLOUR).all()  # inside, the outline
    assert (goal[60, 83] == 128).all() and (goal[20, 80] == 128).all()  # beyond it


def test_video_n_and_record_dir_write_the_same_files_for_the_same_episodes(tmp_path):
    args = [
        "--policy",
        "oracle-kp",
        "--split",
        "test_unseen",
        "--categories",
        "Door",
        "--episodes-per-category",
        "2",
        "--camera-resolution",
        "160x120",
    ]  # a keypoint policy: its keypoints are drawn too
    run_benchmark.main([*args, "--video", "1", "--out", str(tmp_path / "video")])
    run_benchmark.main(
        [*args, "--record", str(tmp_path / "rec"), "--record-episodes", "1", "--out", str(tmp_path / "record")]
    )
    videos, records = tmp_path / "video" / "videos", tmp_path / "rec"
    names = ["test_unseen_Door_0.gif", "test_unseen_Door_0.npz"]  # the first episode of the category, not the second
    assert sorted(p.name for p in videos.iterdir()) == sorted(p.name for p in records.iterdir()) == names
    assert (videos / names[0]).read_bytes() == (records / names[0]).read_bytes()
    with np.load(videos / names[1]) as a, np.load(records / names[1]) as b:
        assert a.files == b.files and all(np.array_equal(a[k], b[k]) for k in a.files)
    frames = iio.imread(videos / names[0], index=None).astype(int)
    assert len(frames) == load_episode(videos / names[1]).actions.shape[0] + 1  # the steps, then the final state
    orange = np.abs(frames[:, :HEIGHT] - KEYPOINT_COLOURS[3]).max(axis=3) < 40  # keypoint 3's colour, not the scene's
    assert orange[0].sum() >= 4 and not orange[-1].any()  # on the step frames, not on the final state


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--video", "1", "--record", "x"], "--video N stands for --record OUT/videos --record-episodes N"),
        (["--record-episodes", "1"], "--record-episodes needs --record DIR"),
    ],
)
def test_contradicting_recording_flags_are_one_line_of_error(extra, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        run_benchmark.main(["--policy", "oracle", "--categories", "Door", "--out", str(tmp_path / "b"), *extra])
    assert exc.value.code == 2 and message in capsys.readouterr().err.splitlines()[-1]  # a usage error, one line
    assert not (tmp_path / "b").exists()  # refused before the folder is made


def test_bad_recorder_settings_fail_clearly(tmp_path, base_env):
    with pytest.raises(ValueError, match="video_format"):
        RecordEpisode(base_env, tmp_path, video_format="avi")
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        RecordEpisode(gym.make("CartPole-v1"), tmp_path, save_video=True)  # any env without rgb_array


def test_mp4_and_an_unfinished_episode_written_on_close(tmp_path, base_env):
    pytest.importorskip("imageio_ffmpeg")
    env = RecordEpisode(base_env, tmp_path, video_format="mp4")
    env.set_name("first")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()  # closes base_env too: the module's last test
    assert sorted(p.name for p in tmp_path.iterdir()) == ["first.mp4", "first.npz"]
    assert load_episode(tmp_path / "first.npz").actions.shape == (1, 6)
