"""ISS keypoints (Zhong 2009) described with FPFH (Rusu 2009) and matched by nearest descriptor: the paper's
hand-crafted baseline (§4.2), with Open3D's implementations.

Open3D is imported lazily, here only (the ``open3d`` extra, ``pip install 'articulated-goal[open3d]'``; on Linux it
needs the system's libusb-1.0). Radii are this project's choice for clouds of 4096 points over objects of 0.3–2 m
(median point spacing 0.5–1.1 cm): ISS salient radius 5 cm and non-maximum radius 4 cm give tens to a few hundred
keypoints per cloud; normals from 4 cm neighbourhoods (unoriented, as in the authors' code); FPFH over 10 cm. The
authors' evaluation does not give its radii.
"""

from __future__ import annotations

import numpy as np
from articulated_goal.baselines.detectors.base import DEFAULT_NUM_KEYPOINTS, check_cloud, check_mask, empty
from articulated_goal.baselines.detectors.matching import NMS_RADIUS, match_by_descriptor
from articulated_goal.common.extras import require
from articulated_goal.policies.registration import DetectorEntry

ISS_SALIENT_RADIUS = 0.05
ISS_NON_MAX_RADIUS = 0.04
NORMAL_RADIUS, NORMAL_MAX_NN = 0.04, 30
FPFH_RADIUS, FPFH_MAX_NN = 0.10, 100


def _open3d():
    return require(
        "open3d",
        "the ISS and random keypoint detectors",
        "(on Linux also the system library libusb-1.0, e.g. apt-get install libusb-1.0-0)",
    )


def _point_cloud(points: np.ndarray):
    o3d = _open3d()
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))


def fpfh_descriptors(points: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """FPFH (len(indices), 33) of the points ``indices`` of the cloud, from normals estimated on the whole cloud."""
    o3d = _open3d()
    pcd = _point_cloud(points)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=NORMAL_RADIUS, max_nn=NORMAL_MAX_NN))
    # Open3D returns the features of the selected points in increasing index order, whatever the order given.
    unique, inverse = np.unique(np.asarray(indices, dtype=np.int64), return_inverse=True)
    feature = o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=FPFH_RADIUS, max_nn=FPFH_MAX_NN), unique.tolist()
    )
    return np.asarray(feature.data).T[inverse.reshape(-1)]


def iss_indices(points: np.ndarray) -> np.ndarray:
    """Indices of the ISS keypoints of the cloud (Open3D returns coordinates; they are points of the cloud)."""
    o3d = _open3d()
    pcd = _point_cloud(points)
    kp = o3d.geometry.keypoint.compute_iss_keypoints(
        pcd, salient_radius=ISS_SALIENT_RADIUS, non_max_radius=ISS_NON_MAX_RADIUS
    )
    kp_points = np.asarray(kp.points)
    if len(kp_points) == 0:
        return np.zeros(0, dtype=int)
    tree = o3d.geometry.KDTreeFlann(pcd)
    return np.unique([tree.search_knn_vector_3d(p, 1)[1][0] for p in kp_points])


class ISSDetector:
    """ISS keypoints of each cloud (on the masked part only, when masks are given), FPFH-matched A → B."""

    needs_ground_truth = False

    def __init__(self, num_keypoints: int = DEFAULT_NUM_KEYPOINTS, nms_radius: float = NMS_RADIUS) -> None:
        self.num_keypoints, self.nms_radius = int(num_keypoints), float(nms_radius)

    def seed(self, seed: int) -> None:
        """Nothing to reseed: ISS and FPFH are deterministic."""

    def detect(self, pc_a, pc_b, mask_a=None, mask_b=None) -> tuple[np.ndarray, np.ndarray]:
        pc_a, pc_b = check_cloud(pc_a, "pc_a"), check_cloud(pc_b, "pc_b")
        mask_a, mask_b = check_mask(mask_a, len(pc_a), "mask_a"), check_mask(mask_b, len(pc_b), "mask_b")
        idx_a, idx_b = iss_indices(pc_a), iss_indices(pc_b)
        if mask_a is not None:
            idx_a = idx_a[mask_a[idx_a]]
        if mask_b is not None:
            idx_b = idx_b[mask_b[idx_b]]
        if len(idx_a) == 0 or len(idx_b) == 0:
            return empty()
        desc_a, desc_b = fpfh_descriptors(pc_a, idx_a), fpfh_descriptors(pc_b, idx_b)
        return match_by_descriptor(pc_a[idx_a], desc_a, pc_b[idx_b], desc_b, self.num_keypoints, self.nms_radius)


def make_iss(num_keypoints: int, seed: int) -> ISSDetector:
    return ISSDetector(num_keypoints)  # deterministic: no seed


DETECTOR_ENTRIES = {"iss": DetectorEntry(make_iss, keypoint_policy="the keypoint policy on ISS+FPFH keypoints")}
