"""Entries declared where they are defined: a new policy module or detector module is found by the registry with no
edit of another file (policies.registration), and the suite's own modules declare the policies it has always had."""

from __future__ import annotations

import pickle
import textwrap

import numpy as np
import pytest
from articulated_goal.baselines.detectors import detector_names
from articulated_goal.eval.benchmark import registry
from articulated_goal.policies.keypoint import KeypointPolicy

POLICY_MODULE = """
from functools import partial

from articulated_goal.policies.random_action import RandomActionPolicy
from articulated_goal.policies.registration import PolicyEntry


def short_drags(length, env, checkpoint, seed):
    return RandomActionPolicy(seed, max_displacement=length)


POLICY_ENTRIES = {"short-drags": PolicyEntry(partial(short_drags, 0.01), {"num_points": 256}, "random drags of 1 cm")}
"""
DETECTOR_MODULE = """
import numpy as np

from articulated_goal.policies.registration import DetectorEntry


class FirstPoints:
    needs_ground_truth = False

    def __init__(self, num_keypoints, seed):
        self.num_keypoints = num_keypoints

    def seed(self, seed):
        pass

    def detect(self, pc_a, pc_b, mask_a=None, mask_b=None):
        return np.asarray(pc_a[:self.num_keypoints]), np.asarray(pc_b[:self.num_keypoints])


DETECTOR_ENTRIES = {"first-points": DetectorEntry(FirstPoints, keypoint_policy="the keypoint policy on first points")}
"""


def _package(root, name: str, modules: dict[str, str]) -> str:
    """A throwaway package ``name`` under ``root`` (on sys.path) holding ``modules``."""
    folder = root / name
    (folder / "more").mkdir(parents=True)
    (folder / "__init__.py").write_text("")
    (folder / "more" / "__init__.py").write_text("")
    for module, text in modules.items():
        (folder / f"{module}.py").write_text(textwrap.dedent(text))
    return name


def test_a_new_policy_module_and_a_new_detector_module_are_found_with_no_other_edit(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    package = _package(
        tmp_path, "throwaway_extensions", {"short_drags": POLICY_MODULE, "more/first_points": DETECTOR_MODULE}
    )
    table = registry.discover([package])
    assert list(table) == ["short-drags", "first-points-kp"]
    assert detector_names([package]) == ["first-points"]
    assert table["short-drags"].env_kwargs == {"num_points": 256}
    assert registry.build_policy(table["short-drags"], None, None, seed=0).max_displacement == 0.01
    policy = registry.build_policy(table["first-points-kp"], None, None, seed=0)
    assert isinstance(policy, KeypointPolicy) and type(policy.detector).__name__ == "FirstPoints"
    assert policy.detector.num_keypoints == 6  # the paper's count, as the suite's own detectors get
    cloud = np.arange(30, dtype=np.float64).reshape(10, 3)
    policy.reset({}, {})
    assert policy.act({"pointcloud": cloud, "goal_pointcloud": cloud + [0.05, 0, 0]}).shape == (6,)
    pickle.dumps(table["first-points-kp"])  # sent to --workers processes
    assert not set(table) & set(registry.POLICIES)  # the suite's table scans the suite's packages alone


def test_a_name_declared_twice_or_an_entry_of_another_type_is_refused_naming_the_modules(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    twice = _package(tmp_path, "throwaway_twice", {"a": POLICY_MODULE, "b": POLICY_MODULE})
    with pytest.raises(ValueError, match="'short-drags' is declared by both throwaway_twice.a and throwaway_twice.b"):
        registry.discover([twice])
    wrong = _package(tmp_path, "throwaway_wrong", {"a": "POLICY_ENTRIES = {'short-drags': 'make'}\n"})
    with pytest.raises(
        TypeError,
        match=r"throwaway_wrong.a.POLICY_ENTRIES\['short-drags'\] is a str, not a "
        r"PolicyEntry",
    ):
        registry.discover([wrong])


def test_the_suite_declares_its_policies_and_detectors_next_to_their_classes():
    assert set(registry.POLICIES) == {
        "keypoint",
        "keypoint-paper-gain",
        "keypoint+",
        "keypoint-orient",
        "keypoint+-no-retry",
        "keypoint+-no-mask",
        "keypoint+-no-mask_detect",
        "keypoint+-no-orient",
        "keypoint+-no-shift_bound",
        "keypoint+-no-settle",
        "keypoint+-no-region_drag",
        "keypoint+-no-land_bound",
        "keypoint+-no-scale",
        "keypoint+-with-overshoot",
        "oracle",
        "oracle-kp",
        "oracle-kp+",
        "random-kp",
        "iss-kp",
        "inverse",
        "inverse-nomask",
        "where2act",
        "umpnet",
        "umpnet-undamped",
        "sb3",
        "sb3-state",
        "random-action",
    }
    assert detector_names() == ["iss", "oracle", "random", "transporter"]
    assert registry.CORRUPTIBLE == ("oracle-kp", "oracle-kp+")
    assert sorted(registry.baselines()) == ["inverse", "random-action", "sb3", "sb3-state", "umpnet", "where2act"]
