"""Ground-truth keypoints with controlled errors: the noise gives the ACKD it is asked for, swaps and drops the
fraction of wrong correspondences, the same seed the same corruption; the corrupted-oracle policy names."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from articulated_goal.baselines.detectors.corrupted import CorruptedDetector, Corruption, corrupt
from articulated_goal.baselines.detectors.oracle import OracleDetector
from articulated_goal.common.geometry import rotation_matrix, to_matrix
from articulated_goal.eval.benchmark import registry
from articulated_goal.eval.metrics.perception import ackd, keypoint_errors
from articulated_goal.policies.keypoint import KeypointPolicy
from articulated_goal.policies.keypoint_plus import KeypointPlusPolicy

RNG = np.random.default_rng(0)
CLOUD = RNG.uniform(-0.3, 0.3, (400, 3))
PART = CLOUD[:, 0] > 0
T = to_matrix(rotation_matrix(np.array([0.0, 0.3, 1.0]), 0.7), np.array([0.1, -0.05, 0.2]))
DRAWS = 2000


def _detector(corruption: Corruption, seed: int = 0, m: int = 6) -> CorruptedDetector:
    detector = CorruptedDetector(OracleDetector(m), corruption, seed)
    detector.set_pair(T, PART)
    return detector


def _errors(corruption: Corruption, m: int = 6) -> np.ndarray:
    """(DRAWS, m) CKD of successive detections, against the oracle's exact correspondence."""
    detector = _detector(corruption, m=m)
    return np.array([keypoint_errors(*detector.detect(CLOUD, CLOUD), T) for _ in range(DRAWS)])


@pytest.mark.parametrize("sigma", [0.01, 0.05])
def test_noise_gives_the_analytic_ackd(sigma):
    # CKD = ‖n_goal − R·n_cur‖ ~ a 3-d Gaussian of covariance 2σ²I: E = 2σ·√2·√(2/π) = 4σ/√π
    measured = np.array(
        [ackd(*_detector(Corruption(sigma=sigma), seed=s).detect(CLOUD, CLOUD), T) for s in range(DRAWS)]
    )
    expected = 4 * sigma / np.sqrt(np.pi)
    assert measured.mean() == pytest.approx(expected, rel=0.02)
    # the spread of a mean of six: the Maxwell variance (3π − 8)/π · 2σ², over 6
    assert measured.std() == pytest.approx(np.sqrt((3 * np.pi - 8) / np.pi * 2 * sigma**2 / 6), rel=0.1)


@pytest.mark.parametrize("kind, fraction", [("swap", 0.2), ("swap", 0.5), ("swap", 1.0), ("drop", 0.2), ("drop", 0.5)])
def test_correspondence_errors_give_the_asked_fraction(kind, fraction):
    errors = _errors(Corruption(**{kind: fraction}))
    wrong = errors > 1e-9
    assert wrong.mean() == pytest.approx(fraction, abs=0.02)
    if kind == "swap":
        assert np.all(wrong.sum(axis=1) % 2 == 0)  # in pairs
        assert np.all(errors[wrong] > 0.01)  # a swapped keypoint lands on another keypoint's position


def test_swaps_saturate_below_one_for_an_odd_count():
    assert (_errors(Corruption(swap=1.0), m=5) > 1e-9).mean() == pytest.approx(4 / 5)


def test_no_corruption_is_the_oracle_and_the_same_seed_repeats():
    plain = OracleDetector(6, seed=7)
    plain.set_pair(T, PART)
    wrapped = _detector(Corruption(), seed=7)
    for _ in range(3):
        for a, b in zip(plain.detect(CLOUD, CLOUD), wrapped.detect(CLOUD, CLOUD)):
            np.testing.assert_array_equal(a, b)
    corruption = Corruption(sigma=0.02, swap=0.3, drop=0.2)
    first = [_detector(corruption, seed=3).detect(CLOUD, CLOUD) for _ in range(2)]
    again = _detector(corruption, seed=3)
    steps = [again.detect(CLOUD, CLOUD) for _ in range(2)]
    np.testing.assert_array_equal(first[0][0], first[1][0])  # same seed, same first step
    np.testing.assert_array_equal(steps[0][1], first[0][1])
    assert not np.array_equal(steps[0][0], steps[1][0])  # each step draws anew
    noisy = _detector(Corruption(sigma=0.02), seed=3).detect(CLOUD, CLOUD)[0]
    exact = _detector(Corruption(), seed=3).detect(CLOUD, CLOUD)[0]
    assert np.linalg.norm(noisy - exact, axis=1).max() < 0.15  # the same keypoints, perturbed


def test_empty_detection_stays_empty():
    kp = np.zeros((0, 3))
    out = corrupt(kp, kp, CLOUD, CLOUD, Corruption(sigma=0.1, swap=1.0, drop=1.0), np.random.default_rng(0))
    assert out[0].shape == (0, 3) and out[1].shape == (0, 3)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"sigma": -0.01}, "cannot be negative"),
        ({"swap": 1.5}, r"in \[0, 1\]"),
        ({"drop": -0.1}, r"in \[0, 1\]"),
        ({"sigma": float("nan")}, "finite number"),
        ({"sigma": "0.1"}, "finite number"),
    ],
)
def test_bad_corruptions_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Corruption(**kwargs)


@pytest.mark.parametrize(
    "text, message",
    [
        ("sigma", "name=value"),
        ("noise=0.1", "sigma, swap, drop"),
        ("sigma=abc", "must be a number"),
        ("sigma=0.1,sigma=0.2", "twice"),
        ("sigma=-1", "cannot be negative"),
    ],
)
def test_bad_corruption_texts_name_the_problem(text, message):
    with pytest.raises(ValueError, match=message):
        Corruption.parse(text)
    with pytest.raises(ValueError, match=message):
        registry.policy_entry(f"oracle-kp@{text}")


def test_parse_and_label_round_trip():
    corruption = Corruption.parse(" swap=0.2 , sigma=0.02")
    assert corruption == Corruption(sigma=0.02, swap=0.2)
    assert corruption.label() == "sigma=0.02,swap=0.2" and Corruption.parse(corruption.label()) == corruption
    assert Corruption().label() == "sigma=0"


def test_corrupted_oracle_policy_names(door_env):
    paper = registry.build_policy(registry.policy_entry("oracle-kp@sigma=0.02"), door_env, None, 0)
    plus = registry.build_policy(registry.policy_entry("oracle-kp+@swap=0.33,drop=0.1"), door_env, None, 0)
    assert type(paper) is KeypointPolicy and paper.detector.corruption == Corruption(sigma=0.02)
    assert type(plus) is KeypointPlusPolicy and plus.detector.corruption == Corruption(swap=0.33, drop=0.1)
    assert type(registry.build_policy(registry.policy_entry("oracle-kp+"), door_env, None, 0)) is KeypointPlusPolicy
    pickle.dumps(registry.policy_entry("oracle-kp+@sigma=0.01"))  # sent to --workers processes
    registry.check_picklable("oracle-kp@drop=0.5")
    with pytest.raises(ValueError, match="unknown policy 'keypoint@sigma=0.1'.*oracle-kp@CORRUPTION"):
        registry.policy_entry("keypoint@sigma=0.1")
