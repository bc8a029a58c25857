"""UMPNet's official manipulation test episodes, read safely from its pickles and kept as plain JSON records.

UMPNet (real-stanford/umpnet, MIT licence) fixes 100 manipulation episodes for each of its 22 categories in
``test_data/manipulation/<Category>/test/<i>.pkl``, each its simulator's ``get_scene_state()``: the category, the
PartNet-Mobility instance id, the base orientation (x, y, z, w, as PyBullet writes it) and position, the object's
scaling, the selected joint (a PyBullet joint index) and, per joint, ``min_val``, ``max_val``, ``init_val`` and
``cur_val``. Its ``reset(scene_state=...)`` sets every movable joint to ``init_val`` and observes the goal there, then
sets the selected joint to ``cur_val``, the start: goal = ``init_val``, start = ``cur_val`` of the selected joint, the
other joints at their ``init_val`` in both (docs/paper_notes.md §8.2).

The pickles are untrusted input: :class:`EpisodeUnpickler` admits numpy's array, scalar and dtype reconstructors
alone and refuses every other global by name, so a crafted file runs nothing. ``articulated-goal-import-umpnet``
converts the 2,200 of them once into ``articulated_goal_data/umpnet_manipulation_test.jsonl`` (one record per
episode, its source commit and licence in :data:`UMPNET_SOURCE`), which ships with the package.

    articulated-goal-import-umpnet umpnet/test_data --out articulated_goal_data/umpnet_manipulation_test.jsonl
"""

from __future__ import annotations

import io
import json
import logging
import math
import pickle
import re
import xml.etree.ElementTree as ET
from collections import Counter
from collections.abc import Iterable
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from articulated_goal.common.cli import command_parser
from articulated_goal.common.jobs import write_atomic
from articulated_goal.envs.categories import TRAIN_CATEGORIES
from articulated_goal.envs.episodes import EpisodeSpec

if TYPE_CHECKING:
    from articulated_goal.envs.assets.loader import AssetInstance

logger = logging.getLogger(__name__)

# The repository and commit the shipped records were converted from, and its licence line.
UMPNET_SOURCE = {
    "repository": "https://github.com/real-stanford/umpnet",
    "commit": "dbfb831ff3b268cfa739a107c75a67f90e8e6619",
    "path": "test_data/manipulation/<Category>/test/<i>.pkl",
    "license": "MIT License, Copyright (c) 2022 Columbia Artificial Intelligence and Robotics Lab "
    "(articulated_goal_data/UMPNET_LICENSE, the whole text)",
}
SHIPPED_RECORDS = "umpnet_manipulation_test.jsonl"  # package data of articulated_goal_data, beside UMPNET_LICENSE
# UMPNet's train categories (its split-full.json): the paper's ten and Switch and Toy; the other ten are its test ones.
UMPNET_TRAIN_CATEGORIES = (*TRAIN_CATEGORIES, "Switch", "Toy")
MAX_PICKLE_BYTES = 1 << 20  # an episode pickle is under 1 KB; a larger file is not one
YAW_RANGE = np.deg2rad(45.0)  # UMPNet's yaw: uniform in ±45° about z (sim.py)
YAW_TOLERANCE = np.deg2rad(0.1)  # rad: what float32 quaternions leave of a yaw outside it, or of a tilt
LIMIT_TOLERANCE = 1e-4  # rad or m: a recorded joint limit and the URDF's agree this closely (they print 1e-16 apart)
RECORD_FIELDS = (
    "category",
    "index",
    "instance",
    "joint",
    "min",
    "max",
    "start",
    "goal",
    "joints",
    "base_orientation",
    "base_position",
    "scale",
)
# What numpy pickles an array, a scalar and a dtype with (numpy 1 wrote numpy.core, numpy 2 writes numpy._core).
_ALLOWED = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
}


class EpisodeUnpickler(pickle.Unpickler):
    """An unpickler that resolves numpy's array, scalar and dtype reconstructors and refuses every other global."""

    def __init__(self, file, where: str):
        super().__init__(file)
        self.where = where

    def find_class(self, module: str, name: str):
        if (module, name) not in _ALLOWED:
            raise pickle.UnpicklingError(
                f"{self.where}: refuses the global {module}.{name}; an UMPNet episode "
                f"holds numpy arrays, scalars and dtypes only"
            )
        try:
            from numpy._core import multiarray  # numpy 2
        except ImportError:
            from numpy.core import multiarray  # type: ignore[no-redef]  # numpy 1's name of the same module
        return {
            "_reconstruct": multiarray._reconstruct,
            "scalar": multiarray.scalar,
            "ndarray": np.ndarray,
            "dtype": np.dtype,
        }[name]


def umpnet_group(category: str) -> str:
    """``"train"`` or ``"test"``: the group UMPNet's split puts ``category`` in (its tables' two columns)."""
    return "train" if category in UMPNET_TRAIN_CATEGORIES else "test"


def read_scene_state(path: str | Path) -> dict:
    """One UMPNet episode pickle as a dict; ``ValueError`` naming the file for anything that is not one (too large,
    not a pickle, a global other than numpy's, a missing field)."""
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_PICKLE_BYTES:
        raise ValueError(f"{path}: {size} bytes, more than an UMPNet episode ({MAX_PICKLE_BYTES} at most)")
    try:
        state = EpisodeUnpickler(io.BytesIO(path.read_bytes()), str(path)).load()
    except pickle.UnpicklingError as exc:
        raise ValueError(
            str(exc) if str(exc).startswith(str(path)) else f"{path}: not an UMPNet pickle ({exc})"
        ) from None
    except Exception as exc:  # a truncated or garbled file raises EOFError, IndexError, ...
        raise ValueError(f"{path}: not an UMPNet pickle ({type(exc).__name__}: {exc})") from None
    missing = [
        k
        for k in (
            "category_name",
            "instance_id",
            "base_orientation",
            "base_position",
            "scaling",
            "selected_joint",
            "joint_states",
        )
        if not isinstance(state, dict) or k not in state
    ]
    if missing:
        raise ValueError(f"{path}: not an UMPNet episode (missing {missing})")
    return state


def _number(value, what: str) -> float:
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{what} is not finite ({value!r})")
    return number


def episode_record(state: dict, index: int, where: str) -> dict:
    """The plain JSON record of one episode (:data:`RECORD_FIELDS`); ``ValueError`` naming ``where`` for a value
    of the wrong kind."""
    try:
        joints = {
            int(j): {k: _number(v[k], f"joint {j} {k}") for k in ("min_val", "max_val", "init_val", "cur_val")}
            for j, v in state["joint_states"].items()
        }
        joint = int(state["selected_joint"])
        if joint not in joints:
            raise ValueError(f"the selected joint {joint} has no joint state")
        quat = [_number(x, "base_orientation") for x in state["base_orientation"]]
        position = [_number(x, "base_position") for x in state["base_position"]]
        if len(quat) != 4 or len(position) != 3:
            raise ValueError(f"base_orientation has {len(quat)} values, base_position {len(position)}")
        scale = _number(state["scaling"], "scaling")
    except (TypeError, KeyError, AttributeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None
    target = joints[joint]
    return {
        "category": str(state["category_name"]),
        "index": int(index),
        "instance": str(state["instance_id"]),
        "joint": joint,
        "min": target["min_val"],
        "max": target["max_val"],
        "start": target["cur_val"],
        "goal": target["init_val"],
        "joints": {
            str(j): {"min": v["min_val"], "max": v["max_val"], "value": v["init_val"]}
            for j, v in sorted(joints.items())
        },
        "base_orientation": quat,
        "base_position": position,
        "scale": scale,
    }


def episode_files(test_data: str | Path) -> list[tuple[str, int, Path]]:
    """(category, index, path) of every manipulation episode under ``test_data`` (UMPNet's ``test_data``, its
    ``manipulation`` folder, or a folder of ``<Category>/test/<i>.pkl``), by category and index."""
    root = Path(test_data).expanduser()
    if (root / "manipulation").is_dir():
        root = root / "manipulation"
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such directory (UMPNet's test_data or test_data/manipulation)")
    found = []
    for path in root.glob("*/test/*.pkl"):
        if re.fullmatch(r"\d+", path.stem):
            found.append((path.parent.parent.name, int(path.stem), path))
    if not found:
        raise FileNotFoundError(f"{root}: no <Category>/test/<i>.pkl episode files")
    return sorted(found)


def convert(test_data: str | Path, out: str | Path) -> list[dict]:
    """Convert every episode pickle under ``test_data`` into ``out`` (JSON lines, written at once); returns the
    records. A file that is not an episode raises ``ValueError`` naming it, and nothing is written."""
    records = []
    for category, index, path in episode_files(test_data):
        record = episode_record(read_scene_state(path), index, str(path))
        if record["category"] != category:
            raise ValueError(f"{path}: its category_name is {record['category']!r}, its folder {category!r}")
        records.append(record)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(out, "".join(json.dumps(r, sort_keys=True) + "\n" for r in records).encode())
    return records


def pybullet_joint_order(urdf: str | Path) -> list[dict]:
    """The joints of ``urdf`` in PyBullet's index order (``getJointInfo(body, i)``, what UMPNet's ``selected_joint``
    and joint ids count): a depth-first walk of the link tree from its root, each link's child joints in the order
    of the file, fixed joints included. Each joint as ``{name, type, lower, upper}`` with its URDF limits.

    Established on the shared objects (docs/results.md, "UMPNet's test episodes"): of the 283 official episodes
    whose instance the tree holds, this order gives the selected joint its recorded limits in 253 and every
    recorded joint its limits in 243 (prismatic ones times the episode's scaling); the file's own joint order does
    so in 81. The others are of objects whose URDF differs from UMPNet's copy (a joint fixed, another range)."""
    root = ET.parse(urdf).getroot()
    joints = root.findall("joint")
    children: dict[str, list] = {}

    def link_of(joint: ET.Element, end: str) -> str:
        """The link named by ``joint``'s <parent> or <child> (``end``)."""
        element = joint.find(end)
        link = None if element is None else element.get("link")
        if link is None:
            raise ValueError(f"{urdf}: joint {joint.get('name')!r} has no <{end} link=...>")
        return link

    for joint in joints:
        children.setdefault(link_of(joint, "parent"), []).append(joint)
    child_links = {link_of(j, "child") for j in joints}
    roots = [link.get("name", "") for link in root.findall("link") if link.get("name") not in child_links]
    order: list[dict] = []

    def visit(link: str) -> None:
        for joint in children.get(link, []):
            limit = joint.find("limit")
            order.append(
                {
                    "name": joint.get("name"),
                    "type": joint.get("type"),
                    "lower": float(limit.get("lower", 0)) if limit is not None else 0.0,
                    "upper": float(limit.get("upper", 0)) if limit is not None else 0.0,
                }
            )
            visit(link_of(joint, "child"))

    for link in roots:
        visit(link)
    return order


def recorded_joint(record: dict, urdf: str | Path, order: list[dict] | None = None) -> str:
    """The name of the URDF joint an episode record's ``joint`` is, by PyBullet's order (``order``, the
    :func:`pybullet_joint_order` of ``urdf``, when it was read already); ``ValueError`` naming the episode when that
    joint is not movable or its limits (prismatic ones times the record's scale) differ from the record's by more
    than ``LIMIT_TOLERANCE``: another copy of the object, an episode that cannot be replayed."""
    where = f"UMPNet episode {record['category']}/{record['index']} (instance {record['instance']})"
    order = pybullet_joint_order(urdf) if order is None else order
    index = int(record["joint"])
    if index >= len(order):
        raise ValueError(f"{where}: joint {index} does not exist in {urdf} ({len(order)} joints)")
    joint = order[index]
    if joint["type"] not in ("revolute", "prismatic"):
        raise ValueError(
            f"{where}: joint {index} ({joint['name']}) is {joint['type']} in {urdf}, movable in UMPNet's copy"
        )
    scale = record["scale"] if joint["type"] == "prismatic" else 1.0
    lower, upper = joint["lower"] * scale, joint["upper"] * scale
    if abs(lower - record["min"]) > LIMIT_TOLERANCE or abs(upper - record["max"]) > LIMIT_TOLERANCE:
        raise ValueError(
            f"{where}: joint {index} ({joint['name']}) has limits [{lower:.4g}, {upper:.4g}] in {urdf}, "
            f"[{record['min']:.4g}, {record['max']:.4g}] in the episode"
        )
    return joint["name"]


def held_instances(asset_root: str | Path) -> dict[tuple[str, str], tuple[str, AssetInstance]]:
    """(category, id) -> (split, ``AssetInstance``) of every instance under ``asset_root``, in either layout, with the
    split of the tree that holds it."""
    from articulated_goal.envs.assets.loader import list_instances, split_categories
    from articulated_goal.envs.categories import SPLITS

    held = {}
    for split in SPLITS:
        if split_categories(asset_root, split):
            for inst in list_instances(asset_root, split):
                held[(inst.category, str(inst.instance))] = (split, inst)
    return held


def coverage(records: list[dict], held: Iterable[tuple[str, str]]) -> dict[str, tuple[int, int]]:
    """Per category of ``records``: (episodes whose (category, instance) is in ``held``, episodes)."""
    held = set(held)
    out: dict[str, tuple[int, int]] = {}
    for r in records:
        count, total = out.get(r["category"], (0, 0))
        out[r["category"]] = (count + ((r["category"], r["instance"]) in held), total + 1)
    return out


def record_yaw(record: dict, orientation: tuple[float, float, float, float], where: str) -> float:
    """The yaw (rad) UMPNet drew for an episode: its base orientation with the instance's canonical ``orientation``
    (w, x, y, z, this tree's: ``object_meta_info.json`` or the loader's default) taken out, q_yaw = q_base q_c⁻¹.
    UMPNet composes a uniform ±45° yaw with that canonical orientation (``sim.py``); ``ValueError`` naming ``where``
    when what is left is no such yaw, as when UMPNet's canonical orientation of the instance is another."""
    from scipy.spatial.transform import Rotation

    w, x, y, z = orientation
    rest = (Rotation.from_quat(record["base_orientation"]) * Rotation.from_quat([x, y, z, w]).inv()).as_rotvec()
    tilt, yaw = float(np.linalg.norm(rest[:2])), float(rest[2])
    if tilt > YAW_TOLERANCE or abs(yaw) > YAW_RANGE + YAW_TOLERANCE:
        raise ValueError(
            f"{where}: its base orientation is this tree's canonical one turned by "
            f"{np.degrees(yaw):.1f}° about z and {np.degrees(tilt):.1f}° about a level axis, not a yaw "
            f"within ±45°: UMPNet's canonical orientation of the instance is another"
        )
    return float(np.clip(yaw, -YAW_RANGE, YAW_RANGE))


def episode_spec(record: dict, instance, limits: np.ndarray, movable: list[int], names: list[str]) -> EpisodeSpec:
    """The :class:`EpisodeSpec` of an official episode on ``instance`` (an ``AssetInstance`` of its category and
    id) whose active joints have ``limits`` (J, 2; prismatic ones at the instance's scale, as UMPNet's are),
    ``movable`` targets and ``names`` (``envs.scene.read_joints``). Every joint the record lists is found by
    PyBullet's order and checked by its limits; the target starts at ``cur_val`` and ends at ``init_val``, the others
    stay at ``init_val``, and a joint UMPNet does not list stays where PyBullet leaves it, at 0 (within its limits).
    ``ValueError`` naming the episode for anything that does not fit: the target refused, limits that differ, a yaw out
    of range."""
    where = f"UMPNet episode {record['category']}/{record['index']} (instance {record['instance']})"
    order = pybullet_joint_order(instance.urdf)
    target = recorded_joint(record, instance.urdf, order)
    values = {}
    for key, joint in record["joints"].items():
        other = (
            recorded_joint(
                {**record, "joint": int(key), "min": joint["min"], "max": joint["max"]}, instance.urdf, order
            )
            if int(key) != record["joint"]
            else target
        )
        values[other] = joint["value"]
    if target not in names or names.index(target) not in movable:
        raise ValueError(f"{where}: joint {target} is no movable joint of {instance.urdf} here")
    qpos = np.clip(np.zeros(len(names)), limits[:, 0], limits[:, 1])
    for name, value in values.items():
        if name in names:
            qpos[names.index(name)] = value
    start, goal = qpos.copy(), qpos.copy()
    j = names.index(target)
    start[j], goal[j] = record["start"], record["goal"]
    return EpisodeSpec(
        record["category"],
        str(instance.instance),
        record_yaw(record, instance.orientation, where),
        j,
        tuple(float(v) for v in start),
        tuple(float(v) for v in goal),
    )


def replay_episodes(
    asset_root: str | Path | None, categories: list[str] | None = None
) -> tuple[list[tuple[str, EpisodeSpec, dict]], list[tuple[dict, str]], dict[str, tuple[int, int]]]:
    """The shipped official episodes on the objects under ``asset_root`` (of ``categories``, None: all): the
    (split, spec, record) of each that fits its object, the split being the one of the tree that holds its instance;
    the (record, reason) of each refused; and :func:`coverage` per category."""
    from articulated_goal.envs.scene import read_joints

    if asset_root is None:
        raise ValueError("UMPNet's official episodes are replayed on PartNet-Mobility objects: they need an asset root")
    records = [r for r in shipped_episodes() if categories is None or r["category"] in categories]
    held = held_instances(asset_root)
    joints, fits, refused = {}, [], []
    for record in records:
        found = held.get((record["category"], record["instance"]))
        if found is None:
            continue
        split, inst = found
        if inst.folder not in joints:
            joints[inst.folder] = read_joints(inst)
        try:
            fits.append((split, episode_spec(record, inst, *joints[inst.folder]), record))
        except ValueError as exc:
            refused.append((record, str(exc)))
    return fits, refused, coverage(records, held)


def shipped_episodes() -> list[dict]:
    """The shipped records of UMPNet's 2,200 manipulation test episodes (:data:`SHIPPED_RECORDS`)."""
    text = (resources.files("articulated_goal_data") / SHIPPED_RECORDS).read_text()
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def main(argv: list[str] | None = None) -> None:
    parser = command_parser(__doc__, "articulated-goal-import-umpnet")
    parser.add_argument("test_data", help="UMPNet's test_data folder (or its manipulation folder)")
    parser.add_argument("--out", required=True, help="the JSON-lines file to write")
    args = parser.parse_args(argv)
    try:
        records = convert(args.test_data, args.out)
    except (ValueError, FileNotFoundError) as exc:
        raise SystemExit(f"error: {exc}") from None
    counts = Counter(r["category"] for r in records)
    logger.info(
        f"wrote {len(records)} episodes of {len(counts)} categories to {args.out} "
        f"({', '.join(f'{c} {n}' for c, n in sorted(counts.items()))})"
    )


if __name__ == "__main__":
    main()
