"""``ArticulatedGoal-v1``: the task of ``ArticulatedGoal-v0`` as a ManiSkill3 ``BaseEnv`` (docs/design.md §3.10).

    env = gym.make("articulated_goal:ArticulatedGoal-v1", split="test_unseen", obs_mode="pointcloud", privileged=True)
    obs, info = env.reset(seed=0)                        # the episode v0's reset(seed=0) draws
    obs["pointcloud"]["xyzw"], obs["goal_pointcloud"]["xyzw"]    # (1, N, 4) torch tensors

Robot-less (``robot_uids="none"``): the suction action runs through the same code as v0's (``envs/task.py``,
``envs/suction.py``) on the SAPIEN scene ManiSkill builds, with v0's objects, cameras (and their shader pack) and
metrics, so a spec, seed and actions give v0's episode bit for bit (``tests/test_maniskill_form.py``). ManiSkill's
scene config is set to SAPIEN's defaults, which v0 runs with (ManiSkill's own differ: 15 solver iterations, 2 cm
contact offset, no restitution), at v0's 240 Hz.

What follows ManiSkill's conventions: batched torch tensors (leading dim ``num_envs`` = 1), ``obs_mode``
``"pointcloud"`` (``obs["pointcloud"]`` with ``xyzw`` (1, N, 4) float32, w = 1; ``rgb`` (1, N, 3) uint8, the base
colour of the point's link material, since v0's depth pass renders no colour; ``segmentation`` (1, N, 1) int16, the
index of the point's link in ``env.unwrapped.object.links``), ``obs["goal_pointcloud"]`` in the same layout and,
with ``privileged=True``, ``obs["extra"]`` holding the privileged keys; no ``obs["agent"]``, as there is no robot)
or ``"state"`` (v0's 14-d vector); other observation modes are refused with these two named. Reward modes
``"dense"`` (v0's reward), ``"sparse"`` and ``"none"``, ``info`` of tensors (v0's numeric keys, plus
``fail``), ManiSkill's ``RecordEpisode`` and ``CPUGymWrapper``. Unlike ManiSkill's pointclouds, the clouds are v0's:
object points only, fused from three cameras, sampled to N.

Limits: the CPU backend with ``num_envs=1`` only. The GPU backend builds every object before the first step and
batches the scenes, while this task swaps one articulation per episode and drags it with a kinematic tip and a
per-link drive; several episodes at once go through ManiSkill's route for the CPU backend, processes of
``gymnasium.vector.AsyncVectorEnv`` (:func:`make_cpu_vector_env`). ManiSkill's ``TimeLimitWrapper`` truncates all
episodes at one registered horizon (the largest category budget), so the category's own step budget ends an episode
as v0's does through ManiSkill's ``fail`` key (``terminated``, ``info["fail"]``). ``set_state_dict`` (ManiSkill's
state replay) is not provided: ``get_state_dict`` records the object's joint values for ``RecordEpisode``.
"""

from __future__ import annotations

import copy
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import sapien
import torch
from articulated_goal.common.extras import require
from gymnasium.vector.utils import batch_space

require("mani_skill", "ArticulatedGoal-v1 (the ManiSkill3 form)")

from articulated_goal.envs import MANISKILL_ENV_ID as ENV_ID
from articulated_goal.envs import MANISKILL_MAX_EPISODE_STEPS as MAX_EPISODE_STEPS
from articulated_goal.envs.cameras import DEFAULT_CAMERA_RESOLUTION
from articulated_goal.envs.episodes import reset_seed
from articulated_goal.envs.scene import SIM_TIMESTEP, LoadedObject, held_render_engine
from articulated_goal.envs.task import ArticulatedGoalTask, StepOutcome, action_space
from articulated_goal.envs.vulkan_driver import is_render_failure, render_failure
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.utils import common
from mani_skill.utils.registration import make, register
from mani_skill.utils.structs.types import DefaultMaterialsConfig, SceneConfig, SimConfig
from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

# where errors send a user: the full contract, which an installed package has (docs/ is not in the wheel)
SEE = "the docstring of articulated_goal.envs.maniskill_env"
# SAPIEN 3's defaults, what v0's sapien.Scene() runs with (physx.get_scene_config(), get_body_config(),
# get_shape_config() and get_default_material() of a fresh process; tests/test_maniskill_form.py checks them).
SAPIEN_SCENE_CONFIG = dict(
    solver_position_iterations=10,
    solver_velocity_iterations=1,
    contact_offset=0.01,
    rest_offset=0.0,
    sleep_threshold=0.005,
    bounce_threshold=2.0,
    enable_pcm=True,
    enable_tgs=True,
    enable_ccd=False,
    enable_enhanced_determinism=False,
    enable_friction_every_iteration=True,
)
SAPIEN_DEFAULT_MATERIAL = dict(static_friction=0.3, dynamic_friction=0.3, restitution=0.1)
INFO_KEYS = (
    "normalized_distance",
    "normalized_distance_paper",
    "success",
    "success_paper",
    "is_success",
    "d0",
    "distance",
    "progress",
    "attached",
    "on_target_link",
    "step",
    "max_steps",
)  # v0's info without its strings


class ArticulatedGoalManiSkillEnv(BaseEnv):
    """``ArticulatedGoal-v0``'s task on ManiSkill3's ``BaseEnv`` (the module docstring lists what differs).

    Arguments: v0's ``split``, ``categories``, ``asset_root``, ``num_points``, ``camera_resolution``,
    ``privileged``, ``scoring`` and ``point_source``, and ManiSkill's (``obs_mode``, ``reward_mode``,
    ``render_mode``, ``num_envs``, ``sim_backend``, ...). ``reset(seed=s)`` draws the episode v0's
    ``reset(seed=s)`` draws;
    ``reset(seed=s, options={"episode": spec})`` replays a spec. The privileged helpers of v0 (``object``,
    ``joint_axis_world``, ``target_motion_to_goal``, ``part_labels_of``, ``surface_points``) are here too, so v0's
    oracle runs on this env through :func:`v0_observation`.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"]}
    SUPPORTED_ROBOTS: ClassVar[list] = ["none"]
    SUPPORTED_OBS_MODES = ("pointcloud", "state")
    SUPPORTED_REWARD_MODES = ("dense", "sparse", "none")

    def __init__(
        self,
        *args,
        split: str = "train",
        categories: list[str] | None = None,
        asset_root: str | None = None,
        num_points: int = 5000,
        camera_resolution: tuple[int, int] = DEFAULT_CAMERA_RESOLUTION,
        privileged: bool = False,
        scoring: str = "strict",
        point_source: str = "render",
        robot_uids: str = "none",
        num_envs: int = 1,
        sim_backend: str = "cpu",
        render_mode: str | None = None,
        obs_mode: str | None = None,
        reward_mode: str | None = None,
        **kwargs,
    ):
        self._check_maniskill_arguments(obs_mode, reward_mode, robot_uids, num_envs, sim_backend, render_mode)
        self.task_kwargs: dict[str, Any] = dict(
            split=split,
            categories=categories,
            asset_root=asset_root,
            num_points=num_points,
            camera_resolution=camera_resolution,
            privileged=privileged,
            scoring=scoring,
            point_source=point_source,
        )
        self.task: ArticulatedGoalTask | None = None
        self._outcome: StepOutcome | None = None  # the last step's, None right after a reset
        self._reset_seed: int | None = None
        super().__init__(
            *args,
            robot_uids=robot_uids,
            num_envs=1,
            sim_backend="physx_cpu",
            render_mode=render_mode,
            obs_mode=obs_mode,
            reward_mode=reward_mode,
            **kwargs,
        )
        self.single_action_space = action_space()
        self._orig_single_action_space = copy.deepcopy(self.single_action_space)
        self.action_space = batch_space(self.single_action_space, 1)

    @classmethod
    def _check_maniskill_arguments(
        cls,
        obs_mode: str | None,
        reward_mode: str | None,
        robot_uids: str,
        num_envs: int,
        sim_backend: str,
        render_mode: str | None,
    ) -> None:
        """Refuse ManiSkill's arguments this env does not serve (``ValueError`` naming the ones it does)."""
        for name, value, served in (
            ("obs_mode", obs_mode, cls.SUPPORTED_OBS_MODES),
            ("reward_mode", reward_mode, cls.SUPPORTED_REWARD_MODES),
        ):
            if value is not None and value not in served:  # None: the first (ManiSkill's rule)
                raise ValueError(
                    f"ArticulatedGoal-v1 serves {name} {', '.join(map(repr, served))}, not {value!r} ({SEE})"
                )
        if robot_uids != "none":
            raise ValueError(f"ArticulatedGoal-v1 has no robot (robot_uids='none'), got {robot_uids!r}")
        if num_envs != 1 or sim_backend not in ("cpu", "physx_cpu", "auto"):
            raise ValueError(
                f"ArticulatedGoal-v1 runs on ManiSkill's CPU backend with num_envs=1, got num_envs="
                f"{num_envs}, sim_backend={sim_backend!r}; for several episodes at once use "
                f"articulated_goal.envs.maniskill_env.make_cpu_vector_env ({SEE})"
            )
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: None, 'rgb_array'")

    @property
    def _task(self) -> ArticulatedGoalTask:
        """The scene's task: ManiSkill loads the scene in the constructor (``_load_scene``), closing releases it."""
        if self.task is None:
            raise RuntimeError("ArticulatedGoal-v1 is closed: its scene and task are released")
        return self.task

    @property
    def _default_sim_config(self) -> SimConfig:
        # ManiSkill's control_freq stays unused: an action runs v0's drag, hold and settle (envs/suction.py)
        return SimConfig(
            sim_freq=round(1.0 / SIM_TIMESTEP),
            scene_config=SceneConfig(**SAPIEN_SCENE_CONFIG),
            default_materials_config=DefaultMaterialsConfig(**SAPIEN_DEFAULT_MATERIAL),
        )

    @property
    def control_mode(self) -> None:
        """None: there is no robot controller; an action is v0's suction action."""
        return None

    # ------------------------------------------------------------------ scene and episodes
    def _reconfigure(self, options: dict = dict()) -> None:  # noqa: B006  (ManiSkill's BaseEnv signature; not mutated)
        # SAPIEN renders on one device per process: after v0's scenes (envs/scene.py holds their render engine), on
        # theirs, which ManiSkill's render_backend names cannot always name (e.g. a "pci:..." device)
        engine = held_render_engine()
        if engine is not None:
            self._render_device = self.backend.render_device = engine.device
        try:
            super()._reconfigure(options)
        except RuntimeError as exc:  # ManiSkill builds the scene: its render failure named as v0's is
            if is_render_failure(exc):
                raise render_failure(exc) from None
            raise

    def _load_scene(self, options: dict) -> None:
        self.task = ArticulatedGoalTask(
            **self.task_kwargs, color=self.render_mode == "rgb_array", scene=self.scene.sub_scenes[0]
        )

    def _load_lighting(self, options: dict) -> None:
        """v0's lights and floor come with the task's scene (``envs/scene.py``)."""

    def _clear(self) -> None:
        if getattr(self, "task", None) is not None:
            self._task.release()
            self.task = None
        super()._clear()

    def reset(self, seed: int | list[int] | None = None, options: dict | None = None):
        """ManiSkill's reset; ``options["episode"]`` (a spec) is checked first, as v0 does."""
        options = dict(options or {})
        if "env_idx" in options:
            raise ValueError("ArticulatedGoal-v1 has one env: reset it whole (no options['env_idx'])")
        spec = None
        if "episode" in options and self.task is not None:
            # checked before anything changes: a refused spec leaves the running episode as it was
            spec = options["episode"] = self._task.check_episode_spec(options["episode"])
        given = None if seed is None else int(seed[0] if np.iterable(seed) else seed)
        self._reset_seed = reset_seed(spec, given)  # a spec's own seed replays its clouds
        if self._reset_seed is not None:
            gym.Env.reset(self, seed=self._reset_seed)  # np_random, seeded as v0's: Gymnasium's reset contract
        return super().reset(seed=self._reset_seed if seed is None else seed, options=options)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict) -> None:
        # v0's draw: a seeded reset's episode and clouds are v0's for that seed, unseeded ones continue np_random
        spec = options.get("episode")
        if spec is None:
            spec = self._task.sample_episode_spec(self.np_random)
        seed = self._reset_seed
        self._outcome = None
        self._task.start_episode(spec, seed if seed is not None else int(self.np_random.integers(2**31)))

    # ------------------------------------------------------------------ stepping
    def _step_action(self, action) -> torch.Tensor:
        a = common.to_numpy(action)
        if isinstance(a, np.ndarray) and a.shape == (1, 6):
            a = a[0]
        self._outcome = self._task.apply_action(self._task.validate_action(a))
        return torch.as_tensor(a, dtype=torch.float32).reshape(1, 6)

    def step(self, action):
        obs, reward, _, truncated, info = super().step(action)
        return obs, reward, info["is_success"] | info["fail"], truncated, info

    def evaluate(self) -> dict[str, torch.Tensor]:
        o = self._outcome
        values = self._task.info(o is not None and o.attached, o is not None and o.on_target)
        # float64, as v0's Python floats: the two forms' distances compare exactly
        info = {
            k: torch.tensor([values[k]], dtype=torch.float64 if isinstance(values[k], float) else None)
            for k in INFO_KEYS
        }
        info["fail"] = torch.tensor([o is not None and o.truncated])  # the category's step budget ran out
        return info

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        """v0's reward: the decrease of d_t / d_0 over the step."""
        return torch.tensor([0.0 if self._outcome is None else self._outcome.reward], dtype=torch.float32)

    # ------------------------------------------------------------------ observations and state
    def get_obs(self, info: dict | None = None, unflattened: bool = False):
        if self._obs_mode != "pointcloud":
            return super().get_obs(info, unflattened)
        o = self._task.observe(links=True)
        obj = self._task.object
        assert obj is not None  # observe() needs a started episode, whose object this is
        extra = {}
        if self._task.privileged:
            extra = {
                "part_labels": o["segmentation"],
                "goal_part_labels": o["goal_segmentation"],
                "qpos": o["qpos"],
                "goal_qpos": o["goal_qpos"],
                "target_joint": o["target_joint"],
            }
        # no empty "agent" or "extra" dicts: Gymnasium refuses an empty Dict space (gymnasium.utils.env_checker)
        obs = {
            "pointcloud": _batched(_maniskill_cloud(obj, o["pointcloud"], o["link_index"])),
            "goal_pointcloud": _batched(_maniskill_cloud(obj, o["goal_pointcloud"], o["goal_link_index"])),
        }
        if extra:
            obs["extra"] = _batched(extra)
        return obs

    def _get_obs_agent(self) -> dict:
        return {}

    def _get_obs_extra(self, info: dict) -> dict:
        """The state mode's observation (ManiSkill flattens it with the empty agent part): v0's 14-d vector."""
        return {"state": torch.from_numpy(self._task.state_vector())[None]}

    def get_state_dict(self) -> dict:
        """The object's joint values, zero-padded to 64 (what ``RecordEpisode`` records as env states)."""
        return {"object": {"qpos": torch.from_numpy(self._task.observe_qpos())[None]}}

    # ------------------------------------------------------------------ rendering
    def render_rgb_array(self, camera_name: str | None = None) -> torch.Tensor:
        """(1, H, W, 3) uint8: v0's lit colour image from camera 0's eye (``render_mode="rgb_array"``)."""
        return torch.from_numpy(self._task.cameras.color_image())[None]

    # ------------------------------------------------------------------ v0's episode access and privileged helpers
    @property
    def episode_spec(self) -> dict | None:
        """v0's: the current spec in plain types, its observation seed included."""
        return self._task.episode_spec

    @property
    def privileged(self) -> bool:
        return self._task.privileged

    @property
    def object(self) -> LoadedObject | None:
        return self._task.object

    @property
    def surface_points(self) -> np.ndarray:
        return self._task.surface_points

    def joint_axis_world(self) -> tuple[np.ndarray, np.ndarray]:
        return self._task.joint_axis_world()

    def target_motion_to_goal(self) -> np.ndarray:
        return self._task.target_motion_to_goal()

    def part_labels_of(self, points: np.ndarray) -> np.ndarray:
        return self._task.part_labels_of(points)


# ManiSkill's registry; Gymnasium's spec of the id is articulated_goal.envs's, whose entry point is make_env
register(ENV_ID, ArticulatedGoalManiSkillEnv, max_episode_steps=MAX_EPISODE_STEPS)


def make_env(**kwargs) -> ArticulatedGoalManiSkillEnv:
    """A new ``ArticulatedGoal-v1`` (what ``gym.make`` calls before adding ManiSkill's time limit)."""
    return make(ENV_ID, **kwargs)


def _maniskill_cloud(obj: LoadedObject, points: np.ndarray, link_index: np.ndarray) -> dict[str, np.ndarray]:
    """A sampled cloud in ManiSkill's pointcloud layout: ``xyzw`` (N, 4), ``rgb`` (N, 3), ``segmentation`` (N, 1),
    the point's link index in ``obj.links``. Not the link's per-scene render id, which grows with every object the
    scene loads: the same episode would be segmented differently after another had run."""
    colors = np.array([_base_color(link.entity) for link in obj.links], dtype=np.uint8)
    return {
        "xyzw": np.concatenate([points, np.ones((len(points), 1), np.float32)], axis=1),
        "rgb": colors[link_index],
        "segmentation": link_index.astype(np.int16)[:, None],
    }


def _base_color(entity: sapien.Entity) -> np.ndarray:
    """The base colour (uint8 RGB) of an entity's first visual material; grey without one."""
    body = entity.find_component_by_type(sapien.render.RenderBodyComponent)
    for shape in [] if body is None else body.render_shapes:
        for part in shape.parts:
            return np.round(np.clip(part.material.base_color[:3], 0, 1) * 255)
    return np.full(3, 128)


def _batched(d: dict) -> dict:
    """numpy values as torch tensors with a leading batch dimension of 1."""
    return {k: torch.from_numpy(np.asarray(v))[None] for k, v in d.items()}


def v0_observation(obs: dict) -> dict[str, np.ndarray]:
    """The ``ArticulatedGoal-v0`` observation inside a (batched) v1 point-cloud observation: what policies written
    for v0 (``policies/``) act on."""
    out = {
        "pointcloud": common.to_numpy(obs["pointcloud"]["xyzw"])[0, :, :3],
        "goal_pointcloud": common.to_numpy(obs["goal_pointcloud"]["xyzw"])[0, :, :3],
    }
    extra = {k: common.to_numpy(v)[0] for k, v in obs.get("extra", {}).items()}
    if extra:
        out.update(
            segmentation=extra["part_labels"],
            goal_segmentation=extra["goal_part_labels"],
            qpos=extra["qpos"],
            goal_qpos=extra["goal_qpos"],
            target_joint=np.int64(extra["target_joint"]),
        )
    return out


def make_cpu_vector_env(num_envs: int, **kwargs) -> gym.vector.AsyncVectorEnv:
    """``num_envs`` processes of ``ArticulatedGoal-v1`` behind ``gymnasium.vector.AsyncVectorEnv``, each wrapped in
    ManiSkill's ``CPUGymWrapper`` (numpy, unbatched): ManiSkill's way to run several CPU-backend envs at once.
    Workers start with the spawn context (a forked child cannot render: ``envs/scene.py``); ``reset(seed=[...])``
    gives each its episode."""
    if int(num_envs) < 1:
        raise ValueError(f"num_envs must be positive, got {num_envs}")
    return gym.vector.AsyncVectorEnv([_EnvFactory(kwargs) for _ in range(int(num_envs))], context="spawn")


class _EnvFactory:
    """A picklable ``() -> env`` for the vector env's worker processes."""

    def __init__(self, kwargs: dict):
        self.kwargs = kwargs

    def __call__(self) -> gym.Env:
        import articulated_goal.envs.maniskill_env  # noqa: F401  (registers ArticulatedGoal-v1 in the worker)

        return CPUGymWrapper(gym.make(ENV_ID, **self.kwargs))
