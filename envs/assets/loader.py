"""Find and describe articulated-object instances: the bundled procedural set or a user's PartNet-Mobility tree.

Layouts accepted for ``asset_root`` (docs/design.md §3.3):
- ``None``: the bundled procedural assets (generated on first use, then cached);
- UMPNet's layout ``<root>/<Category>/<id>/mobility.urdf``;
- raw PartNet-Mobility ``<root>/<id>/mobility.urdf`` with the category in ``<id>/meta.json`` (``model_cat``).

PartNet-Mobility objects are normalized to about two units and y-up in their meshes; their URDF's root joint turns
them z-up. UMPNet loads them at scale 0.55 (docs/paper_notes.md §8.1); ``object_meta_info.json`` (UMPNet) may override
``scale``, ``orientation`` (x, y, z, w as PyBullet writes it) and ``moveable_link``.
"""

from __future__ import annotations

import atexit
import hashlib
import json
import os
import re
import shutil
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from articulated_goal.common.limits import (
    MAX_ASSET_FILE_BYTES,
    MAX_MESH_FACES,
    MAX_ORIGIN,
    MAX_PRISMATIC_LIMIT,
    MAX_REVOLUTE_LIMIT,
    SCALE_RANGE,
    MiB,
)
from articulated_goal.common.paths import inside, plain_name
from articulated_goal.envs.categories import (
    ALL_CATEGORIES,
    SPLITS,
    TRAIN_CATEGORIES,
    categories_for_split,
    check_categories,
    evaluation_split,
    procedural_instance_ids,
)

PARTNET_SCALE = 0.55  # UMPNet sim.py: every PartNet-Mobility test instance is loaded at 0.55
# PartNet-Mobility fronts face -x once z-up (ManiSkill places robots on -x of its cabinets); a quarter turn makes
# them face the main camera on -y like the procedural assets.
PARTNET_FRONT_QUAT = (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))  # w, x, y, z
MIN_RANGE = {"revolute": 0.05, "prismatic": 0.002}  # below this a joint is treated as fixed


@dataclass(frozen=True)
class AssetInstance:
    """One object instance on disk."""

    category: str
    instance: str
    folder: Path
    source: str  # "procedural" | "partnet-mobility"
    scale: float = 1.0
    orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # w, x, y, z
    movable_links: tuple[str, ...] | None = None  # None: every revolute/prismatic joint
    meta: dict = field(default_factory=dict, compare=False, hash=False)
    # visual meshes (resolved paths) whose .mtl names a texture that does not exist: loaded untextured
    untextured: tuple[Path, ...] = field(default=(), compare=False, hash=False)
    # the files that make the instance (URDF, meshes, metadata): what assets_digest hashes
    files: tuple[Path, ...] = field(default=(), compare=False, hash=False)

    @property
    def urdf(self) -> Path:
        return self.folder / "mobility.urdf"

    def movable_joint_indices(self, joints, limits: np.ndarray) -> list[int]:
        """Active joints that may be an episode's target: finite range, and listed in the meta when it lists."""
        out = []
        for i, j in enumerate(joints):
            kind = "prismatic" if j.type == "prismatic" else "revolute"
            lo, hi = limits[i]
            if not (np.isfinite(lo) and np.isfinite(hi)) or hi - lo < MIN_RANGE[kind]:
                continue
            if self.movable_links is not None and j.child_link.name not in self.movable_links:
                continue
            out.append(i)
        return out


def read_instance(folder: Path, category: str | None = None) -> AssetInstance:
    """Describe the instance in ``folder``; raises ``ValueError`` naming the file and the problem."""
    folder = Path(folder)
    urdf = folder / "mobility.urdf"
    if not urdf.is_file():
        raise FileNotFoundError(f"{urdf}: missing (an instance folder needs mobility.urdf)")
    meshes, missing = _check_urdf(urdf)
    for mesh, problem in missing:
        warnings.warn(f"{problem}; {mesh} is loaded untextured", stacklevel=2)
    untextured = tuple(sorted({mesh for mesh, _ in missing}))
    meta_path = folder / "meta.json"
    meta: dict = {}
    if meta_path.is_file():
        meta = _read_json_object(meta_path)
    elif category is None:
        raise FileNotFoundError(f"{meta_path}: missing (needed to know the category of a raw PartNet-Mobility id)")
    info_path = folder / "object_meta_info.json"
    files = tuple(dict.fromkeys([urdf, *meshes, *(p for p in (meta_path, info_path) if p.is_file())]))
    cat = category or meta.get("model_cat")
    if not cat:
        raise ValueError(f"{meta_path}: no 'model_cat' key")
    plain_name(cat, f"{meta_path}: field 'model_cat'")  # it names folders and files of every output
    if meta.get("source") == "procedural":
        movable = meta.get("movable_links", [])
        if not isinstance(movable, list) or not all(isinstance(name, str) for name in movable):
            raise ValueError(f"{meta_path}: 'movable_links' must be a list of link names, got {movable!r:.80}")
        return AssetInstance(
            cat,
            folder.name,
            folder,
            "procedural",
            1.0,
            (1.0, 0.0, 0.0, 0.0),
            tuple(movable) or None,
            meta,
            untextured,
            files,
        )
    scale, quat, movable = PARTNET_SCALE, PARTNET_FRONT_QUAT, None
    if info_path.is_file():
        scale, quat, movable = _meta_info_overrides(info_path, scale, quat)
    return AssetInstance(cat, folder.name, folder, "partnet-mobility", scale, quat, movable, meta, untextured, files)


Quaternion = tuple[float, float, float, float]  # w, x, y, z


def _meta_info_overrides(
    path: Path, scale: float, quat: Quaternion
) -> tuple[float, Quaternion, tuple[str, ...] | None]:
    """(scale, orientation as w, x, y, z, movable link names or None) from UMPNet's ``object_meta_info.json`` at
    ``path``, each defaulting to the given one; raises ``ValueError`` naming the file and the key of a value of the
    wrong type or shape (a string scale, three orientation numbers, a link name that is not a string)."""
    info = _read_json_object(path)

    def number(key: str, value) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise ValueError(f"{path}: {key!r} must hold finite numbers, got {value!r}")
        return float(value)

    if "scale" in info:
        scale = number("scale", info["scale"])
        if scale <= 0:
            raise ValueError(f"{path}: 'scale' must be positive, got {info['scale']!r}")
        if not SCALE_RANGE[0] <= scale <= SCALE_RANGE[1]:
            raise ValueError(
                f"{path}: 'scale' must lie in [{SCALE_RANGE[0]}, {SCALE_RANGE[1]}] (common/limits.py), "
                f"got {info['scale']!r}"
            )
    if "orientation" in info:
        value = info["orientation"]
        if not isinstance(value, list) or len(value) != 4:
            raise ValueError(f"{path}: 'orientation' must be a quaternion [x, y, z, w], got {value!r}")
        x, y, z, w = (number("orientation", v) for v in value)
        norm = float(np.linalg.norm([w, x, y, z]))
        if not 1e-6 < norm < 1e6:  # the squares of 1e200 overflow to inf
            raise ValueError(f"{path}: 'orientation' {value!r} is not a rotation (a quaternion of norm {norm:g})")
        quat = (w / norm, x / norm, y / norm, z / norm)
    movable = info.get("moveable_link") or None  # UMPNet: {link name: its joint}; a list of names is taken too
    if movable is not None:
        if not isinstance(movable, (dict, list)) or not all(isinstance(name, str) for name in movable):
            raise ValueError(
                f"{path}: 'moveable_link' must name links (a list of names or an object keyed by them), got {movable!r}"
            )
        movable = tuple(movable)
    return scale, quat, movable


def _check_urdf(urdf: Path) -> tuple[list[Path], list[tuple[Path, str]]]:
    """Fail early, naming the file, on XML errors and missing meshes (SAPIEN's own errors are terse). Returns the
    mesh files, and the visual meshes whose material names a missing texture, each with the problem: SAPIEN would
    load them and then crash in the first ``take_picture``, so they are loaded untextured (``envs.scene``)."""
    try:
        root = ET.fromstring(read_asset_file(urdf, urdf))
    except ET.ParseError as exc:
        raise ValueError(f"{urdf}: malformed URDF ({exc})") from exc
    if root.tag != "robot":
        raise ValueError(f"{urdf}: malformed URDF (root element is <{root.tag}>, expected <robot>)")
    if not root.findall("link"):
        raise ValueError(f"{urdf}: malformed URDF (no <link>)")
    meshes: list[Path] = []
    untextured: list[tuple[Path, str]] = []  # (mesh, what is missing)
    for mesh in root.iter("mesh"):
        name = mesh.get("filename")
        if not name:
            raise ValueError(f"{urdf}: malformed URDF (<mesh> without filename)")
        path = inside(urdf.parent, urdf.parent / name, f"{urdf}: mesh file {name}")
        if not path.is_file():
            raise FileNotFoundError(f"{urdf}: mesh file {name} does not exist")
        meshes.append(path)
        data = read_asset_file(path, f"{urdf}: mesh file {name}")
        problem = _mesh_problem(path, data)
        if problem:
            raise ValueError(f"{urdf}: mesh file {name} is not a usable mesh ({problem})")
        texture_problem = _missing_texture(path, data, urdf.parent)
        if texture_problem and path.resolve() not in {m for m, _ in untextured}:
            untextured.append((path.resolve(), texture_problem))
    for link in root.findall("link"):
        for origin in link.iter("origin"):
            _check_origin(urdf, origin, f"link {link.get('name')!r}")
    for joint in root.findall("joint"):
        _check_joint(urdf, joint)
    return meshes, untextured


def _check_joint(urdf: Path, joint: ET.Element) -> None:
    """A joint's origin, axis and limits: finite, a direction, and within their bounds (``common/limits.py``)."""
    name, kind = joint.get("name"), joint.get("type")
    origin, axis_element = joint.find("origin"), joint.find("axis")
    if origin is not None:
        _check_origin(urdf, origin, f"joint {name!r}")
    if kind in ("revolute", "prismatic", "continuous") and axis_element is not None:
        axis = _vector(urdf, axis_element, "xyz", f"joint {name!r} axis", default="1 0 0")  # URDF's default
        if not np.linalg.norm(axis) > 1e-9:  # SAPIEN would take it and move the joint nowhere
            raise ValueError(
                f"{urdf}: malformed URDF (joint {name!r} axis {' '.join(map(str, axis))} has no direction)"
            )
    if kind not in ("revolute", "prismatic"):
        return
    limit = joint.find("limit")
    if limit is None:
        raise ValueError(f"{urdf}: malformed URDF (joint {name!r} has no <limit>)")
    try:
        lo, hi = float(limit.get("lower", "0")), float(limit.get("upper", "0"))
    except ValueError as exc:
        raise ValueError(f"{urdf}: malformed URDF (joint {name!r} limit: {exc})") from exc
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo:
        raise ValueError(f"{urdf}: malformed URDF (joint {name!r} limits {lo}..{hi})")
    bound = MAX_REVOLUTE_LIMIT if kind == "revolute" else MAX_PRISMATIC_LIMIT
    if max(abs(lo), abs(hi)) > bound:
        raise ValueError(
            f"{urdf}: joint {name!r} limits {lo}..{hi} reach past ±{bound:g} "
            f"({'rad' if kind == 'revolute' else 'URDF units'}; common/limits.py)"
        )


def _check_origin(urdf: Path, origin: ET.Element, owner: str) -> None:
    xyz = _vector(urdf, origin, "xyz", f"{owner} origin xyz")
    _vector(urdf, origin, "rpy", f"{owner} origin rpy")
    if np.abs(xyz).max() > MAX_ORIGIN:
        raise ValueError(
            f"{urdf}: {owner} origin xyz {origin.get('xyz')} lies past {MAX_ORIGIN:g} URDF units (common/limits.py)"
        )


def _vector(urdf: Path, element: ET.Element, attribute: str, what: str, default: str = "0 0 0") -> np.ndarray:
    """The three finite numbers of ``element``'s ``attribute`` (``default`` when absent); ``ValueError`` naming the
    file."""
    text = element.get(attribute, default)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        values = np.array([])
    if values.shape != (3,) or not np.isfinite(values).all():
        raise ValueError(f"{urdf}: malformed URDF ({what} {text!r}: not three finite numbers)")
    return values


def read_asset_file(path: Path, name: str | Path) -> bytes:
    """The bytes of a file of an instance, refused (``ValueError`` naming ``name``) past ``MAX_ASSET_FILE_BYTES``
    from its size, before it is read: an asset tree is someone else's, and a 500 MB "mesh" took 48 s and 1.4 GB."""
    size = path.stat().st_size
    if size > MAX_ASSET_FILE_BYTES:
        raise ValueError(
            f"{name}: {size / MiB:.0f} MiB, past the limit of {MAX_ASSET_FILE_BYTES // MiB} MiB for a "
            f"file of an instance (common/limits.py)"
        )
    return path.read_bytes()


def _read_json_object(path: Path) -> dict:
    """The JSON object in an instance's metadata file ``path``; ``ValueError`` naming it otherwise."""
    try:
        value = json.loads(read_asset_file(path, path))
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError (not UTF-8)
        raise ValueError(f"{path}: not valid JSON ({type(exc).__name__}: {exc})") from exc
    if not isinstance(value, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(value).__name__}")
    return value


_OBJ_VERTEX = re.compile(rb"^v\s", re.MULTILINE)
_OBJ_FACE = re.compile(rb"^f\s", re.MULTILINE)
_OBJ_MTLLIB = re.compile(rb"^mtllib[ \t]+(.+?)[ \t]*$", re.MULTILINE)
_MTL_MAP = re.compile(r"^[ \t]*(?:map_\w+|bump|disp|decal|norm)[ \t].*?(\S+)[ \t]*$", re.MULTILINE)  # last token


_untextured_folder: list[Path] = []  # this process's private folder of untextured copies, made on first use
UNTEXTURED_PREFIX = "articulated_goal_untextured_"  # + the owner's pid + "_" + mkdtemp's random part
_OWNED_FOLDER = re.compile(rf"{UNTEXTURED_PREFIX}(\d+)_.+")


def untextured_copy(mesh: Path) -> Path:
    """A copy of the OBJ ``mesh`` without its material libraries (SAPIEN reads a mesh's textures even when its
    material is overridden), in a folder of this process's own (``tempfile.mkdtemp``: no other user can guess or
    plant its files) removed when the process exits; the user's tree is never written. The folder's name carries
    the pid of its owner, so that the first copy of a later process removes those a killed one left
    (:func:`sweep_untextured_folders`)."""
    if not _untextured_folder:
        sweep_untextured_folders()
        _untextured_folder.append(Path(tempfile.mkdtemp(prefix=f"{UNTEXTURED_PREFIX}{os.getpid()}_")))
        atexit.register(_remove_untextured_folder, _untextured_folder[0], os.getpid())
    stat = mesh.stat()
    key = hashlib.sha1(f"{mesh.resolve()}/{stat.st_size}/{stat.st_mtime_ns}".encode()).hexdigest()[:20]
    out = _untextured_folder[0] / f"{key}.obj"
    if not out.is_file():
        out.write_bytes(re.sub(rb"^(mtllib|usemtl)[ \t].*$", b"", mesh.read_bytes(), flags=re.MULTILINE))
    return out


def _remove_untextured_folder(folder: Path, owner: int) -> None:
    """At exit of the process that made ``folder``; a forked child that exits leaves its parent's copies alone."""
    if os.getpid() == owner:
        shutil.rmtree(folder, ignore_errors=True)


def sweep_untextured_folders() -> list[Path]:
    """Remove this user's untextured-copy folders in the temporary directory whose owner process is gone (a kill -9
    or a crash skips the exit handler); returns them. A folder whose owner pid is alive is never touched (when a
    pid is reused, the folder waits for a later sweep)."""
    removed = []
    for path in Path(tempfile.gettempdir()).glob(f"{UNTEXTURED_PREFIX}*"):
        match = _OWNED_FOLDER.fullmatch(path.name)
        try:
            mine = path.is_dir() and not path.is_symlink() and path.stat().st_uid == os.getuid()
        except OSError:  # removed meanwhile
            continue
        if match and mine and not _process_alive(int(match.group(1))):
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _missing_texture(path: Path, data: bytes, root: Path) -> str | None:
    """The first texture that the material libraries of the OBJ ``path`` (its bytes ``data``) name and that does not
    exist (or a missing library), as a message naming the file; None when every one exists or it is not an OBJ.
    A library or texture outside the instance folder ``root`` is a ``ValueError``."""
    if path.suffix.lower() != ".obj":
        return None
    for lib in _OBJ_MTLLIB.findall(data):
        name = lib.decode("utf-8", "replace")
        mtl = inside(root, path.parent / name, f"{path}: material library {name}")
        if not mtl.is_file():
            return f"{path}: material library {mtl.name} does not exist"
        for texture in _MTL_MAP.findall(
            read_asset_file(mtl, f"{path}: material library {name}").decode("utf-8", "replace")
        ):
            if not inside(root, mtl.parent / texture, f"{mtl}: texture {texture}").is_file():
                return f"{mtl}: texture {texture} does not exist"
    return None


def _mesh_problem(path: Path, data: bytes) -> str | None:
    """Why ``path`` (its bytes ``data``) is not a mesh SAPIEN can use, or None. SAPIEN only logs a "critical" line for a
    garbled mesh and loads the object without that geometry; this check makes such a file an error naming it.

    OBJ (PartNet-Mobility's and the bundled format) is checked as text with vertex and face lines, cheaply, since
    every env reads its instances; other formats must parse with trimesh and hold faces.
    """
    if path.suffix.lower() == ".obj":
        if b"\0" in data:
            return "binary bytes in an OBJ text file"
        try:
            data.decode("utf-8")
        except UnicodeDecodeError as exc:
            return f"not UTF-8 text at byte {exc.start}"
        if not (_OBJ_VERTEX.search(data) and _OBJ_FACE.search(data)):
            return "no vertex or face lines"
        faces = len(_OBJ_FACE.findall(data))
        return (
            f"{faces} faces, past the limit of {MAX_MESH_FACES} (common/limits.py)" if faces > MAX_MESH_FACES else None
        )
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many types for a garbled file
        return f"{type(exc).__name__}: {exc}"
    faces = len(getattr(mesh, "faces", ()))
    if faces > MAX_MESH_FACES:
        return f"{faces} faces, past the limit of {MAX_MESH_FACES} (common/limits.py)"
    return None if faces else "no faces"


# ---------------------------------------------------------------------------------------------- collections
def list_instances(
    asset_root: str | Path | None, split: str, categories: list[str] | tuple[str, ...] | None = None
) -> list[AssetInstance]:
    """All instances of ``split`` (restricted to ``categories``), in a deterministic order."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid splits: {', '.join(SPLITS)}")
    if asset_root is None:
        from articulated_goal.envs.assets.procedural import ensure_instance

        cats = _check_categories(categories, categories_for_split(split), "the bundled assets of split " + split)
        return [read_instance(ensure_instance(c, i)) for c in cats for i in procedural_instance_ids(c, split)]
    by_cat = scan_root(asset_root)
    valid = [c for c in by_cat if split_of_user_category(c, split)]
    cats = _check_categories(categories, tuple(valid), f"{asset_root} for split {split}")
    out = []
    for c in cats:
        out += user_split(by_cat[c], c, split)
    if not out:
        raise ValueError(f"{asset_root}: no instances for split {split!r} and categories {list(cats)}")
    return out


def split_categories(asset_root: str | Path | None, split: str) -> tuple[str, ...]:
    """The categories that ``split`` has under ``asset_root`` (the bundled ones for None): the paper's in its order,
    then any others by name; empty when the tree yields no instance for the split."""
    if asset_root is None:
        return categories_for_split(split)
    by_cat = scan_root(asset_root)
    present = [c for c in by_cat if user_split(by_cat[c], c, split)]
    known = [c for c in ALL_CATEGORIES if c in present]
    return tuple(known + sorted(set(present) - set(known)))


def instances_digest(names: Iterable[str]) -> str:
    """A short digest of an instance list (``"<split>/<category>/<id>"`` or any other stable names, order-free):
    run folders record it, so a rerun on another asset tree is refused (docs/design.md §3.6)."""
    return hashlib.sha256("\n".join(sorted(names)).encode()).hexdigest()[:16]


def assets_digest(asset_root: str | Path | None, splits: Iterable[str]) -> str | None:
    """:func:`instances_digest` of the instances of ``splits`` under ``asset_root`` and of their contents (the size and
    hash of each file an instance is made of), so another tree with the same ids is another configuration; None for
    the bundled assets, whose instances the code fixes."""
    if asset_root is None:
        return None
    by_cat = scan_root(asset_root)
    return instances_digest(
        f"{split}/{c}/{i.instance}:" + ",".join(f"{f.relative_to(i.folder)}={_file_digest(f)}" for f in i.files)
        for split in splits
        for c in by_cat
        for i in user_split(by_cat[c], c, split)
    )


_file_digests: dict[tuple[str, int, int], str] = {}  # (absolute path, size, mtime_ns) -> size and hash


def _file_digest(path: Path) -> str:
    """``<size>:<sha256>`` of a file, hashed once per process while its size and mtime stay the same."""
    stat = path.stat()
    key = (os.path.abspath(path), stat.st_size, stat.st_mtime_ns)
    if key not in _file_digests:
        _file_digests[key] = f"{stat.st_size}:{hashlib.sha256(path.read_bytes()).hexdigest()}"
    return _file_digests[key]


def _check_categories(requested, valid: tuple[str, ...], where: str) -> tuple[str, ...]:
    if requested is None:
        return valid
    return tuple(check_categories([requested] if isinstance(requested, str) else list(requested), valid, where))


def scan_root(asset_root: str | Path) -> dict[str, list[AssetInstance]]:
    """Instances under a user's root, by category (either PartNet-Mobility layout)."""
    root = Path(asset_root).expanduser()
    if not root.is_dir():
        raise FileNotFoundError(f"asset_root {root}: no such directory")
    found: dict[str, list[AssetInstance]] = {}
    for child in sorted(root.iterdir(), key=lambda p: p.name):
        if not child.is_dir():
            continue
        if (child / "mobility.urdf").exists():  # raw layout: <root>/<id>/
            inst = read_instance(child)
            found.setdefault(inst.category, []).append(inst)
        else:  # UMPNet layout: <root>/<Category>/<id>/
            for sub in sorted(child.iterdir(), key=lambda p: p.name):
                if (sub / "mobility.urdf").exists():
                    found.setdefault(child.name, []).append(read_instance(sub, category=child.name))
    if not found:
        raise FileNotFoundError(f"asset_root {root}: no <id>/mobility.urdf or <Category>/<id>/mobility.urdf found")
    return found


def split_of_user_category(category: str, split: str) -> bool:
    """Train categories serve train/val/test_seen; every other category serves its evaluation split: test_unseen for
    the paper's test categories, val_novel or test_novel for a novel one (a category of no group is test_novel)."""
    if category in TRAIN_CATEGORIES:
        return split in ("train", "val", "test_seen")
    return split == evaluation_split(category)


def user_split(instances: list[AssetInstance], category: str, split: str) -> list[AssetInstance]:
    """Deterministic instance split for a user root: train categories give 1 in 5 instances to test_seen and
    1 in 10 to val (by sorted id), the rest to train; other categories are all in their evaluation split."""
    if category not in TRAIN_CATEGORIES:
        return list(instances) if split_of_user_category(category, split) else []
    buckets: dict[str, list[AssetInstance]] = {"test_seen": [], "val": [], "train": []}
    for k, inst in enumerate(sorted(instances, key=lambda i: i.instance)):
        buckets["test_seen" if k % 5 == 4 else "val" if k % 10 == 8 else "train"].append(inst)
    return buckets.get(split, [])
