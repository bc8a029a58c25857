"""Goal-conditioned articulated-object manipulation environments on SAPIEN 3: ``ArticulatedGoal-v0`` (Gymnasium) and
``ArticulatedGoal-v1`` (the same task on ManiSkill3, the ``maniskill`` extra; ``envs/maniskill_env.py``)."""

import warnings

from articulated_goal.envs.categories import ALL_CATEGORIES, step_budget
from gymnasium.envs.registration import WrapperSpec, register, registry

ENV_ID = "ArticulatedGoal-v0"
MANISKILL_ENV_ID = "ArticulatedGoal-v1"
MANISKILL_MAX_EPISODE_STEPS = max(step_budget(c) for c in ALL_CATEGORIES)  # the one horizon of ManiSkill's time limit
# v1 is another form of the task, not a newer version of v0: Gymnasium's version check would call v0 out of date
warnings.filterwarnings("ignore", message=f".*The environment {ENV_ID} is out of date", category=DeprecationWarning)

if ENV_ID not in registry:
    # No TimeLimit wrapper: the env truncates itself at its category's step budget.
    register(id=ENV_ID, entry_point="articulated_goal.envs.articulated_goal_env:ArticulatedGoalEnv")


def make_maniskill_env(**kwargs):
    """``ArticulatedGoal-v1`` through ManiSkill's ``make``; imports mani_skill only now (``ImportError`` naming the
    ``maniskill`` extra when it is missing)."""
    from articulated_goal.envs.maniskill_env import make_env

    return make_env(**kwargs)


if MANISKILL_ENV_ID not in registry:
    # The spec ManiSkill's register_env gives its envs (mani-skill 3.0.1: its TimeLimitWrapper, no env checker), made
    # here so that gym.make("articulated_goal:ArticulatedGoal-v1") finds it before mani_skill is imported;
    # envs/maniskill_env.py registers the class with ManiSkill's own registry.
    register(
        id=MANISKILL_ENV_ID,
        entry_point="articulated_goal.envs:make_maniskill_env",
        max_episode_steps=MANISKILL_MAX_EPISODE_STEPS,
        disable_env_checker=True,
        additional_wrappers=(
            WrapperSpec(
                "MSTimeLimit",
                "mani_skill.utils.registration:TimeLimitWrapper",
                {"max_episode_steps": MANISKILL_MAX_EPISODE_STEPS},
            ),
        ),
    )
