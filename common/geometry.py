"""Rigid-motion geometry, one implementation for every caller: Kabsch fits (numpy and torch), ICP, slide landing,
what a cloud hides from its cameras, a point's distance to another cloud's surface, rotations, and the point of a
part farthest from its joint axis.

The numpy half is what the perception metrics, the keypoint policy, the oracle and the env use; the torch half
(batched, differentiable) is the Transporter's correspondence and axis losses. torch is imported on first use of the
torch half only, so the env and the data tools load without it.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

LANDING_NEAR = 0.02  # m: a shifted point this near the other cloud has landed (two samples of a surface: within 2 cm)
LANDING_STEP = 0.005  # m between the shifts a landing search tries
ICP_ITERATIONS = 50
ICP_TOLERANCE = 1e-7  # m, change of the mean residual that ends the iterations
HIDDEN_CONE = 0.03  # rad about a sight line (chosen with the level slide test: docs/results.md)
HIDDEN_MARGIN = 0.03  # m: a point this much nearer the eye on the sight line hides what lies behind it
SURFACE_NEIGHBOURS = 8  # points of the other cloud a local plane is fitted to (surface_distance)
POLAR_EPS = 1e-6  # regularizes 1/(σ_i + σ_j) in the Kabsch rotation's derivative; only matters for degenerate sets


def as_points(x, name: str) -> np.ndarray:
    """``x`` as a finite (n, 3) float64 array; ``ValueError`` naming ``name`` otherwise."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


class TreeCache:
    """k-d trees of clouds, kept by content (the ``size`` most recent): a policy queries the same clouds many times —
    the goal cloud, which never changes within an episode, at every step, and each step's cloud at every mask
    distance — and a tree of the same points answers every query exactly as a new one would, so decisions do not
    change. ``size = 0`` builds every tree anew (what the tests compare against)."""

    def __init__(self, size: int = 8) -> None:
        self.size = size
        self._trees: OrderedDict = OrderedDict()

    def __call__(self, points):
        """The ``scipy.spatial.cKDTree`` of ``points`` (n, 3)."""
        from scipy.spatial import cKDTree

        a = np.ascontiguousarray(points, dtype=np.float64)
        if self.size == 0:
            return cKDTree(a)
        key = (a.shape, hashlib.blake2b(a.tobytes(), digest_size=16).digest())
        tree = self._trees.pop(key, None)
        self._trees[key] = tree = cKDTree(a) if tree is None else tree
        while len(self._trees) > self.size:
            self._trees.popitem(last=False)
        return tree


kd_tree = TreeCache()  # the process's trees: every numpy caller below and the policies build through it


# ------------------------------------------------------------------------------------------------ numpy
def kabsch(src, dst, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (3, 3) and translation t (3,) minimising Σ w_i ‖R·src_i + t − dst_i‖² (no scale or reflection).

    Safe on degenerate sets: a single point, identical points or collinear points give a valid rotation (the
    least-squares problem then has many solutions; SVD picks one) and never NaN; an empty set gives the identity.
    """
    src, dst = as_points(src, "src"), as_points(dst, "dst")
    if src.shape != dst.shape:
        raise ValueError(f"src and dst must have the same shape, got {src.shape} and {dst.shape}")
    if len(src) == 0:
        return np.eye(3), np.zeros(3)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape != (len(src),) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError("weights must be finite, non-negative, one per point, and not all zero")
    w = w / w.sum()
    c_src, c_dst = w @ src, w @ dst
    H = (src - c_src).T @ ((dst - c_dst) * w[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0  # reflection correction; det 0 (rank-deficient) -> keep
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, c_dst - R @ c_src


def icp(
    src: np.ndarray,
    dst: np.ndarray,
    rigid: bool = True,
    start: tuple[np.ndarray, np.ndarray] | None = None,
    trim: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R, t, residuals): the motion carrying ``src`` onto ``dst`` by ICP (nearest neighbours, then :func:`kabsch`)
    from ``start`` (default: the centroid shift), a rigid motion or (``rigid=False``) a translation; ``trim``: only
    pairs nearer than it enter a fit (points with no counterpart do not pull the motion; it stops where fewer than
    three are left); residuals: each moved source point's distance to ``dst``."""
    from scipy.spatial import cKDTree

    tree = cKDTree(dst)
    R, t = start if start is not None else (np.eye(3), dst.mean(axis=0) - src.mean(axis=0))
    previous = np.inf
    for _ in range(ICP_ITERATIONS):
        dist, idx = tree.query(src @ R.T + t)
        used: np.ndarray | slice = slice(None)
        if trim is not None:
            used = near = dist < trim
            if near.sum() < 3:
                break
        if rigid:
            R, t = kabsch(src[used], dst[idx[used]])
        else:
            t = np.mean(dst[idx[used]] - src[used], axis=0)
        if previous - dist.mean() < ICP_TOLERANCE:
            break
        previous = dist.mean()
    return R, t, tree.query(src @ R.T + t)[0]


def slide_landing(
    current: np.ndarray,
    goal: np.ndarray,
    cloud: np.ndarray,
    goal_cloud: np.ndarray,
    direction: np.ndarray,
    longest: float,
    hidden: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(shifts, shares): for each shift s along unit ``direction`` (every ``LANDING_STEP`` up to ``longest``), how much
    of a part lands on its other pose when slid by s: the smaller of two shares, of the part's points in one cloud
    (``current``) shifted within ``LANDING_NEAR`` of the other cloud (``goal_cloud``), and of its points there
    (``goal``) shifted back within it of the first cloud (``cloud``). One way alone, a lid shifted onto the seat
    below it would count as landed. ``hidden``: masks of ``current`` and ``goal`` (:func:`hidden_from` the other
    cloud); a hidden point counts only where it lands, since the other cloud's cameras could not have seen it."""
    shifts = np.arange(1, int(longest / LANDING_STEP) + 1) * LANDING_STEP
    if len(shifts) == 0 or len(current) == 0 or len(goal) == 0:
        return shifts, np.zeros(len(shifts))
    steps = shifts[:, None, None] * np.asarray(direction, float)
    if hidden is None:
        hidden = (np.zeros(len(current), bool), np.zeros(len(goal), bool))

    def landed(points: np.ndarray, other: np.ndarray, sign: float, unseen: np.ndarray) -> np.ndarray:
        distance = kd_tree(other).query((points + sign * steps).reshape(-1, 3), distance_upper_bound=LANDING_NEAR)[0]
        hits = distance.reshape(len(shifts), -1) < LANDING_NEAR
        return hits.sum(axis=1) / np.maximum((hits | ~unseen).sum(axis=1), 1)

    return shifts, np.minimum(landed(current, goal_cloud, 1.0, hidden[0]), landed(goal, cloud, -1.0, hidden[1]))


def hidden_from(
    points: np.ndarray, cloud: np.ndarray, eyes: np.ndarray, cone: float = HIDDEN_CONE, margin: float = HIDDEN_MARGIN
) -> np.ndarray:
    """Which of ``points`` (n, 3) ``cloud`` hides from every eye in ``eyes`` (k, 3): from each eye some point of the
    cloud lies within the angle ``cone`` of the sight line and more than ``margin`` nearer. Where two clouds of an
    object differ, such a point says nothing about the motion: the other cloud's cameras could not have seen it
    (an opened drawer hides the front below it and shows its own sides)."""
    from scipy.spatial import cKDTree

    points, cloud = np.asarray(points, float), np.asarray(cloud, float)
    hidden = np.ones(len(points), bool)
    chord = 2.0 * np.sin(cone / 2.0)  # the angle as a distance between unit vectors
    for eye in np.asarray(eyes, float):
        sight, reach = _sight_lines(cloud, eye)
        rays, ranges = _sight_lines(points, eye)
        for i, near in enumerate(cKDTree(sight).query_ball_point(rays, chord)):
            hidden[i] &= bool(near) and reach[near].min() < ranges[i] - margin
    return hidden


def surface_distance(
    points: np.ndarray, reference: np.ndarray, k: int = SURFACE_NEIGHBOURS
) -> tuple[np.ndarray, np.ndarray]:
    """Per point of ``points`` (n, 3): its distance to the plane fitted to its ``k`` nearest points of
    ``reference`` (m, 3), and to the nearest of them. Two samples of one surface lie apart by the sampling's spacing
    point to point but on one plane: the plane distance sees a button pressed 1 cm where the point distance sees the
    gaps between samples."""
    points, reference = np.asarray(points, float), np.asarray(reference, float)
    k = min(k, len(reference))
    nearest, idx = kd_tree(reference).query(points, k=k)
    nearest, idx = nearest.reshape(len(points), k), idx.reshape(len(points), k)
    neighbours = reference[idx]
    centre = neighbours.mean(axis=1)
    spread = neighbours - centre[:, None]
    normal = np.linalg.eigh(np.einsum("nki,nkj->nij", spread, spread))[1][:, :, 0]  # the least-spread direction
    return np.abs(np.einsum("ni,ni->n", points - centre, normal)), nearest[:, 0]


def _sight_lines(points: np.ndarray, eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions from ``eye`` to ``points`` and their distances."""
    rel = points - eye
    reach = np.linalg.norm(rel, axis=1)
    return rel / np.maximum(reach, 1e-12)[:, None], reach


def to_matrix(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The 4×4 homogeneous matrix of rotation ``R`` and translation ``t``."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def rotation_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula: rotation by ``angle`` about the unit ``axis``."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def circle_through(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(centre, unit normal, radius) of the circle through three points; None when they lie on a line."""
    ab, ac = np.asarray(b, float) - a, np.asarray(c, float) - a
    normal = np.cross(ab, ac)
    nn = float(normal @ normal)
    if nn < 1e-12:
        return None
    centre = a + (np.cross(normal, ab) * (ac @ ac) + np.cross(ac, normal) * (ab @ ab)) / (2 * nn)
    return centre, normal / np.sqrt(nn), float(np.linalg.norm(a - centre))


def signed_angle(u: np.ndarray, v: np.ndarray, axis: np.ndarray) -> float:
    """The angle (rad, in (-π, π]) that turns ``u`` toward ``v`` about the unit ``axis``, both seen in the plane
    normal to it."""
    return float(np.arctan2(axis @ np.cross(u, v), u @ v - (axis @ u) * (axis @ v)))


def rotation_angle_axis(rotation: np.ndarray) -> tuple[float, np.ndarray]:
    """Angle (rad, in [0, π]) and unit axis of a rotation matrix; axis is +z for a negligible rotation."""
    cos = np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos))
    axis = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0], rotation[1, 0] - rotation[0, 1]])
    norm = np.linalg.norm(axis)
    if norm < 1e-9:
        if angle < 1e-6:
            return 0.0, np.array([0.0, 0.0, 1.0])
        # angle near π: axis from the symmetric part
        w, v = np.linalg.eigh((rotation + rotation.T) / 2)
        return angle, v[:, np.argmax(w)]
    return angle, axis / norm


def farthest_from_axis(points: np.ndarray, axis: np.ndarray, origin: np.ndarray) -> tuple[int, float]:
    """(index, distance) of the point farthest from the line through ``origin`` along the unit ``axis``: where a
    drag turns a revolute part with the most leverage."""
    rel = points - origin
    radial = np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1)
    k = int(np.argmax(radial))
    return k, float(radial[k])


# ------------------------------------------------------------------------------------------------ torch
@cache
def _polar_rotation() -> type[torch.autograd.Function]:
    """The autograd Function of the Kabsch rotation (built on first use, so the numpy half needs no torch)."""
    import torch

    class PolarRotation(torch.autograd.Function):
        """Proper rotation R maximizing tr(Rᵀ C) for a (…, 3, 3) correlation C = Σ b aᵀ (the Kabsch rotation).

        Forward: C = U S Vᵀ, R = U diag(1, 1, d) Vᵀ with d = sign det(U Vᵀ). Backward: C = R P with
        P = V diag(σ) Vᵀ, σ = (s1, s2, d·s3); for dR = RΩ (Ω skew) the first-order condition gives
        Ω̃_ij = X̃_ij / (σ_i + σ_j) in the V basis, hence ∂L/∂C = R V (W − Wᵀ) Vᵀ with W = K ∘ (Vᵀ Rᵀ ∂L/∂R V).
        Unlike the generic SVD backward, whose 1/(s_i² − s_j²) is infinite whenever two singular values coincide
        (any symmetric or identity-like set), this only degenerates when σ_i + σ_j → 0, i.e. a truly rank-deficient
        set, and K is regularized there.
        """

        @staticmethod
        def forward(ctx, corr: torch.Tensor) -> torch.Tensor:
            u, s, vh = torch.linalg.svd(corr)
            v = vh.transpose(-1, -2)
            d = torch.where(torch.linalg.det(u @ vh) < 0, -1.0, 1.0).to(corr.dtype)
            sign = torch.stack([torch.ones_like(d), torch.ones_like(d), d], dim=-1)
            rot = (u * sign.unsqueeze(-2)) @ vh
            ctx.save_for_backward(rot, v, s * sign)
            return rot

        @staticmethod
        def backward(ctx, grad_rot: torch.Tensor) -> torch.Tensor:
            rot, v, sigma = ctx.saved_tensors
            pair = sigma.unsqueeze(-1) + sigma.unsqueeze(-2)
            k = pair / (pair**2 + POLAR_EPS)
            w = k * (v.transpose(-1, -2) @ rot.transpose(-1, -2) @ grad_rot @ v)
            return rot @ v @ (w - w.transpose(-1, -2)) @ v.transpose(-1, -2)

    return PolarRotation


def kabsch_torch(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Least-squares rigid motion b ≈ R a + t for corresponding points (…, m, 3) -> R (…, 3, 3), t (…, 3).

    Batched and differentiable, computed in float64 for a well-conditioned SVD; coincident, collinear or identity
    keypoint sets give finite gradients (the rotation's backward is the one of ``_polar_rotation``).
    """
    a64, b64 = a.double(), b.double()
    ca, cb = a64.mean(-2, keepdim=True), b64.mean(-2, keepdim=True)
    corr = (b64 - cb).transpose(-1, -2) @ (a64 - ca)
    rot = _polar_rotation().apply(corr)
    t = cb.squeeze(-2) - (rot @ ca.transpose(-1, -2)).squeeze(-1)
    return rot.to(a.dtype), t.to(a.dtype)


def rotation_axis_angle_torch(rot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit axis (…, 3) and angle (…) of rotations (…, 3, 3), from the skew part 2 sin θ · μ and the trace.

    The axis is well-defined for θ away from 0 and π; callers mask those (the angle is always valid).
    """
    import torch

    skew = torch.stack(
        [rot[..., 2, 1] - rot[..., 1, 2], rot[..., 0, 2] - rot[..., 2, 0], rot[..., 1, 0] - rot[..., 0, 1]], dim=-1
    )
    sin2 = torch.sqrt((skew**2).sum(-1) + 1e-12)  # 2 sin θ, never exactly 0 (finite gradients)
    cos2 = rot.diagonal(dim1=-2, dim2=-1).sum(-1) - 1  # 2 cos θ
    return skew / sin2.unsqueeze(-1), torch.atan2(sin2, cos2)
