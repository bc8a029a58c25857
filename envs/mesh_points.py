"""Observation clouds sampled from the object's visual meshes instead of rendered: ``point_source="mesh"``.

A rendered observation (``envs/cameras.py``) rasterizes three 640×480 depth images and fuses their object pixels;
most of an env step is that capture. Here each link's visual meshes (the render shapes SAPIEN built from the URDF,
at the loader's scale) are sampled once per object instance, area-weighted and seeded by (category, instance), and
cached; each observation moves the samples by the link poses and keeps those that the same three camera eyes see
(docs/design.md §3.14):

- **Visibility**: per camera, the samples are splatted into a z-buffer of ``ZBUFFER_RESOLUTION`` (320×240 pixels over
  the cameras' field of view, 1.2 cm per pixel at the rig's 2.8 m), each pixel keeping its nearest sample; a pixel
  no sample of a surface fell in, between two nearer pixels, takes their depth (``fill_holes``), and a sample is seen
  when it lies within ``DEPTH_TOLERANCE`` plus its surface's depth spread across one pixel (its footprint times the
  slope, the slope capped at ``MAX_SLOPE``) of its pixel's depth. At 3 samples per cm² a face-on pixel holds about
  4.4 samples, and some pixels none: without the filling, a block inside a closed cabinet showed 7 points through
  such holes (``tests/test_mesh_points.py``). A surface within one pixel behind a nearer one's silhouette is hidden.
  Against the rendered 640×480 clouds of the same states (the 19 paper categories' first benchmark start states)
  99.2% of the rendered points lie within 1 cm of a mesh point and 98.0% the other way (92.5% at worst, a Table);
  160×120 at 2 per cm² cost half as much but let thin panels seen edge-on show their back faces (a Laptop: a third
  of its points off the render).
- **Density**: a rendered camera sees a surface element dA in dA·cosθ·f²·r/z³ pixels (θ to the surface normal,
  r its distance, z its depth along the view axis): near, face-on surfaces seen by two cameras are denser than far,
  grazing ones. Each sample carries a fixed uniform draw and is kept when that draw is below the sum of this
  weight over the cameras that see it, over ``DENSITY_WEIGHT``; the cloud then follows the rendered one's density
  (up to that clip), and no sample appears twice.
- **Post-processing**: the kept samples make a ``FusedCloud`` (world frame, link index per point) with the ground
  crop of the rendered one (``envs.cameras.above_ground``), so the task samples N points, labels parts and attaches
  the gripper exactly as it does for a rendered cloud.
- **Cost**: the static links' samples (no moving joint above them: about 70% of an object's surface) are projected
  once per object pose, with their z-buffer; each observation projects the moving links' samples into a copy of it.
"""

from __future__ import annotations

import zlib
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import sapien
from articulated_goal.envs.cameras import CAMERA_EYES, NEAR, FusedCloud, above_ground, look_at_pose, vertical_fov
from articulated_goal.envs.scene import LoadedObject

SAMPLE_DENSITY = 30_000.0  # mesh samples per m² of visual surface (3 per cm²: module docstring)
MAX_SAMPLES = 400_000  # per object: bounds the per-observation cost of an object with a huge surface
CACHED_INSTANCES = 16  # instances whose samples a source keeps (32 bytes a sample: 0.5-13 MB each), the latest used
ZBUFFER_RESOLUTION = (320, 240)  # pixels of each camera's z-buffer (the cameras' 4:3 field of view)
DEPTH_TOLERANCE = 0.005  # m: a sample this far behind the nearest one of its pixel is still seen
MAX_SLOPE = 2.0  # tan of the steepest surface angle whose depth spread across a pixel is tolerated (63°)
# A sample is kept with probability sum_c cosθ·r/z³ / DENSITY_WEIGHT over the cameras c that see it: 0.09 is one
# camera's weight of a surface 45° to the view at the rig's distance, 2.83 m.
DENSITY_WEIGHT = 0.09


@dataclass(frozen=True)
class MeshSamples:
    """Surface samples of one object in its links' frames, sorted by link: ``points`` and unit ``normals`` (3, S),
    ``link`` (S,) index into ``LoadedObject.links``, ``draw`` (S,) the fixed uniform draw of the density thinning,
    and ``slices``, the range of samples of each link."""

    points: np.ndarray
    normals: np.ndarray
    link: np.ndarray
    draw: np.ndarray
    slices: tuple[slice, ...]


def link_triangles(link) -> np.ndarray:
    """The triangles (T, 3, 3) of a link's visual shapes in the link's frame, at the scale they render."""
    body = link.entity.find_component_by_type(sapien.render.RenderBodyComponent)
    out = [np.zeros((0, 3, 3))]
    for shape in [] if body is None else body.render_shapes:
        pose = shape.local_pose.to_transformation_matrix()
        scale = np.asarray(shape.get_scale(), dtype=np.float64) if hasattr(shape, "get_scale") else np.ones(3)
        for part in shape.get_parts():
            vertices = np.asarray(part.vertices, dtype=np.float64) * scale
            vertices = vertices @ pose[:3, :3].T + pose[:3, 3]
            out.append(vertices[np.asarray(part.triangles, dtype=np.int64)])
    return np.concatenate(out)


def sample_surface(obj: LoadedObject, density: float = SAMPLE_DENSITY, max_samples: int = MAX_SAMPLES) -> MeshSamples:
    """Area-weighted samples of the object's visual meshes, a function of (category, instance) alone."""
    triangles = [link_triangles(link) for link in obj.links]
    owner = np.concatenate([np.full(len(t), i, dtype=np.int32) for i, t in enumerate(triangles)])
    tri = np.concatenate(triangles)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(cross, axis=1) / 2
    if not len(tri) or area.sum() <= 0:
        raise ValueError(f"{obj.instance.urdf}: the object has no visual surface to sample")
    count = int(np.clip(round(area.sum() * density), 1, max_samples))
    rng = np.random.default_rng(zlib.crc32(f"{obj.instance.category}/{obj.instance.instance}".encode()))
    # The triangles of ``rng.choice(len(tri), size=count, p=area / area.sum())``, sorted (owners ascending: sorted
    # by link), counted per triangle from the same draws: numpy's choice picks for a draw u the number of entries
    # of the normalized cdf at or below u, so triangle i gets the draws in [cdf[i - 1], cdf[i]). One sort of the
    # draws costs a fraction of choice's binary search per sample; repeating each triangle's rows, of gathering them.
    cdf = (area / area.sum()).cumsum()
    cdf /= cdf[-1]
    per_triangle = np.diff(np.searchsorted(np.sort(rng.random(count)), cdf, side="left"), prepend=0)
    a, b = rng.random((2, count, 1))
    root = np.sqrt(a)  # uniform on a triangle: (1 - √a) v0 + √a (1 - b) v1 + √a b v2
    t0, t1, t2 = (np.repeat(tri[:, k], per_triangle, axis=0) for k in range(3))
    points = (1 - root) * t0 + root * (1 - b) * t1 + root * b * t2
    normals = np.repeat(cross / np.maximum(2 * area, 1e-30)[:, None], per_triangle, axis=0)
    link = np.repeat(owner, per_triangle)
    bounds = np.searchsorted(link, np.arange(len(obj.links) + 1))
    return MeshSamples(
        np.ascontiguousarray(points.T, np.float32),
        np.ascontiguousarray(normals.T, np.float32),
        link,
        rng.random(count).astype(np.float32),
        tuple(slice(int(bounds[i]), int(bounds[i + 1])) for i in range(len(obj.links))),
    )


def linear(matrix: np.ndarray, points: np.ndarray, offset: np.ndarray | None = None) -> np.ndarray:
    """``matrix @ points + offset`` for (3, S) rows, row by row: a BLAS product of a 3×3 with a long matrix costs
    up to 20 times more on a busy machine (its threads wait for cores)."""
    out = np.empty_like(points)
    term = np.empty_like(points[0])
    for k in range(3):
        row = out[k]  # ((m0·p0 + m1·p1) + m2·p2) + offset, in place
        np.multiply(points[0], matrix[k, 0], out=row)
        row += np.multiply(points[1], matrix[k, 1], out=term)
        row += np.multiply(points[2], matrix[k, 2], out=term)
        if offset is not None:
            row += offset[k]
    return out


def fill_holes(image: np.ndarray) -> np.ndarray:
    """The z-buffer ``image`` (H, W) with its holes filled: a pixel that none of a surface's samples fell in, but
    whose two opposite neighbours in some direction (across, down, either diagonal) both hold nearer depths, takes
    the farther of those two, so that what lies behind the surface does not show through it. A pixel beside a
    silhouette has a neighbour beyond the silhouette in every direction but along it, so nothing erodes there."""
    padded = np.pad(image, 1, constant_values=np.inf)
    h, w = image.shape

    def shifted(dy: int, dx: int) -> np.ndarray:
        return padded[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]

    out = image.copy()
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        np.minimum(out, np.maximum(shifted(dy, dx), shifted(-dy, -dx)), out=out)
    return out


class MeshPointSource:
    """Fused clouds of the object from its mesh samples, seen from the depth cameras' eyes (the module docstring);
    ``capture(obj)`` stands in for ``DepthCameraRig.capture``. Samples are cached per asset instance."""

    def __init__(
        self,
        camera_resolution: tuple[int, int],
        eyes=CAMERA_EYES,
        zbuffer_resolution: tuple[int, int] = ZBUFFER_RESOLUTION,
    ):
        self.width, self.height = (int(v) for v in zbuffer_resolution)
        fovy = vertical_fov(camera_resolution)  # the cameras' own field of view, whatever their pixel count
        self.focal = self.height / 2 / np.tan(fovy / 2)  # z-buffer pixels per unit of x/z
        # rows: the view axis, image right, image down (SAPIEN's camera frame is x forward, y left, z up)
        self.views = [
            (np.asarray(eye, np.float32), np.stack([m[:3, 0], -m[:3, 1], -m[:3, 2]]).astype(np.float32))
            for eye, m in ((eye, look_at_pose(eye).to_transformation_matrix()) for eye in eyes)
        ]
        self._samples: OrderedDict[tuple, MeshSamples] = OrderedDict()
        self._static_cache: tuple | None = None  # (object and root pose, _StaticSamples) of the latest capture

    def samples(self, obj: LoadedObject) -> MeshSamples:
        """The object's samples (computed on its instance's first use, kept for the ``CACHED_INSTANCES`` latest)."""
        key = _instance_key(obj)
        samples = self._samples.pop(key, None)
        self._samples[key] = samples = sample_surface(obj) if samples is None else samples
        while len(self._samples) > CACHED_INSTANCES:
            self._samples.popitem(last=False)
        return samples

    def world_samples(self, obj: LoadedObject, links: list[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The world positions and unit normals, as (3, S') rows, of the samples of ``links`` (None: all) under
        the links' current poses, in sample order."""
        s = self.samples(obj)
        chosen = range(len(obj.links)) if links is None else links
        points = [np.zeros((3, 0), np.float32)]
        normals = [np.zeros((3, 0), np.float32)]
        for i in chosen:
            pose = obj.links[i].entity_pose.to_transformation_matrix().astype(np.float32)
            points.append(linear(pose[:3, :3], s.points[:, s.slices[i]], pose[:3, 3]))
            normals.append(linear(pose[:3, :3], s.normals[:, s.slices[i]]))
        return np.concatenate(points, axis=1), np.concatenate(normals, axis=1)

    def capture(self, obj: LoadedObject) -> FusedCloud:
        """The samples the cameras see now, thinned to the rendered density, ground-cropped: the static links'
        (no moving joint above them: projected once per object pose, ``_static``), then the moving links'."""
        static = self._static(obj)
        points, normals = self.world_samples(obj, static.moving_links)
        weight_static = np.zeros(len(static.points), dtype=np.float32)
        weight = np.zeros(points.shape[1], dtype=np.float32)
        for (eye, axes), (pixel_s, test_s, w_s, zbuffer_s) in zip(self.views, static.views):
            pixel, z, test, w = self._project(points, normals, eye, axes)
            zbuffer = zbuffer_s.copy()
            np.minimum.at(zbuffer, pixel, z)
            zbuffer[:-1] = fill_holes(zbuffer[:-1].reshape(self.height, self.width)).reshape(-1)
            np.add(weight_static, w_s, out=weight_static, where=test_s <= zbuffer[pixel_s])
            np.add(weight, w, out=weight, where=test <= zbuffer[pixel])
        keep_s = np.flatnonzero(static.threshold < weight_static)  # above the ground: kept in _static
        keep = np.flatnonzero((static.moving_draw * DENSITY_WEIGHT < weight) & above_ground(points.T))
        cloud = np.empty((len(keep_s) + len(keep), 3), dtype=np.float32)
        np.take(static.points, keep_s, axis=0, out=cloud[: len(keep_s)])
        cloud[len(keep_s) :] = points[:, keep].T
        return FusedCloud(cloud, np.concatenate([static.link[keep_s], static.moving_link[keep]]))

    def _static(self, obj: LoadedObject) -> _StaticSamples:
        """The static links' samples in the world and, per camera, their pixels, depth tests, density weights and
        z-buffer, for the object's current root pose (recomputed when it changes: a new episode)."""
        s = self.samples(obj)
        key = (_instance_key(obj), obj.articulation.get_root_pose().to_transformation_matrix().tobytes())
        if self._static_cache is None or self._static_cache[0] != key:
            links = [i for i, part in enumerate(obj.part_of_link) if part < 0]
            moving = [i for i, part in enumerate(obj.part_of_link) if part >= 0]
            points, normals = self.world_samples(obj, links)
            views = []
            for eye, axes in self.views:
                pixel, z, test, w = self._project(points, normals, eye, axes)
                zbuffer = np.full(self.width * self.height + 1, np.inf, dtype=np.float32)
                np.minimum.at(zbuffer, pixel, z)
                views.append((pixel, test, np.where(above_ground(points.T), w, 0), zbuffer))

            def index(of: list[int]) -> np.ndarray:
                return np.concatenate(
                    [np.arange(s.slices[i].start, s.slices[i].stop) for i in of] or [np.zeros(0, np.intp)]
                )

            static, movers = index(links), index(moving)
            self._static_cache = (
                key,
                _StaticSamples(
                    points.T.copy(),
                    s.link[static].astype(np.int32),
                    s.draw[static] * DENSITY_WEIGHT,
                    views,
                    moving,
                    s.link[movers].astype(np.int32),
                    s.draw[movers],
                ),
            )
        return self._static_cache[1]

    def _project(
        self, points: np.ndarray, normals: np.ndarray, eye: np.ndarray, axes: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """One camera's view of world ``points`` and ``normals`` (3, S), from its ``eye`` and ``axes`` (rows: view
        axis, right, down): each sample's z-buffer pixel (a spare one past the image where the camera cannot see
        it), depth, depth less its tolerance (it is seen where that is not behind its pixel's depth), and density
        weight cosθ·r/z³ (0 out of view)."""
        # In place, each operation in the order and precision of the plain one-expression form, which
        # ``tests/test_fast_observations.py`` pins: its temporaries cost a tenth of a capture.
        w, h = self.width, self.height
        cam = linear(axes, points, -(axes @ eye))
        z = cam[0]
        inverse = np.maximum(z, NEAR)
        np.divide(1, inverse, out=inverse)
        col, row = (_pixel_coordinate(cam[k], inverse, self.focal, size) for k, size in ((1, w), (2, h)))
        valid = z > NEAR
        valid &= col.view(np.uintp) < w  # 0 <= col < w: a negative one wraps round to a huge unsigned value
        valid &= row.view(np.uintp) < h
        pixel = row
        pixel *= w
        pixel += col
        pixel[~valid] = w * h
        r = np.einsum("ij,ij->j", cam, cam)
        np.sqrt(r, out=r)
        cos = np.einsum("ij,ij->j", normals, points - eye[:, None])
        np.abs(cos, out=cos)
        cos /= np.maximum(r, NEAR)
        slope = cos * cos  # then min(sqrt(max(1 - cos², 0)) / max(cos, 1e-6), MAX_SLOPE)
        np.subtract(1, slope, out=slope)
        np.maximum(slope, 0, out=slope)
        np.sqrt(slope, out=slope)
        slope /= np.maximum(cos, 1e-6)
        np.minimum(slope, MAX_SLOPE, out=slope)
        test = z / self.focal  # then z - (DEPTH_TOLERANCE + z / focal * slope), in float64
        test *= slope
        test += DEPTH_TOLERANCE
        np.subtract(z, test, out=test)
        weight = cos * r  # then cos * r * inverse³, 0 out of view
        weight *= inverse**3
        weight[~valid] = 0
        return pixel, z, test, weight


def _pixel_coordinate(coordinate: np.ndarray, inverse: np.ndarray, focal: float, size: int) -> np.ndarray:
    """``floor(coordinate * inverse * focal + size / 2)`` as integers: a camera-frame coordinate's z-buffer column
    or row (``inverse`` the reciprocal depth), the product taken in float64 as ``focal`` is."""
    value = coordinate * inverse
    value = value * focal
    value += size / 2
    np.floor(value, out=value)
    return value.astype(np.intp)


def _instance_key(obj: LoadedObject) -> tuple:
    return obj.instance.category, obj.instance.instance, str(obj.instance.folder), obj.instance.scale


@dataclass(frozen=True)
class _StaticSamples:
    """The static links' samples under one root pose: world ``points`` (S', 3), their ``link`` and ``threshold``
    (the density draw times ``DENSITY_WEIGHT``), and per camera (pixel, depth test, density weight, z-buffer of these
    samples alone); and the moving links, with their samples' ``moving_link`` and ``moving_draw`` in the order
    ``world_samples`` gives them."""

    points: np.ndarray
    link: np.ndarray
    threshold: np.ndarray
    views: list
    moving_links: list
    moving_link: np.ndarray
    moving_draw: np.ndarray
