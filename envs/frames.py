"""Video frames people can read: the goal, the step's suction point and drag, and a caption, drawn over a render.

``RecordEpisode`` (``envs/recording.py``) draws every frame of its videos with :func:`annotate_frame`. Frame k of an
episode of T steps is the scene before step k + 1 with that step's drag; frame T is the final state, after the last
step has let the object settle. Over every frame, the goal cloud (``obs["goal_pointcloud"]``) is projected into the
render camera: the pixels it covers are tinted green and its outline drawn in green, so the object shows through and
the gap between it and its goal is visible; the suction point ``p`` is a red dot (a ring when the gripper held
nothing) and the drag an arrow from ``p`` to ``p + u``; a keypoint policy's keypoints, when given, are dots in one
colour per keypoint and their goal positions rings of the same colour. The caption strip under the picture names the
step, the normalized distance and the outcome.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

GOAL_COLOUR = (40, 230, 40)
GOAL_TINT = 0.45  # how much of GOAL_COLOUR a goal pixel takes; the object under it stays readable
DRAG_COLOUR = (235, 20, 20)
CAPTION_TEXT, CAPTION_BACKGROUND = (255, 255, 255), (0, 0, 0)
KEYPOINT_COLOURS = (  # matplotlib's tab10 (tab:red, tab:blue, ...)
    (214, 39, 40),
    (31, 119, 180),
    (44, 160, 44),
    (255, 127, 14),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
    (127, 127, 127),
)


@dataclass
class Drag:
    """A step's action in pixels: the suction point ``p`` and the drag's end ``p + u``, and whether it held."""

    start: np.ndarray
    end: np.ndarray
    attached: bool


def annotate_frame(
    image: np.ndarray,
    goal_pixels: np.ndarray,
    caption: str,
    drag: Drag | None = None,
    keypoints: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """``image`` (H, W, 3) uint8 with the goal region of ``goal_pixels`` (n, 2), the ``drag`` and the ``keypoints``
    (pixels of the current and the goal keypoints, row i a pair) drawn over it, and ``caption`` in a strip below:
    (H + strip, W, 3) uint8. Pixel coordinates are ``envs.cameras.world_to_pixel``'s."""
    from PIL import Image, ImageDraw, ImageFilter

    width = image.shape[1]
    scale = max(1, round(width / 320))  # line widths and dot sizes that stay visible at 640x480, UMPNet's size
    region = goal_region(goal_pixels, image.shape[:2], scale)
    inner = np.asarray(Image.fromarray(region).filter(ImageFilter.MinFilter(2 * scale + 1))) > 0
    picture = image.astype(np.float64)
    picture[region > 0] = (1 - GOAL_TINT) * picture[region > 0] + GOAL_TINT * np.array(GOAL_COLOUR)
    picture[(region > 0) & ~inner] = GOAL_COLOUR
    canvas = Image.fromarray(np.round(picture).astype(np.uint8))
    draw = ImageDraw.Draw(canvas)
    if keypoints is not None:
        for i, (cur, goal) in enumerate(zip(*keypoints)):
            colour = KEYPOINT_COLOURS[i % len(KEYPOINT_COLOURS)]
            _dot(draw, cur, 2 * scale, colour)
            _dot(draw, goal, 2 * scale, None, outline=colour, width=scale)
    if drag is not None:
        _arrow(draw, drag.start, drag.end, 2 * scale, DRAG_COLOUR)
        _dot(draw, drag.start, 3 * scale, DRAG_COLOUR if drag.attached else None, outline=DRAG_COLOUR, width=scale)
    return np.concatenate([np.asarray(canvas), _caption_strip(caption, width)])


def goal_region(goal_pixels: np.ndarray, shape: tuple[int, int], scale: int = 1) -> np.ndarray:
    """(H, W) uint8 mask of the goal's silhouette: 255 on the pixels the goal points ``goal_pixels`` (n, 2) fall in,
    grown by ``scale`` pixels and closed (a sampled cloud leaves gaps between its points), 0 elsewhere."""
    from PIL import Image, ImageFilter

    height, width = shape
    cols, rows = np.floor(np.asarray(goal_pixels, dtype=np.float64).reshape(-1, 2)).T.astype(np.int64)
    inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    mask = np.zeros((height, width), dtype=np.uint8)
    mask[rows[inside], cols[inside]] = 255
    closing = 4 * scale + 1
    image = Image.fromarray(mask).filter(ImageFilter.MaxFilter(2 * scale + 1))
    return np.asarray(image.filter(ImageFilter.MaxFilter(closing)).filter(ImageFilter.MinFilter(closing)))


def _dot(draw, centre, radius: float, fill, outline=None, width: int = 1) -> None:
    x, y = (float(v) for v in centre)
    draw.ellipse((x - radius, y - radius, x + radius, y + radius), fill=fill, outline=outline, width=width)


def _arrow(draw, start, end, width: int, colour) -> None:
    """A line from ``start`` to ``end`` with a head at ``end`` (nothing for a drag shorter than a pixel)."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    along = end - start
    length = float(np.linalg.norm(along))
    if not np.isfinite(length) or length < 1:
        return
    draw.line((*start, *end), fill=colour, width=width)
    unit, normal = along / length, np.array([-along[1], along[0]]) / length
    head = min(4.0 * width, length / 2)
    base = end - head * unit
    draw.polygon([tuple(end), tuple(base + 0.6 * head * normal), tuple(base - 0.6 * head * normal)], fill=colour)


def _caption_strip(caption: str, width: int) -> np.ndarray:
    """(h, width, 3) uint8, h a function of the width alone (every frame of a video the same size): ``caption`` in
    white on black, in a font of 1/32 of the width (at least 10 px), smaller if that is what fits the width."""
    from PIL import Image, ImageDraw

    nominal = max(10, width // 32)
    size = nominal
    while size > 6 and _font(size).getlength(caption) > width - 4:
        size -= 1
    strip = Image.new("RGB", (width, int(1.5 * nominal) + 2), CAPTION_BACKGROUND)
    ImageDraw.Draw(strip).text((2, 1 + (nominal - size) // 2), caption, fill=CAPTION_TEXT, font=_font(size))
    return np.asarray(strip)


@cache
def _font(size: int):
    from PIL import ImageFont

    return ImageFont.load_default(size=size)
