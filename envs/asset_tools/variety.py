"""More varied procedural instances of the train categories, as training data for the Transporter
(docs/results.md, "Generalization to unseen categories").

Instance k of a category runs the category's own generator with the id ``VARIETY_FIRST_ID + k`` (a seed no bundled
instance uses), so it has the generator's variety of part counts and layouts (drawer and door columns, one or two
doors, lids...), and then changes the result as a whole, which no bundled instance does:
- proportions: each axis scaled by U(``PROPORTION_RANGE``) (joint positions and prismatic strokes with it; an
  instance with a joint axis off the coordinate axes is scaled uniformly, which keeps its rotation a rotation);
- handles: each handle's longest side scaled by U(``HANDLE_RANGE``) about its centre, or the handles of a part
  removed with probability ``NO_HANDLE_PROB``;
- thickness: each thin plate (a side under ``PLATE``) thinned by U(``THIN_RANGE``) about its centre (never
  thickened: a thicker door would start inside its frame);
- joint ranges: each revolute range shortened by U(``REVOLUTE_RANGE``).

The CLI writes them in UMPNet's layout ``OUT/<Category>/v<k>/``, checks every one with ``envs.asset_tools.validate``
(a failing one is removed and listed), and ``transporter.make_dataset --asset-root OUT`` renders them (its
user-tree split gives the ``train`` split 7 in 10 of them)::

    articulated-goal-variety --out data/assets/variety --instances-per-category 30
"""

from __future__ import annotations

import json
import logging
import shutil
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import trimesh
from articulated_goal.common.cli import command_parser, old_spelling, parse_list, positive_int
from articulated_goal.common.progress import progress
from articulated_goal.envs.asset_tools.validate import validate_instance
from articulated_goal.envs.assets.loader import read_instance
from articulated_goal.envs.assets.procedural import ASSET_VERSION, build_spec
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec
from articulated_goal.envs.categories import TRAIN_CATEGORIES, check_categories
from articulated_goal.envs.scene import ArticulatedScene

logger = logging.getLogger(__name__)

VARIETY_FIRST_ID = 10_000  # bundled ids are < 100 (envs.categories); these never coincide with them
PROPORTION_RANGE = (0.75, 1.3)
HANDLE_RANGE = (0.6, 1.6)
NO_HANDLE_PROB = 0.15
PLATE = 0.05  # m: a box side below this is a plate's thickness
THIN_RANGE = (0.6, 1.0)
REVOLUTE_RANGE = (0.8, 1.0)


def variety_seed(category: str, k: int) -> int:
    return zlib.crc32(f"variety/{category}/{int(k)}".encode())


def _aligned(axis: np.ndarray) -> bool:
    return int(np.sum(np.abs(axis) > 1e-9)) == 1


def _scale_about_centre(mesh: trimesh.Trimesh, factors: np.ndarray) -> None:
    centre = mesh.bounding_box.centroid
    tf = np.diag([*factors, 1.0])
    tf[:3, 3] = centre - factors * centre
    mesh.apply_transform(tf)


def vary(spec: ArticulationSpec, rng: np.random.Generator) -> ArticulationSpec:
    """Change ``spec`` in place as the module docstring says; returns it."""
    movable = [spec.links[name] for name in spec.movable_links()]
    factors = rng.uniform(*PROPORTION_RANGE, 3)
    if not all(_aligned(link.axis) for link in movable):
        factors = np.full(3, float(np.mean(factors)))
    whole = np.diag([*factors, 1.0])
    for link in spec.links.values():
        link.origin = link.origin * factors
        for prim in link.primitives:
            prim.mesh.apply_transform(whole)
        if link.joint_type == "prismatic":
            stretch = float(np.linalg.norm(link.axis * factors))
            link.axis = link.axis * factors / stretch
            link.lower, link.upper = link.lower * stretch, link.upper * stretch
        elif link.joint_type == "revolute":
            link.upper = link.lower + (link.upper - link.lower) * rng.uniform(*REVOLUTE_RANGE)
    for link in spec.links.values():
        handles = [p for p in link.primitives if p.role == "handle"]
        if handles and link.joint_type != "fixed" and rng.random() < NO_HANDLE_PROB:
            link.primitives = [p for p in link.primitives if p.role != "handle"]
            handles = []
        for prim in link.primitives:
            extent = prim.mesh.bounding_box.extents
            if prim.role == "handle":
                f = np.ones(3)
                f[int(np.argmax(extent))] = rng.uniform(*HANDLE_RANGE)
                _scale_about_centre(prim.mesh, f)
            elif extent.min() < PLATE:
                f = np.ones(3)
                f[int(np.argmin(extent))] = rng.uniform(*THIN_RANGE)
                _scale_about_centre(prim.mesh, f)
    return spec


def varied_spec(category: str, k: int) -> ArticulationSpec:
    """Varied instance ``k`` of train category ``category`` (deterministic in both)."""
    check_categories([category], TRAIN_CATEGORIES, "varied instances (train categories only)")
    return vary(build_spec(category, VARIETY_FIRST_ID + int(k)), np.random.default_rng(variety_seed(category, k)))


def write_varied(category: str, k: int, out: str | Path) -> Path:
    """Write varied instance ``k`` to ``out/<category>/v<k>`` (if not there yet); returns the folder."""
    folder = Path(out) / category / f"v{int(k)}"
    if not (folder / "mobility.urdf").exists():
        varied_spec(category, k).write(
            folder,
            {
                "seed": variety_seed(category, k),
                "instance": f"v{int(k)}",
                "asset_version": ASSET_VERSION,
                "variety": True,
            },
        )
    return folder


def main(argv: list[str] | None = None) -> int:
    p = command_parser(__doc__, "articulated-goal-variety")
    p.add_argument("--out", required=True, help="asset tree to write (OUT/<Category>/v<k>/)")
    p.add_argument(
        "--instances-per-category",
        dest="per_category",
        metavar="N",
        type=positive_int,
        default=30,
        help="instances per category (default: %(default)s)",
    )
    old_spelling(p, "--instances-per-category", "--per-category")
    p.add_argument("--categories", type=parse_list, help="comma-separated train categories (default: all ten)")
    args = p.parse_args(argv)
    try:
        categories = check_categories(
            args.categories or list(TRAIN_CATEGORIES), TRAIN_CATEGORIES, "varied instances (train categories only)"
        )
    except ValueError as exc:
        sys.exit(f"variety: {exc}")
    out = Path(args.out)
    scene = ArticulatedScene(lights=False)
    failed, checked, t0 = [], 0, time.perf_counter()
    reports = out / "validation.jsonl"
    out.mkdir(parents=True, exist_ok=True)
    with reports.open("a") as log:
        for category in categories:
            for k in progress(range(args.per_category), desc=category, unit="inst", dynamic_ncols=True):
                folder = write_varied(category, k, out)
                if (folder / ".valid").exists():
                    continue
                report = validate_instance(read_instance(folder, category), scene=scene)
                checked += 1
                log.write(report.to_json() + "\n")
                if report.ok:
                    (folder / ".valid").touch()
                else:
                    failed.append(f"{category}/v{k}: {'; '.join(report.problems)}")
                    shutil.rmtree(folder)
    logger.info(
        f"{checked} instances validated in {time.perf_counter() - t0:.0f} s; {len(failed)} failed and were "
        f"removed{':' if failed else ''}"
    )
    for line in failed:
        logger.info(f"  {line}")
    logger.info(json.dumps({"out": str(out), "categories": categories, "per_category": args.per_category}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
