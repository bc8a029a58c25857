"""Render a contact sheet (one row per category, a few instances each) so a person can check the assets by eye.

The benchmark's observations are point clouds, which make it hard to see whether an asset is plausible: a door
opening into its body, a part detached from its hinge, a container that is not hollow. This command renders each
instance in colour with every movable joint opened to 75 % of its range, seen from a 3/4 front view framed to the
object, and labels each tile with the category, the instance id and the object's size (its bounding box, opened).
Set ``ARTICULATED_GOAL_ASSETS`` to an empty folder to regenerate the bundled assets instead of reusing the cache.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

import numpy as np
import sapien
from articulated_goal.common.cli import command_parser, old_spelling, positive_int
from articulated_goal.common.progress import progress
from articulated_goal.envs.assets.loader import AssetInstance, list_instances
from articulated_goal.envs.cameras import look_at_pose
from articulated_goal.envs.categories import ALL_CATEGORIES, SPLITS, TRAIN_CATEGORIES, evaluation_split
from articulated_goal.envs.scene import ArticulatedScene
from PIL import Image, ImageDraw, ImageFont

logger = logging.getLogger(__name__)

OPEN_FRACTION = 0.75
VIEW_DIRECTION = np.array([1.2, -1.8, 1.05])  # eye minus target of the default 3/4 front view
FOVY_DEG = 40.0


def pick_instances(asset_root: str | None, category: str, split: str, k: int) -> list[AssetInstance]:
    splits = ("train", "val", "test_seen") if category in TRAIN_CATEGORIES else (evaluation_split(category),)
    chosen = [evaluation_split(category)] if split == "default" else list(splits) if split == "all" else [split]
    out: list[AssetInstance] = []
    for s in chosen:
        out += list_instances(asset_root, s, [category])
    if split == "all" and len(out) > k:  # spread the picks over the whole range of ids
        out = [out[i] for i in np.linspace(0, len(out) - 1, k).round().astype(int)]
    return out[:k]


def render_tile(
    scene: ArticulatedScene, camera: sapien.render.RenderCameraComponent, inst: AssetInstance, size: tuple[int, int]
) -> Image.Image:
    """Load ``inst``, open its movable joints, frame it and return the labelled RGB render."""
    obj = scene.load(inst, yaw=0.0)
    qpos = np.clip(np.zeros(len(obj.limits)), obj.limits[:, 0], obj.limits[:, 1])
    lo, hi = obj.limits[obj.movable_joints, 0], obj.limits[obj.movable_joints, 1]
    qpos[obj.movable_joints] = lo + OPEN_FRACTION * (hi - lo)
    scene.set_qpos(qpos)
    box_lo, box_hi = scene.object_aabb()
    target, radius = (box_lo + box_hi) / 2, np.linalg.norm(box_hi - box_lo) / 2
    w, h = size
    half_fov = min(np.deg2rad(FOVY_DEG) / 2, np.arctan(np.tan(np.deg2rad(FOVY_DEG) / 2) * w / h))
    eye = target + VIEW_DIRECTION / np.linalg.norm(VIEW_DIRECTION) * radius / np.sin(half_fov) * 1.15
    camera.entity.set_pose(look_at_pose(eye, target))
    scene.scene.update_render()
    camera.take_picture()
    rgb = (np.clip(camera.get_picture("Color")[..., :3], 0, 1) * 255).astype(np.uint8)
    tile = Image.fromarray(rgb)
    dims = "x".join(f"{v:.2f}" for v in box_hi - box_lo)
    _label(tile, f"{inst.category} #{inst.instance}\n{dims} m, {len(obj.movable_joints)} joint(s)")
    return tile


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH such as 320x240, got {text!r}") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"tiles must be at least 16x16, got {text!r}")
    return w, h


def _label(tile: Image.Image, text: str, colour: tuple[int, int, int] = (0, 0, 0)) -> None:
    draw = ImageDraw.Draw(tile)
    font = ImageFont.load_default(size=max(11, tile.height // 18))
    box = draw.multiline_textbbox((4, 3), text, font=font)
    draw.rectangle((box[0] - 2, box[1] - 2, box[2] + 2, box[3] + 2), fill=(255, 255, 255))
    draw.multiline_text((4, 3), text, fill=colour, font=font)


def build_parser() -> argparse.ArgumentParser:
    parser = command_parser(__doc__, "articulated-goal-contact-sheet")
    parser.add_argument("--asset-root", default=None, help="PartNet-Mobility root (default: the bundled assets)")
    parser.add_argument("--categories", default=None, help="comma-separated categories (default: all)")
    parser.add_argument(
        "--instances-per-category",
        dest="per_category",
        metavar="N",
        type=positive_int,
        default=3,
        help="instances (columns) per category (default: %(default)s)",
    )
    old_spelling(parser, "--instances-per-category", "--per-category")
    parser.add_argument(
        "--split",
        default="default",
        choices=("default", "all") + SPLITS,
        help="instances to show; default: the split a benchmark draws each category from (test_seen "
        "for train categories, test_unseen for test categories, val_novel / test_novel for novel "
        "ones); all: spread over every split",
    )
    parser.add_argument("--resolution", default=(320, 240), type=_resolution, help="tile size WxH (default 320x240)")
    parser.add_argument("--out", default="results/contact_sheet.png", help="output PNG")
    parser.add_argument(
        "--readme-out",
        default=None,
        help="also write a small copy (e.g. docs/contact_sheet.png): "
        "the rows in two side-by-side blocks, at most 1400 px wide, 256 colours",
    )
    return parser


def _render_sheet(asset_root: str | None, cats: list[str], split: str, size: tuple[int, int], k: int) -> Image.Image:
    """One row of ``k`` tiles per category; a category or instance that fails to load or render gets a red tile
    saying why instead of stopping the sheet."""
    w, h = size
    scene = ArticulatedScene()
    camera = scene.scene.add_camera("contact_sheet", w, h, float(np.deg2rad(FOVY_DEG)), 0.01, 50.0)
    sheet = Image.new("RGB", (w * k, h * len(cats)), (255, 255, 255))
    with progress(total=len(cats) * k, desc="contact sheet", unit="tile") as bar:
        for row, cat in enumerate(cats):
            error = "no instance"
            try:
                instances = pick_instances(asset_root, cat, split, k)
            except Exception as exc:  # a category's generator may be missing or broken: show it, go on
                instances, error = [], f"FAILED: {exc}"
            for col in range(k):
                tile = Image.new("RGB", (w, h), (255, 235, 235))
                if col >= len(instances):
                    _label(tile, f"{cat}\n{error}"[:160], (160, 0, 0))
                else:
                    try:
                        tile = render_tile(scene, camera, instances[col], (w, h))
                    except Exception as exc:  # show a broken instance, go on
                        _label(tile, f"{cat} #{instances[col].instance}\nFAILED: {exc}"[:200], (160, 0, 0))
                sheet.paste(tile, (col * w, row * h))
                bar.update()
    return sheet


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    start = time.time()
    cats = args.categories.split(",") if args.categories else list(ALL_CATEGORIES)
    bad = [c for c in cats if c not in ALL_CATEGORIES] if args.asset_root is None else []
    if bad:
        parser.error(f"unknown categories {bad}; valid categories: {', '.join(ALL_CATEGORIES)}")
    (w, h), k = args.resolution, max(1, args.per_category)
    sheet = _render_sheet(args.asset_root, cats, args.split, (w, h), k)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(out)
    logger.info(f"wrote {out} ({sheet.width}x{sheet.height})")
    if args.readme_out:
        logger.info(f"wrote {save_small(sheet, len(cats), h, Path(args.readme_out))}")
    logger.info(f"done in {time.time() - start:.1f} s")


def save_small(sheet: Image.Image, rows: int, tile_h: int, path: Path, max_width: int = 1400) -> Path:
    """Re-lay the sheet's rows as two blocks side by side (train | test categories by default) and shrink it."""
    half, gap = (rows + 1) // 2, 16
    small = Image.new("RGB", (2 * sheet.width + gap, half * tile_h), (255, 255, 255))
    small.paste(sheet.crop((0, 0, sheet.width, half * tile_h)), (0, 0))
    small.paste(sheet.crop((0, half * tile_h, sheet.width, rows * tile_h)), (sheet.width + gap, 0))
    if small.width > max_width:
        small = small.resize((max_width, round(small.height * max_width / small.width)), Image.Resampling.LANCZOS)
    path.parent.mkdir(parents=True, exist_ok=True)
    small.quantize(256).save(path, optimize=True)
    return path


if __name__ == "__main__":
    main()
