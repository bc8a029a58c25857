"""Check that articulated-object instances are physically valid (docs/design.md §3.3), as a function and as a CLI.

An instance is valid when
(a) it loads in SAPIEN through :class:`envs.scene.ArticulatedScene` (the env's own physics settings);
(b) it rests still with zero action: from a seeded random in-range ``qpos`` and from the lower limits,
    ``rest_seconds`` of simulation move no joint by more than 1% of its range;
(c) every movable joint can traverse its full range: a PD position drive on that joint (the other joints held where
    they are) brings it from its lower limit to within 2% of the range of its upper limit, and back, each within
    ``DRIVE_SECONDS`` of simulated time;
(d) it has at least one movable joint;
(e) it renders through the env's three cameras (``envs.cameras``, at the env's default resolution) and they see at
    least ``MIN_VISIBLE_POINTS`` points of it, and some of every part a movable joint moves. A mesh whose material
    names a missing texture is loaded untextured (``envs.assets.loader``); the report lists it under ``untextured``.

A bad instance never raises: loader errors (``ValueError``/``FileNotFoundError`` naming the file) and SAPIEN errors
become a failed :class:`ValidationReport` carrying the message.

CLI::

    articulated-goal-validate                         # every bundled procedural instance, all splits
    articulated-goal-validate --asset-root ~/partnet  # a user's PartNet-Mobility tree (raw or UMPNet layout)
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
import weakref
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from articulated_goal.common.cli import command_parser, positive_int
from articulated_goal.envs.assets.loader import MIN_RANGE, AssetInstance, _check_urdf
from articulated_goal.envs.cameras import DEFAULT_CAMERA_RESOLUTION, DepthCameraRig
from articulated_goal.envs.scene import (
    JOINT_DAMPING_PRISMATIC,
    JOINT_DAMPING_REVOLUTE,
    SIM_TIMESTEP,
    ArticulatedScene,
    LoadedObject,
)

logger = logging.getLogger(__name__)

REST_DRIFT_TOLERANCE = 0.01  # fraction of a joint's range it may drift at rest
REACH_TOLERANCE = 0.02  # fraction of a joint's range within which a driven joint must reach each limit
DRIVE_SECONDS = 3.0  # simulated time allowed per stroke (lower -> upper, upper -> lower)
# PD drive in acceleration mode (independent of the links' masses): critically damped, natural frequency ~32 rad/s,
# so a stroke settles to 2% in about 0.2 s of simulated time.
DRIVE_STIFFNESS = 1000.0
DRIVE_DAMPING = 2.0 * math.sqrt(DRIVE_STIFFNESS)
_CHECK_EVERY = 6  # simulation steps between convergence checks while driving
_UNBOUNDED_SCALE = {"revolute": 2.0 * math.pi, "prismatic": 1.0}  # drift scale of joints without finite limits
MIN_VISIBLE_POINTS = 500  # fused object points at 640x480 (a fully visible object gives tens of thousands)
_rigs: weakref.WeakKeyDictionary[ArticulatedScene, DepthCameraRig] = weakref.WeakKeyDictionary()


@dataclass
class ValidationReport:
    """The outcome of :func:`validate_instance` for one instance (JSON-serializable through :meth:`to_json`)."""

    category: str
    instance: str
    path: str
    source: str
    ok: bool = False
    problems: list[str] = field(default_factory=list)
    num_joints: int = 0  # active (revolute/prismatic) joints
    movable_joints: list[int] = field(default_factory=list)  # indices among the active joints
    joint_ranges: list[float] = field(default_factory=list)  # per active joint, upper - lower (rad or m)
    rest_drift: list[float] = field(default_factory=list)  # per active joint, max |drift| / range at rest
    reach: list[float] = field(default_factory=list)  # per movable joint, min fraction of range covered per stroke
    reach_seconds: list[float] = field(default_factory=list)  # per movable joint, sim time for the slower stroke
    # to come (and stay) within the tolerance of its limit
    visible_points: int = 0  # fused object points the env's cameras see at rest
    untextured: list[str] = field(default_factory=list)  # missing textures: those meshes load untextured
    seconds: float = 0.0  # wall time of the validation

    @property
    def max_rest_drift(self) -> float:
        return max(self.rest_drift, default=0.0)

    @property
    def min_reach(self) -> float:
        return min(self.reach, default=0.0)

    def to_json(self) -> str:
        d = asdict(self)
        d["max_rest_drift"] = self.max_rest_drift
        d["min_reach"] = self.min_reach
        return json.dumps(d)


def validate_instance(
    instance: AssetInstance, rest_seconds: float = 2.0, scene: ArticulatedScene | None = None
) -> ValidationReport:
    """Validate one instance; never raises for a bad instance. Pass ``scene`` to reuse one across instances (the
    instance is loaded into it and unloaded again)."""
    t0 = time.perf_counter()
    report = ValidationReport(instance.category, str(instance.instance), str(instance.folder), instance.source)
    try:
        if scene is None:
            scene = ArticulatedScene(lights=False)
        try:
            # the loader's checks name the file and the problem; SAPIEN's are terse
            report.untextured = [problem for _, problem in _check_urdf(instance.urdf)[1]]
            obj = scene.load(instance, yaw=0.0)  # (a), and (d): load refuses an object without a movable joint
        except (ValueError, FileNotFoundError, RuntimeError) as exc:
            report.problems.append(f"load: {exc}")
            return report
        try:
            if _render_check(scene, obj, report):  # (e) first: it sees the object as loaded, at rest
                validate_loaded(scene, obj, rest_seconds, report)
        finally:
            scene.unload()
    except Exception as exc:  # a SAPIEN/PhysX error mid-check: report it, never raise
        report.problems.append(f"simulation: {type(exc).__name__}: {exc}")
    finally:
        report.ok = not report.problems
        report.seconds = time.perf_counter() - t0
    return report


def _render_check(scene: ArticulatedScene, obj: LoadedObject, report: ValidationReport) -> bool:
    """(e): render the object once through the env's cameras; False (with the problem reported) when rendering
    fails or too little of the object is visible."""
    if scene not in _rigs:
        _rigs[scene] = DepthCameraRig(scene.scene, DEFAULT_CAMERA_RESOLUTION)
    try:
        cloud = _rigs[scene].capture(obj.link_index_of_entity)
    except RuntimeError as exc:  # SAPIEN's renderer: an unreadable texture or mesh, a lost device
        report.problems.append(f"render: the env's cameras failed to render it ({exc})")
        return False
    report.visible_points = len(cloud.points)
    if report.visible_points < MIN_VISIBLE_POINTS:
        report.problems.append(
            f"render: the env's cameras see {report.visible_points} points of the object "
            f"(needs {MIN_VISIBLE_POINTS}; is it outside their view, or without visual meshes?)"
        )
        return False
    unseen = _unseen_parts(obj, cloud.link_index)
    if unseen:  # a part may hide inside the object at rest (a dishwasher's rack): look again with it opened
        rest = scene.qpos()
        for end in (1, 0):  # every joint at its upper, then its lower limit, where finite
            scene.set_qpos(np.where(np.isfinite(obj.limits[:, end]), obj.limits[:, end], rest))
            seen = _rigs[scene].capture(obj.link_index_of_entity).link_index
            unseen = [i for i in unseen if i in _unseen_parts(obj, seen)]
        scene.set_qpos(rest)
    joints = obj.articulation.get_active_joints()
    for i in unseen:  # a target part nobody sees: no policy could find what it must move
        link = obj.links[obj.link_of_joint[i]].name
        report.problems.append(
            f"render: the env's cameras see no point of link {link!r}, which joint {i} "
            f"({joints[i].name}) moves, at rest or with every joint at a limit (has it no visual "
            f"mesh?)"
        )
    return True


def _unseen_parts(obj: LoadedObject, link_index: np.ndarray) -> list[int]:
    """The movable joints none of whose moving links (the joint's child and what it carries) has a point among the
    points labelled ``link_index``."""
    labelled = set(np.unique(link_index).tolist())
    return [i for i in obj.movable_joints if not any(obj.moves_with(k, obj.link_of_joint[i]) for k in labelled)]


def validate_loaded(
    scene: ArticulatedScene, obj: LoadedObject, rest_seconds: float = 2.0, report: ValidationReport | None = None
) -> ValidationReport:
    """Run checks (b)-(d) on the object loaded in ``scene``; it stays loaded, with the env's damping-only joint
    drives restored (its qpos is left wherever the last check put it). Errors propagate."""
    inst = obj.instance
    if report is None:
        report = ValidationReport(inst.category, str(inst.instance), str(inst.folder), inst.source)
    _check(scene, obj, inst, rest_seconds, report)
    report.ok = not report.problems
    return report


def _check(
    scene: ArticulatedScene, obj: LoadedObject, instance: AssetInstance, rest_seconds: float, report: ValidationReport
) -> None:
    joints = obj.articulation.get_active_joints()
    lo, finite, ranges = _limits(obj)
    report.num_joints = len(joints)
    report.joint_ranges = [float(r) for r in ranges]
    report.movable_joints = [int(i) for i in obj.movable_joints]
    if not obj.movable_joints:  # (d); ArticulatedScene.load already refuses this, kept for safety
        report.problems.append("no movable joint")
        return
    if not _check_rest(scene, obj, instance, rest_seconds, report):
        return
    # (c) drive every movable joint across its range (lower -> upper, then upper -> lower).
    try:
        for i in obj.movable_joints:
            if not _check_drive(scene, joints, i, np.where(finite, lo, 0.0), obj.limits[i], ranges[i], report):
                return
    finally:
        _restore_damping(obj, joints)


def _limits(obj: LoadedObject) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lower limits, whether both limits are finite, ranges: inf where a limit is not) of ``obj``'s joints."""
    lo, hi = obj.limits[:, 0], obj.limits[:, 1]
    finite = np.isfinite(lo) & np.isfinite(hi)
    return lo, finite, np.where(finite, hi - lo, np.inf)


def _check_rest(
    scene: ArticulatedScene, obj: LoadedObject, instance: AssetInstance, rest_seconds: float, report: ValidationReport
) -> bool:
    """(b) rest with zero action, from a seeded random in-range qpos and from the lower limits: each joint's drift
    into ``report``; False (the problem reported) where the qpos became NaN/inf."""
    joints = obj.articulation.get_active_joints()
    lo, finite, ranges = _limits(obj)
    # Drift is measured relative to the joint's range; unbounded joints use a full turn (or 1 m), degenerate
    # (zero-range) joints the smallest range the loader treats as movable.
    scale = np.array(
        [_UNBOUNDED_SCALE[k] if not f else max(r, MIN_RANGE[k]) for k, f, r in zip(obj.joint_types, finite, ranges)]
    )
    rng = np.random.default_rng(zlib.crc32(f"{instance.category}/{instance.instance}".encode()))
    q_random = np.where(finite, lo + rng.uniform(0.0, 1.0, len(joints)) * np.where(finite, ranges, 0.0), 0.0)
    q_lower = np.where(finite, lo, 0.0)
    n_rest = max(1, round(rest_seconds / SIM_TIMESTEP))
    drift = np.zeros(len(joints))
    for start in (q_random, q_lower):
        scene.set_qpos(start)
        scene.step(n_rest)
        q = scene.qpos()
        if not np.all(np.isfinite(q)):
            report.problems.append("rest: qpos became NaN/inf")
            return False
        drift = np.maximum(drift, np.abs(q - start) / scale)
    report.rest_drift = [float(d) for d in drift]
    for i in np.flatnonzero(drift > REST_DRIFT_TOLERANCE):
        report.problems.append(
            f"rest: joint {i} ({joints[i].name}) drifted {drift[i]:.1%} of its range in "
            f"{rest_seconds:g} s with zero action (limit {REST_DRIFT_TOLERANCE:.0%})"
        )
    return True


def _check_drive(
    scene: ArticulatedScene,
    joints: list,
    i: int,
    base: np.ndarray,
    limits: np.ndarray,
    joint_range: float,
    report: ValidationReport,
) -> bool:
    """Joint ``i`` driven from ``base`` (every joint held at its lower limit) to its upper limit and back
    (``limits``, its range ``joint_range``): its reach and time into ``report``; False (the problem reported) where
    its qpos became NaN/inf."""
    lo, hi = limits
    for k, j in enumerate(joints):  # hold every joint at its start value, the target joint included
        j.set_drive_properties(DRIVE_STIFFNESS, DRIVE_DAMPING, mode="acceleration")
        j.set_drive_target(float(base[k]))
        j.set_drive_velocity_target(0.0)
    scene.set_qpos(base)
    covered, seconds = [], []
    for target, other in ((hi, lo), (lo, hi)):
        joints[i].set_drive_target(float(target))
        q_i, steps, reached_at = _settle(scene, i, target, joint_range)
        if not math.isfinite(q_i):
            report.problems.append(f"drive: joint {i} ({joints[i].name}) qpos became NaN/inf")
            return False
        covered.append(abs(q_i - other) / joint_range)
        seconds.append((reached_at if reached_at is not None else steps) * SIM_TIMESTEP)
        if abs(q_i - target) > REACH_TOLERANCE * joint_range:
            report.problems.append(
                f"drive: joint {i} ({joints[i].name}) driven toward {target:.4g} stopped at {q_i:.4g} "
                f"after {DRIVE_SECONDS:g} s (range {lo:.4g}..{hi:.4g}, needs within "
                f"{REACH_TOLERANCE:.0%})"
            )
    report.reach.append(float(min(covered)))
    report.reach_seconds.append(float(max(seconds)))
    return True


def _settle(scene: ArticulatedScene, i: int, target: float, joint_range: float) -> tuple[float, int, int | None]:
    """(joint ``i``'s final qpos, the steps taken, the step from which it stayed within the tolerance or None),
    stepping until it settles near ``target`` (a tenth of the tolerance) or DRIVE_SECONDS pass. Pass/fail is the
    tolerance on the final value (a transient overshoot, e.g. from a coaxial joint's inertial coupling, does not
    count as reaching); the extra settling only makes ``reach`` informative."""
    max_steps = round(DRIVE_SECONDS / SIM_TIMESTEP)
    steps, q_i, reached_at = 0, float(scene.qpos()[i]), None
    while abs(q_i - target) > 0.1 * REACH_TOLERANCE * joint_range and steps < max_steps:
        scene.step(_CHECK_EVERY)
        steps += _CHECK_EVERY
        q_i = float(scene.qpos()[i])
        if abs(q_i - target) > REACH_TOLERANCE * joint_range:
            reached_at = None
        elif reached_at is None:
            reached_at = steps
        if not math.isfinite(q_i):
            break
    return q_i, steps, reached_at


def _restore_damping(obj: LoadedObject, joints) -> None:
    """Back to the env's damping-only drive (envs/scene.py): no stiffness, viscous damping per joint type."""
    for kind, j in zip(obj.joint_types, joints):
        j.set_drive_properties(0.0, JOINT_DAMPING_PRISMATIC if kind == "prismatic" else JOINT_DAMPING_REVOLUTE)
        j.set_drive_target(0.0)
        j.set_drive_velocity_target(0.0)


# ---------------------------------------------------------------------------------------------------- CLI
def _collect(
    asset_root: str | None, splits: Sequence[str], categories: Sequence[str] | None, limit: int | None
) -> tuple[list[tuple[str | None, AssetInstance]], list[ValidationReport]]:
    """Instances to validate (with their split), and failed reports for folders that could not even be read."""
    from articulated_goal.envs.assets.loader import split_of_user_category, user_split
    from articulated_goal.envs.categories import categories_for_split, procedural_instance_ids

    out: list[tuple[str | None, AssetInstance]] = []
    unreadable: list[ValidationReport] = []
    if asset_root is None:
        from articulated_goal.envs.assets.loader import read_instance
        from articulated_goal.envs.assets.procedural import ensure_instance

        for split in splits:
            cats = [c for c in categories_for_split(split) if categories is None or c in categories]
            for c in cats:
                ids = procedural_instance_ids(c, split)
                for i in ids[:limit] if limit else ids:
                    try:
                        out.append((split, read_instance(ensure_instance(c, i))))
                    except Exception as exc:  # a generator bug must not stop the sweep
                        unreadable.append(
                            ValidationReport(
                                c, str(i), "", "procedural", problems=[f"generate: {type(exc).__name__}: {exc}"]
                            )
                        )
        return out, unreadable
    by_cat = _scan_tolerant(Path(asset_root), unreadable)
    for split in splits:
        for c in sorted(by_cat):
            if (categories is None or c in categories) and split_of_user_category(c, split):
                insts = user_split(by_cat[c], c, split)
                out += [(split, inst) for inst in (insts[:limit] if limit else insts)]
    return out, unreadable


def _scan_tolerant(root: Path, unreadable: list[ValidationReport]) -> dict[str, list[AssetInstance]]:
    """Like ``loader.scan_root`` but a broken instance becomes a failed report instead of aborting the scan."""
    from articulated_goal.envs.assets.loader import read_instance, scan_root

    try:
        return scan_root(root)
    except FileNotFoundError:
        if not root.expanduser().is_dir():
            raise
    except Exception:  # any bad instance: found again below, and reported
        pass
    root = root.expanduser()
    found: dict[str, list[AssetInstance]] = {}
    for child in sorted(root.iterdir(), key=lambda p: p.name):
        if not child.is_dir():
            continue
        folders = (
            [(child, None)]
            if (child / "mobility.urdf").exists()
            else [
                (sub, child.name)
                for sub in sorted(child.iterdir(), key=lambda p: p.name)
                if (sub / "mobility.urdf").exists()
            ]
        )
        for folder, cat in folders:
            try:
                inst = read_instance(folder, category=cat)
                found.setdefault(inst.category, []).append(inst)
            except (ValueError, FileNotFoundError) as exc:
                unreadable.append(
                    ValidationReport(
                        cat or "?", folder.name, str(folder), "partnet-mobility", problems=[f"load: {exc}"]
                    )
                )
            except Exception as exc:  # a file the loader's checks miss: still a failed instance, never a crash
                unreadable.append(
                    ValidationReport(
                        cat or "?",
                        folder.name,
                        str(folder),
                        "partnet-mobility",
                        problems=[f"load: {folder}: {type(exc).__name__}: {exc}"],
                    )
                )
    if not found and not unreadable:
        raise FileNotFoundError(f"asset_root {root}: no <id>/mobility.urdf or <Category>/<id>/mobility.urdf found")
    return found


def build_parser() -> argparse.ArgumentParser:
    from articulated_goal.envs.categories import SPLITS

    parser = command_parser(__doc__, "articulated-goal-validate")
    parser.add_argument(
        "--asset-root",
        default=None,
        help="a PartNet-Mobility tree (raw <id>/mobility.urdf + meta.json, or UMPNet's "
        "<Category>/<id>/ layout); default: the bundled procedural assets",
    )
    parser.add_argument(
        "--split", nargs="+", choices=SPLITS, default=list(SPLITS), help="splits to validate (default: all)"
    )
    parser.add_argument("--categories", default=None, help="comma-separated categories (default: all)")
    parser.add_argument(
        "--limit-per-category",
        type=positive_int,
        default=None,
        metavar="K",
        help="validate at most K instances per category and split",
    )
    parser.add_argument(
        "--rest-seconds", type=float, default=2.0, help="simulated seconds of the zero-action rest check (default: 2)"
    )
    parser.add_argument(
        "--out",
        default="results/validation.jsonl",
        help="JSON-lines report, one line per instance (default: results/validation.jsonl)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _parse_categories(parser: argparse.ArgumentParser, args: argparse.Namespace) -> list[str] | None:
    """--categories as a list (None: all); without --asset-root every name must be a known category."""
    categories = [c.strip() for c in args.categories.split(",") if c.strip()] if args.categories else None
    if categories is not None and args.asset_root is None:
        from articulated_goal.envs.categories import ALL_CATEGORIES

        bad = [c for c in categories if c not in ALL_CATEGORIES]
        if bad:
            parser.error(f"unknown categories {bad}; valid: {', '.join(ALL_CATEGORIES)}")
    return categories


def _validate_all(
    todo: list[tuple[str | None, AssetInstance]],
    reports: list[ValidationReport],
    out: Path,
    rest_seconds: float,
    no_progress: bool,
) -> None:
    """Validates each instance in one shared scene, appending to ``reports`` and writing one JSON line each to
    ``out`` as it finishes (the unreadable folders already in ``reports`` first, with no split)."""
    from articulated_goal.common.progress import progress

    with out.open("w") as fh:
        for r in reports:  # folders that could not be read at all
            fh.write(json.dumps({"split": None, **json.loads(r.to_json())}) + "\n")
        bar = progress(total=len(todo), unit="inst", disable=no_progress, dynamic_ncols=True)
        scene = ArticulatedScene(lights=False)
        for split, inst in todo:
            bar.set_postfix_str(f"{inst.category}/{inst.instance}", refresh=False)
            r = validate_instance(inst, rest_seconds, scene=scene)
            reports.append(r)
            fh.write(json.dumps({"split": split, **json.loads(r.to_json())}) + "\n")
            fh.flush()
            if not r.ok:
                bar.write(f"FAIL {r.category}/{r.instance}: {'; '.join(r.problems)}")
            for note in r.untextured:
                bar.write(f"untextured {r.category}/{r.instance}: {note}")
            bar.update(1)
        bar.close()


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    categories = _parse_categories(parser, args)
    t0 = time.perf_counter()
    try:
        todo, reports = _collect(args.asset_root, args.split, categories, args.limit_per_category)
    except (ValueError, FileNotFoundError) as exc:
        logger.error(str(exc))
        return 2
    if not todo and not reports:
        logger.error("nothing to validate for these splits/categories")
        return 2
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    _validate_all(todo, reports, out, args.rest_seconds, args.no_progress)
    _print_summary(reports, time.perf_counter() - t0, out)
    return 1 if any(not r.ok for r in reports) else 0


def _print_summary(reports: list[ValidationReport], seconds: float, out: Path) -> None:
    cats: dict[str, list[ValidationReport]] = {}
    for r in reports:
        cats.setdefault(r.category, []).append(r)
    failed = [r for r in reports if not r.ok]
    logger.info(
        f"validated {len(reports)} instances in {seconds:.1f} s: {len(reports) - len(failed)} ok, "
        f"{len(failed)} failed  (report: {out})"
    )
    width = max((len(c) for c in cats), default=8)
    logger.info(f"  {'category':<{width}}  instances  failed  max rest drift  min reach")
    for c in sorted(cats):
        rs = cats[c]
        ok = [r for r in rs if r.rest_drift]
        drift = max((r.max_rest_drift for r in ok), default=float("nan"))
        reach = min((r.min_reach for r in rs if r.reach), default=float("nan"))
        logger.info(f"  {c:<{width}}  {len(rs):>9}  {sum(not r.ok for r in rs):>6}  {drift:>14.2e}  {reach:>9.4f}")
    measured = [r for r in reports if r.rest_drift]
    if measured:
        worst = max(measured, key=lambda r: r.max_rest_drift)
        logger.info(f"worst rest drift: {worst.max_rest_drift:.2e} of range ({worst.category}/{worst.instance})")
    reached = [r for r in reports if r.reach]
    if reached:
        worst = min(reached, key=lambda r: r.min_reach)
        logger.info(f"worst reach: {worst.min_reach:.4f} of range ({worst.category}/{worst.instance})")
    for r in failed:
        logger.info(f"FAILED {r.category}/{r.instance} ({r.path}): {'; '.join(r.problems)}")


if __name__ == "__main__":
    sys.exit(main())
