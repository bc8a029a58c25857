"""``ArticulatedGoal-v0``: move one joint of an articulated object to a goal state with a suction gripper."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from articulated_goal.envs.cameras import DEFAULT_CAMERA_RESOLUTION, world_to_pixel
from articulated_goal.envs.episodes import reset_seed
from articulated_goal.envs.task import MAX_JOINTS, STATE_DIM, ArticulatedGoalTask, action_space
from gymnasium import spaces

OBS_MODES = ("pointcloud", "state")


def observation_space(obs_mode: str = "pointcloud", num_points: int = 5000, privileged: bool = False) -> spaces.Space:
    """The observation space of an env made with these arguments (without building one: what a checkpoint's
    loader checks its file against)."""
    if obs_mode == "state":
        return spaces.Box(-np.inf, np.inf, shape=(STATE_DIM,), dtype=np.float32)
    cloud = spaces.Box(-np.inf, np.inf, shape=(num_points, 3), dtype=np.float32)
    d: dict[str, spaces.Space] = {"pointcloud": cloud, "goal_pointcloud": cloud}
    if privileged:
        seg = spaces.Box(-1, 10_000, shape=(num_points,), dtype=np.int32)
        q = spaces.Box(-np.inf, np.inf, shape=(MAX_JOINTS,), dtype=np.float32)
        d.update(segmentation=seg, goal_segmentation=seg, qpos=q, goal_qpos=q, target_joint=spaces.Discrete(MAX_JOINTS))
    return spaces.Dict(d)


class ArticulatedGoalEnv(ArticulatedGoalTask, gym.Env):
    """Goal-conditioned articulated-object manipulation with a floating suction gripper (UMPNet protocol).

    ## Description
    An articulated object (fridge, laptop, drawer cabinet, door, ...) stands on the floor with a random yaw. One of
    its joints (the target) must be moved from its start value to its goal value. The agent sees point clouds of the
    current state and of the goal state, fused from three fixed depth cameras, and acts through a suction gripper:
    each step it names a point to hold and a displacement to drag it by. Simulated with SAPIEN 3 (PhysX CPU,
    rendering with SAPIEN's Vulkan renderer).

    ## Action Space
    ``Box(shape=(6,), float32)``: ``[p_x, p_y, p_z, u_x, u_y, u_z]`` in the world frame (metres). The gripper
    attaches to the visible object surface point nearest to ``p`` (none if it is farther than 3 cm), drags the held
    point toward ``p' + u`` (``p'`` the held point) with a force-limited spring drive under physics, releases, and
    lets the object settle. ``|u|`` is clipped to 0.3 m; ``p`` outside the box bounds is clipped to them. Holding
    the static base attaches but moves nothing. Actions with the wrong shape, a non-numeric dtype, or NaN/inf raise
    ``ValueError`` and leave the state unchanged.

    ## Observation Space
    ``obs_mode="pointcloud"`` (default), a ``Dict`` of float32 world-frame arrays:
    - ``pointcloud`` (N, 3): the current state, fused from the three cameras, floor removed, sampled to N points;
    - ``goal_pointcloud`` (N, 3): the goal state seen by the same cameras, object in the same pose.
    With ``privileged=True`` also ``segmentation`` and ``goal_segmentation`` (N,) int32 (per point, the index of the
    moving link that carries it, -1 for the static base), ``qpos`` and ``goal_qpos`` (64,) float32 (joint values,
    zero-padded) and ``target_joint`` (the index of the target among the active joints).
    ``obs_mode="state"``: a (14,) float32 privileged vector ``[q, q_goal, q_goal - q, range, is_revolute,
    axis direction (3), a point on the axis (3), a point on the target part far from the axis (3)]`` (world frame),
    an upper bound for learning without perception.

    ## Rewards
    The decrease of the normalized distance d_t / d_0 over the step (dense; it sums to 1 − d_T/d_0 over an
    episode). Success is reported in ``info``.

    ## Starting State
    UMPNet's manipulation protocol (``envs.episodes``): target joint uniform among the movable joints; goal at its
    upper limit or at lower + 0.1·range; start in the opposite half, 0.45–0.9 of the range away; all other joints
    equal in start and goal; object yaw uniform in ±45°. ``reset(seed=s)`` samples an episode deterministically;
    ``reset(options={"episode": spec})`` replays a spec (dict, JSON string or :class:`EpisodeSpec`), checked against
    the env's split and categories and the object's joints before anything changes: a refused spec raises
    ``ValueError`` and the running episode goes on. ``env.unwrapped.episode_spec`` returns the current one as a
    plain dict (``json.dumps`` takes it) that holds the seed its clouds were sampled with, so replaying it alone
    gives the episode bit for bit; a spec without a seed (written before specs had one) samples under the reset's
    seed, and a reset seed that contradicts the spec's is refused.

    ## Episode End
    Terminated on success (normalized distance < 0.1; under ``scoring="paper"`` the paper's rule, which also counts
    crossing the goal). Truncated after the category's step budget: UMPNet's ``step_num_dict`` plus one step.

    ## Info
    ``normalized_distance`` (strict), ``normalized_distance_paper``, ``success``, ``success_paper``, ``is_success``
    (success under ``scoring``, the key SB3's ``rollout/success_rate`` and ``EvalCallback`` read), ``d0``,
    ``distance`` (rad or m), ``progress`` (the target joint's signed progress (q − q_start) / (q_goal − q_start):
    1 at the goal, > 1 past it, < 0 moved away), ``attached``, ``on_target_link``, ``category``, ``instance``,
    ``joint_type``, ``step``, ``max_steps``.

    ## Arguments
    - ``split``: ``"train"``, ``"val"``, ``"test_seen"`` (novel instances of train categories) or ``"test_unseen"``
      (test categories).
    - ``categories``: list of category names, or None for all of the split.
    - ``asset_root``: None for the bundled procedural assets, or a PartNet-Mobility folder (raw ``<id>/`` or
      UMPNet's ``<Category>/<id>/`` layout).
    - ``num_points``: points per cloud (default 5000).
    - ``camera_resolution``: (width, height) of each depth camera (default 640×480, UMPNet's).
    - ``obs_mode``: ``"pointcloud"`` or ``"state"``.
    - ``privileged``: add ground-truth keys to point-cloud observations.
    - ``render_mode``: None or ``"rgb_array"`` (a lit colour image from camera 0's eye).
    - ``scoring``: ``"strict"`` or ``"paper"``: which success rule terminates the episode.
    - ``point_source``: ``"render"`` (default: the cameras' depth images fused) or ``"mesh"`` (each link's visual
      meshes sampled once per object, moved by the link poses, kept where the three cameras see them; the same
      number of points, frame and labels at a fraction of the cost: ``envs/mesh_points.py``, docs/design.md §3.14).

    ## Privileged helpers
    Ground truth for oracles, the state observation and tools, never for a policy under test: ``joint_axis_world``
    (the target joint's axis), ``target_motion_to_goal`` (the target part's rigid motion to its goal pose) and
    ``part_labels_of`` (part labels of any points). ``surface_points`` is the full-resolution visible surface the
    gripper attaches to (what the SB3 action adapter and ``eval/speed/bench_env.py`` read). All need a ``reset`` first.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}  # noqa: RUF012  # gymnasium.Env declares it an attribute

    def __init__(
        self,
        split: str = "train",
        categories: list[str] | None = None,
        asset_root: str | None = None,
        num_points: int = 5000,
        camera_resolution: tuple[int, int] = DEFAULT_CAMERA_RESOLUTION,
        obs_mode: str = "pointcloud",
        privileged: bool = False,
        render_mode: str | None = None,
        scoring: str = "strict",
        point_source: str = "render",
    ):
        if obs_mode not in OBS_MODES:
            raise ValueError(f"unknown obs_mode {obs_mode!r}; valid: {', '.join(OBS_MODES)}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: None, 'rgb_array'")
        super().__init__(
            split,
            categories,
            asset_root,
            num_points,
            camera_resolution,
            privileged,
            scoring,
            color=render_mode == "rgb_array",
            point_source=point_source,
        )
        self.obs_mode, self.render_mode = obs_mode, render_mode

        self.action_space = action_space()
        self.observation_space = observation_space(obs_mode, self.num_points, self.privileged)
        self.closed = False

    # ------------------------------------------------------------------ episodes (the rest in envs/task.py)
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._check_open()
        options = options or {}
        # A replayed spec is checked in full before anything changes (the RNG, the scene): a refused reset leaves
        # the current episode running.
        spec = self.check_episode_spec(options["episode"]) if "episode" in options else None
        seed = reset_seed(spec, seed)  # a spec's own seed replays its clouds
        super().reset(seed=seed)
        if spec is None:
            spec = self.sample_episode_spec(self.np_random)
        self.start_episode(spec, int(seed) if seed is not None else int(self.np_random.integers(2**31)))
        return self._observe(), self.info(attached=False, on_target=False)

    def step(self, action):
        self._check_open()
        outcome = self.apply_action(self.validate_action(action))
        return (
            self._observe(),
            outcome.reward,
            outcome.terminated,
            outcome.truncated,
            self.info(outcome.attached, outcome.on_target),
        )

    def _observe(self):
        return self.state_vector() if self.obs_mode == "state" else self.observe()

    # ------------------------------------------------------------------ rendering
    def render(self):
        """A lit colour image of the scene as it is now, from camera 0's eye (``render_mode="rgb_array"``);
        ``RuntimeError`` before the first ``reset``, when there is no episode to show."""
        self._check_open()
        if self.render_mode != "rgb_array":
            return None
        self._current()
        return self.cameras.color_image()

    @property
    def goal_pointcloud(self) -> np.ndarray:
        """The goal state's cloud of this episode, as ``obs["goal_pointcloud"]`` holds it (also under
        ``obs_mode="state"``): what videos draw over the frames."""
        return self._current().goal_obs["goal_pointcloud"]

    def render_pixels(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (n, 2), (x right, y down), and depths (n,) of world ``points`` in ``render()``'s image
        (``envs.cameras.world_to_pixel``), for drawing over it; ``RuntimeError`` without ``render_mode="rgb_array"``."""
        self._check_open()
        if self.cameras.color_camera is None:
            raise RuntimeError("render_pixels needs an env made with render_mode='rgb_array'")
        return world_to_pixel(self.cameras.color_camera, points)

    def close(self) -> None:
        """Release the scene, cameras and episode; afterwards ``reset`` and ``step`` raise (a new env is needed)."""
        self.release()
        self.closed = True

    def _check_open(self) -> None:
        if getattr(self, "closed", False):
            raise RuntimeError("this env is closed; make a new one with gym.make")
