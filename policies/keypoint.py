"""The paper's closed-loop keypoint policy (§3.2 "Manipulation using Consistent Keypoints"), over any detector.

Each step: detect corresponding keypoints on (current cloud, goal cloud); the flow of keypoint i is F_i = k_goal,i −
k_cur,i. Suction goes on the observed point nearest the keypoint with the largest flow (the principle of leverage). The
rigid motion of all keypoints is fitted (Kabsch); if its angle exceeds θ_thr = 0.1 rad the part is treated as rotating
and the drag direction is the tangent obtained by rotating the suction keypoint by θ_thr about the fitted axis through
the keypoint centroid (the authors' "interpolated intermediate state", docs/paper_notes.md §5.4); otherwise the flow
itself. The drag length is λ·‖F_s‖, clipped by the env. No joint-type classification is made.

The gain: the paper's λ = 8 (code: 10) compensates the authors' PyBullet drag, which loses about 5 cm of every
commanded drag and stalls on arcs (docs/paper_notes.md §5.5). This suite's suction drive tracks the commanded
path, so the flow itself is the step that lands on the goal: the default is λ = 1 (larger gains overshoot; the
measurements are in docs/results.md). The paper's λ stays available (``PAPER_GAIN``, policy ``keypoint-paper-gain``).

When a step changed nothing the next step uses the keypoint with the next-largest flow; after all m keypoints failed
in a row the policy gives up (it then returns actions that touch nothing), as the authors' loop stops.
"""

from __future__ import annotations

from functools import partial

import numpy as np
from articulated_goal.common.geometry import kabsch, kd_tree, rotation_angle_axis, rotation_matrix
from articulated_goal.envs.suction import MAX_DISPLACEMENT
from articulated_goal.policies.base import Decision, KeypointDetector
from articulated_goal.policies.registration import PolicyEntry

DEFAULT_GAIN = 1.0  # λ for this suite's drive (see the module docstring)
PAPER_GAIN = 8.0  # λ of the paper; the authors' code ran --action_distance_ratio 10
ROTATION_THRESHOLD = 0.1  # θ_thr, rad (paper and code)
# "Nothing changed": of the previous cloud's points within CHANGE_RADIUS of the suction point, fewer than
# CHANGE_FRACTION have no point of the new cloud within CHANGE_DISTANCE. Resampling noise alone stays near 1%.
CHANGE_RADIUS = 0.15
CHANGE_DISTANCE = 0.03
CHANGE_FRACTION = 0.1
NO_OP_ACTION = np.array([1.5, 1.5, 2.0, 0.0, 0.0, 0.0], dtype=np.float32)  # a workspace corner: attaches nowhere


def rotating(kp_cur: np.ndarray, kp_goal: np.ndarray, theta_threshold: float = ROTATION_THRESHOLD) -> bool:
    """Whether the keypoints' fitted rigid motion turns by more than ``theta_threshold`` (three keypoints at least)."""
    return len(kp_cur) >= 3 and rotation_angle_axis(kabsch(kp_cur, kp_goal)[0])[0] > theta_threshold


def drag_direction(
    kp_cur: np.ndarray, kp_goal: np.ndarray, index: int, theta_threshold: float = ROTATION_THRESHOLD
) -> np.ndarray:
    """Unit drag direction for keypoint ``index``: the rotation tangent if the keypoints turn, else their flow."""
    flow = kp_goal[index] - kp_cur[index]
    angle, axis = 0.0, None
    if len(kp_cur) >= 3:  # a rotation needs three non-collinear keypoints to be fitted
        angle, axis = rotation_angle_axis(kabsch(kp_cur, kp_goal)[0])
    if angle > theta_threshold and axis is not None:
        rel = kp_cur[index] - kp_cur.mean(axis=0)
        tangent = rotation_matrix(axis, theta_threshold) @ rel - rel
        norm = np.linalg.norm(tangent)
        if norm > 1e-9:
            tangent /= norm
            return tangent if tangent @ flow >= 0 else -tangent
    norm = np.linalg.norm(flow)
    return flow / norm if norm > 1e-12 else np.zeros(3)


class KeypointPolicy:
    """Closed-loop keypoint policy; ``detector`` is anything with docs/design.md §3.5's ``detect``."""

    def __init__(
        self,
        detector: KeypointDetector,
        gain: float = DEFAULT_GAIN,
        theta_threshold: float = ROTATION_THRESHOLD,
        max_displacement: float = MAX_DISPLACEMENT,
    ):
        self.detector = detector
        self.gain = gain
        self.theta_threshold = theta_threshold
        self.max_displacement = max_displacement
        self.decision: Decision | None = None  # what the last step decided (policies/base.py)

    def seed(self, seed: int) -> None:
        """Reseed a stochastic detector (random keypoints, FPS starts) for a reproducible episode."""
        self.detector.seed(seed)

    def reset(self, obs: dict, info: dict) -> None:
        self.rank = 0  # 0 = the largest-flow keypoint
        self.gave_up = False
        self._prev_cloud: np.ndarray | None = None
        self._prev_point: np.ndarray | None = None
        self.decision = None

    def act(self, obs: dict) -> np.ndarray:
        if self.gave_up:
            return NO_OP_ACTION.copy()
        cloud = np.asarray(obs["pointcloud"], dtype=np.float64)
        if self._prev_cloud is not None and self._prev_point is not None:
            self.rank = 0 if changed(self._prev_cloud, cloud, self._prev_point) else self.rank + 1
        kp_cur, kp_goal = self.detector.detect(obs["pointcloud"], obs["goal_pointcloud"])
        kp_cur, kp_goal = np.asarray(kp_cur, np.float64), np.asarray(kp_goal, np.float64)
        if len(kp_cur) == 0:  # the detector found nothing this time: touch nothing, count it as a failed step
            self._prev_cloud, self._prev_point = cloud, cloud[0]
            self.decision = Decision(keypoints=kp_cur, goal_keypoints=kp_goal)
            return NO_OP_ACTION.copy()
        if self.rank >= len(kp_cur):
            self.gave_up = True
            self.decision = Decision(keypoints=kp_cur, goal_keypoints=kp_goal, gave_up=True)
            return NO_OP_ACTION.copy()
        flow = kp_goal - kp_cur
        order = np.argsort(-np.linalg.norm(flow, axis=1), kind="stable")
        s = int(order[self.rank])
        direction = drag_direction(kp_cur, kp_goal, s, self.theta_threshold)
        length = min(self.gain * float(np.linalg.norm(flow[s])), self.max_displacement)
        point = cloud[int(np.argmin(np.linalg.norm(cloud - kp_cur[s], axis=1)))]
        self._prev_cloud, self._prev_point = cloud, point
        self.decision = Decision(point, direction * length, kp_cur, kp_goal, s)
        return np.concatenate([point, direction * length]).astype(np.float32)


def changed(previous: np.ndarray, current: np.ndarray, point: np.ndarray) -> bool:
    """Whether the scene around ``point`` changed between two (independently sampled) clouds."""
    local = previous[np.linalg.norm(previous - point, axis=1) < CHANGE_RADIUS]
    if len(local) == 0:
        return True
    distance, _ = kd_tree(current).query(local)
    return bool(np.mean(distance > CHANGE_DISTANCE) > CHANGE_FRACTION)


def load_transporter(checkpoint: str | None) -> KeypointDetector:
    """The 3D Implicit Transporter detector of ``checkpoint`` (None: the shipped one); torch is imported here."""
    from articulated_goal.transporter.detector import TransporterDetector

    return TransporterDetector.from_checkpoint(checkpoint)


def transporter_keypoint_policy(gain: float, env, checkpoint: str | None, seed: int) -> KeypointPolicy:
    """The keypoint policy with gain ``gain`` on the Transporter of ``checkpoint``."""
    return KeypointPolicy(load_transporter(checkpoint), gain=gain)


POLICY_ENTRIES = {
    "keypoint": PolicyEntry(
        partial(transporter_keypoint_policy, DEFAULT_GAIN),
        {},
        "the paper's policy on 3D Implicit Transporter keypoints",
        load_transporter,
    ),
    "keypoint-paper-gain": PolicyEntry(
        partial(transporter_keypoint_policy, PAPER_GAIN), {}, "the same with the paper's gain λ = 8", load_transporter
    ),
}
