"""Imports run one way (docs/design.md, § Layers): each top-level package imports only those below it, so nothing
imports ``eval``; inside a package, its rooms (sub-packages and modules) import only rooms below them; and no module
imports, through any chain, a module that imports it back."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("common", "envs", "transporter", "policies", "baselines", "eval")  # bottom to top
NAMESPACE = "articulated_goal"  # the layers are its subpackages (setup.cfg)
# The rooms of a package, bottom to top: a sub-package or a module of it, "*" for its other modules, a tuple for rooms
# side by side (neither imports the other). A package not named here has one room.
ROOMS: dict[str, tuple] = {
    "envs": ("categories", "assets", "*", "asset_tools"),
    "eval": ("metrics", "benchmark", ("studies", "speed", "plots"), "*"),
}


def package_imports(root: Path, packages: tuple[str, ...] = LAYERS) -> dict[tuple[str, str], list[str]]:
    """(importing package, imported package) -> the 'file: module' lines, for every absolute import of one of
    ``packages`` (``articulated_goal.<package>``) by a module of another, lazy imports inside functions included."""
    edges: dict[tuple[str, str], list[str]] = defaultdict(list)
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    parts = name.split(".")
                    top = parts[1] if parts[0] == NAMESPACE and len(parts) > 1 else None
                    if top in packages and top != package:
                        edges[(package, top)].append(f"{path.relative_to(root)}: {name}")
    return dict(edges)


def cycles(edges) -> list[list[str]]:
    """The strongly connected groups of more than one package (Tarjan's algorithm)."""
    graph: dict[str, set[str]] = defaultdict(set)
    for a, b in edges:
        graph[a].add(b)
        graph[b]
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    groups: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return groups


def upward_imports(edges, layers: tuple[str, ...] = LAYERS) -> dict[tuple[str, str], list[str]]:
    """The imports of a package at the same level or above the importer's."""
    rank = {p: i for i, p in enumerate(layers)}
    return {(a, b): where for (a, b), where in edges.items() if rank[b] > rank[a]}


def module_imports(root: Path, packages: tuple[str, ...] = LAYERS) -> dict[str, set[str]]:
    """Module -> the modules of ours it imports (``from a import b`` counts ``a.b`` where that is a module), lazy
    imports included; a module's import of a package it lies in is left out (importing ``a.b`` runs ``a`` first)."""
    files = {}
    for package in packages:
        for path in (root / package).rglob("*.py"):
            name = ".".join((NAMESPACE, *path.relative_to(root).with_suffix("").parts)).removesuffix(".__init__")
            files[name] = path
    graph: dict[str, set[str]] = {name: set() for name in files}
    for name, path in files.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                targets = [node.module, *(f"{node.module}.{alias.name}" for alias in node.names)]
            else:
                continue
            graph[name] |= {t for t in targets if t in files and t != name and not name.startswith(t + ".")}
    return graph


def room_of(module: str, package: str, rooms: tuple) -> tuple[int, str] | None:
    """The level of ``module``'s room among ``rooms`` and the room's name (None: not in ``package``)."""
    prefix = f"{NAMESPACE}.{package}."
    if not module.startswith(prefix):
        return None
    head = module[len(prefix) :].split(".")[0]
    for level, room in enumerate(rooms):
        if head in (room if isinstance(room, tuple) else (room,)):
            return level, head
    return rooms.index("*"), "*"


def rooms_against_their_order(graph: dict[str, set[str]], rooms: dict[str, tuple] = ROOMS) -> list[str]:
    """'a -> b' for every import of a module in a room of the same package above the importer's, or in another room
    side by side with it."""
    bad = []
    for package, order in rooms.items():
        for a, targets in graph.items():
            for b in targets:
                room_a, room_b = room_of(a, package, order), room_of(b, package, order)
                if (
                    room_a is not None
                    and room_b is not None
                    and (room_a[0] < room_b[0] or (room_a[0] == room_b[0] and room_a[1] != room_b[1]))
                ):
                    bad.append(f"{a} -> {b}")
    return sorted(bad)


def test_no_cycle_between_the_packages():
    assert cycles(package_imports(ROOT)) == []


def test_nothing_imports_eval():
    assert {k: v for k, v in package_imports(ROOT).items() if k[1] == "eval"} == {}


def test_every_import_goes_down_the_layers():
    assert upward_imports(package_imports(ROOT)) == {}


def test_no_cycle_between_modules():
    assert cycles({(a, b): [] for a, targets in module_imports(ROOT).items() for b in targets}) == []


def test_every_import_goes_down_the_rooms_of_its_package():
    assert rooms_against_their_order(module_imports(ROOT)) == []


def test_the_room_checks_catch_an_import_up_or_across(tmp_path):
    files = {
        "eval/__init__.py": "",
        "eval/run.py": "from articulated_goal.eval.benchmark import runner\n",
        "eval/benchmark/runner.py": "from articulated_goal.eval.metrics.summary import table\n",
        "eval/metrics/summary.py": "def lazy():\n    import articulated_goal.eval.benchmark.runner\n",
        "eval/studies/noise.py": "from articulated_goal.eval.speed import bench\n",
        "eval/speed/bench.py": "from articulated_goal.eval.benchmark import runner\n",
        "envs/assets/loader.py": "from articulated_goal.envs import scene\nfrom articulated_goal.envs import assets\n",
        "envs/scene.py": "from articulated_goal.envs.assets.loader import load\n",
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    graph = module_imports(tmp_path, ("envs", "eval"))
    assert graph["articulated_goal.envs.assets.loader"] == {"articulated_goal.envs.scene"}  # its own package: free
    assert rooms_against_their_order(graph) == [
        "articulated_goal.envs.assets.loader -> articulated_goal.envs.scene",
        "articulated_goal.eval.metrics.summary -> articulated_goal.eval.benchmark.runner",
        "articulated_goal.eval.studies.noise -> articulated_goal.eval.speed.bench",
    ]
    edges = {(a, b): [] for a, targets in graph.items() for b in targets}
    assert cycles(edges) == [
        ["articulated_goal.envs.assets.loader", "articulated_goal.envs.scene"],
        ["articulated_goal.eval.benchmark.runner", "articulated_goal.eval.metrics.summary"],
    ]


def test_the_checks_catch_a_cycle_and_an_import_of_eval(tmp_path):
    files = {
        "common/geo.py": "import numpy\n",
        "envs/env.py": "from articulated_goal.common.geo import x\n",
        "policies/p.py": "def lazy():\n    from articulated_goal.baselines.b import y\n",
        "baselines/b.py": "import articulated_goal.policies.p\nfrom . import sibling\nimport common\n",
        "eval/e.py": "import articulated_goal.policies\n",
        "transporter/t.py": "def f():\n    import articulated_goal.eval.e\n",
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    edges = package_imports(tmp_path)
    assert set(edges) == {
        ("envs", "common"),
        ("policies", "baselines"),
        ("baselines", "policies"),
        ("eval", "policies"),
        ("transporter", "eval"),
    }
    assert cycles(edges) == [["baselines", "policies"]]
    assert set(upward_imports(edges)) == {("policies", "baselines"), ("transporter", "eval")}
    assert cycles({("a", "b"): [], ("b", "c"): [], ("c", "a"): []}) == [["a", "b", "c"]]


MAX_FUNCTION_LINES = 60  # longer, a function is a sequence of steps that want names (docs/design.md, § Layers)
LONG_ALLOWED = ("envs/assets/generators/",)  # a procedural generator is one object's geometry, read top to bottom


def long_functions(root: Path, packages: tuple[str, ...] = LAYERS, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """'file:line name (n lines)' for every function (methods and nested ones too) spanning more than ``limit``
    lines, its decorators left out, outside ``LONG_ALLOWED``."""
    found = []
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            name = path.relative_to(root).as_posix()
            if name.startswith(LONG_ALLOWED):
                continue
            for node in ast.walk(ast.parse(path.read_text(), name)):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines = node.end_lineno - node.lineno + 1
                    if lines > limit:
                        found.append(f"{name}:{node.lineno} {node.name} ({lines} lines)")
    return found


def test_no_function_is_longer_than_sixty_lines():
    assert long_functions(ROOT) == []


def test_the_length_check_counts_the_span_of_every_function(tmp_path):
    def body(lines: int, indent: str) -> str:
        return "\n".join(f"{indent}x{i} = {i}" for i in range(lines))

    (tmp_path / "envs" / "assets" / "generators").mkdir(parents=True)
    (tmp_path / "envs" / "short.py").write_text(f"def f():\n{body(59, '    ')}\n")  # 60 lines: allowed
    (tmp_path / "envs" / "long.py").write_text(f"class C:\n    def g(self):\n{body(60, '        ')}\n")
    (tmp_path / "envs" / "assets" / "generators" / "box.py").write_text(f"def build():\n{body(80, '    ')}\n")
    assert long_functions(tmp_path, ("envs",)) == ["envs/long.py:2 g (61 lines)"]
