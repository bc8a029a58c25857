"""Random keypoints: m random points of each cloud (of the masked part, when masks are given), matched by nearest
FPFH descriptor like the paper's other baselines (§4.2). A floor for every learned or hand-crafted detector.

All m pairs are kept (no suppression), so the detector always returns m rows. ``seed`` it per pair for
reproducible draws (``eval/benchmark/run_perception.py`` does).
"""

from __future__ import annotations

import numpy as np
from articulated_goal.baselines.detectors.base import DEFAULT_NUM_KEYPOINTS, candidates, check_cloud, check_mask, empty
from articulated_goal.baselines.detectors.iss import fpfh_descriptors
from articulated_goal.baselines.detectors.matching import match_by_descriptor
from articulated_goal.policies.registration import DetectorEntry


class RandomDetector:
    needs_ground_truth = False

    def __init__(self, num_keypoints: int = DEFAULT_NUM_KEYPOINTS, seed: int = 0) -> None:
        self.num_keypoints = int(num_keypoints)
        self.seed(seed)

    def seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def detect(self, pc_a, pc_b, mask_a=None, mask_b=None) -> tuple[np.ndarray, np.ndarray]:
        pc_a, pc_b = check_cloud(pc_a, "pc_a"), check_cloud(pc_b, "pc_b")
        mask_a, mask_b = check_mask(mask_a, len(pc_a), "mask_a"), check_mask(mask_b, len(pc_b), "mask_b")
        cand_a, cand_b = candidates(mask_a, len(pc_a)), candidates(mask_b, len(pc_b))
        if len(cand_a) == 0 or len(cand_b) == 0:
            return empty()
        m = self.num_keypoints
        idx_a = self.rng.choice(cand_a, size=m, replace=len(cand_a) < m)
        idx_b = self.rng.choice(cand_b, size=m, replace=len(cand_b) < m)
        desc_a, desc_b = fpfh_descriptors(pc_a, idx_a), fpfh_descriptors(pc_b, idx_b)
        return match_by_descriptor(pc_a[idx_a], desc_a, pc_b[idx_b], desc_b, m, nms_radius=0.0)


DETECTOR_ENTRIES = {"random": DetectorEntry(RandomDetector, keypoint_policy="the keypoint policy on random keypoints")}
