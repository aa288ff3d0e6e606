"""The project's shape, read from the source (ast, nothing is imported): no import cycle, the
library apart from the bench, CLI, ROS and sim code, bomp_core's layers importing only downwards,
third-party imports covered by setup.py's requirements, and no module over MAX_LINES lines.

Every import counts, also one inside a function: a lazy import hides a cycle from the
interpreter, not from a reader.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bomp_core", "bomp_ros", "sim")
MAX_LINES = 400
# bomp_core's layers, lowest first: a module imports only from its own layer or lower ones.
LAYERS = (
    ("bomp_core.geometry",),
    ("bomp_core.model",),
    ("bomp_core.ocp",),
    ("bomp_core.collision",),
    ("bomp_core.validation",),
    ("bomp_core.search",),
    ("bomp_core.planner",),
    ("bomp_core.report", "bomp_core.segments", "bomp_core.library"),
    ("bomp_core.cli", "bomp_core.bench"),
)
# bomp_ros's parts, lowest first: a part imports only from its own layer or lower ones (each
# folder's __init__ docstring says so). params and status are shared by all.
ROS_LAYERS = (
    ("bomp_ros.params", "bomp_ros.status"),
    ("bomp_ros.world",),
    ("bomp_ros.planning",),
    ("bomp_ros.execution",),
    ("bomp_ros.decisions",),
    ("bomp_ros.ros", "bomp_ros.perception"),
)
ROS_ADAPTER_HELPERS = ("bomp_ros.ros.conversions", "bomp_ros.ros.markers")
# What the library (bomp_core outside its applications) must never import.
APPLICATIONS = ("bomp_core.cli", "bomp_core.bench")
HARNESS_AND_ROS = ("bomp_ros", "sim")
# The distribution an import name comes from, where the two differ.
DISTRIBUTION = {"yaml": "pyyaml", "pybullet_utils": "pybullet"}
ROS_MODULES = frozenset({"rclpy", "rcl_interfaces", "builtin_interfaces", "ament_index_python", "launch", "launch_ros"})
# The lidar perception (sensors to obstacles): pure library modules beside a thin node, beside the
# planner node; it builds on bomp_core, the world and the node's message helpers, never on the
# planner node, its decisions or its planning.
PERCEPTION = "bomp_ros.perception"
PERCEPTION_MAY_IMPORT = ("bomp_core", PERCEPTION, "bomp_ros.params", "bomp_ros.status", "bomp_ros.world",
                         "bomp_ros.ros.conversions", "bomp_ros.ros.markers")
PERCEPTION_ROS = ("bomp_ros.perception.node", "bomp_ros.perception.messages")
# Which of setup.py's extras each part of the project may import besides install_requires.
EXTRAS_OF = (
    (APPLICATIONS, ("plot", "bench")),
    (("bomp_core",), ()),
    (("bomp_ros",), ("ros",)),
    (("sim",), ("ros", "sim", "plot")),
)


@dataclass(frozen=True)
class Import:
    source: str  # the importing module
    target: str  # the imported project module
    line: int

    def __str__(self) -> str:
        return f"{self.source} -> {self.target} (line {self.line})"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def modules() -> dict[str, Path]:
    """Every module of PACKAGES by dotted name."""
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))
            if "__pycache__" not in p.parts}


def _within(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _resolve(name: str) -> str | None:
    """The project module `name` loads: itself, or for `from pkg import attribute` the package."""
    known = modules()
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def _absolute(node: ast.ImportFrom, source: str) -> str:
    if not node.level:
        return node.module or ""
    is_package = modules()[source].name == "__init__.py"
    base = source.split(".")[: len(source.split(".")) - node.level + is_package]
    return ".".join(base + ([node.module] if node.module else []))


@cache
def imports_of(source: str) -> tuple[Import, ...]:
    """The project modules `source` imports, anywhere in its body."""
    found = []
    for node in ast.walk(ast.parse(modules()[source].read_text(), str(modules()[source]))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node, source)
            names = [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            target = _resolve(name)
            if target is not None and target != source:
                found.append(Import(source, target, node.lineno))
    return tuple(found)


def third_party_of(source: str) -> set[str]:
    """Top-level names of what `source` imports from outside the project and the standard library."""
    tree = ast.parse(modules()[source].read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and not n.level and n.module}
    tops = {name.split(".")[0] for name in names}
    return {t for t in tops if t not in PACKAGES and t not in sys.stdlib_module_names and t != "__future__"}


def distribution_of(name: str) -> str:
    if name in ROS_MODULES or name.endswith("_msgs"):
        return "ros"
    return DISTRIBUTION.get(name, name)


def setup_requirements() -> tuple[set[str], dict[str, set[str]]]:
    """setup.py's LIBRARY and EXTRAS (literal assignments, read without running setup.py)."""
    values = {}
    for node in ast.parse((ROOT / "setup.py").read_text()).body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            if node.targets[0].id in ("LIBRARY", "EXTRAS"):
                values[node.targets[0].id] = ast.literal_eval(node.value)

    def names(reqs: list[str]) -> set[str]:
        return {"ros" if r.startswith("ros-jazzy-") else r.split("[")[0].lower() for r in reqs}

    return names(values["LIBRARY"]), {k: names(v) for k, v in values["EXTRAS"].items()}


def all_imports() -> list[Import]:
    return [imp for source in modules() for imp in imports_of(source)]


def import_graph() -> dict[str, list[str]]:
    return {m: sorted({i.target for i in imports_of(m)}) for m in modules()}


def find_cycle(graph: dict[str, list[str]]) -> list[str] | None:
    """One cycle of the graph as [m0, m1, ..., m0], or None (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for n in graph[m]:
            if state.get(n) == 1:
                return path[path.index(n):] + [n]
            if n not in state and (cycle := visit(n)):
                return cycle
        path.pop()
        state[m] = 2
        return None

    for m in graph:
        if m not in state and (cycle := visit(m)):
            return cycle
    return None


def layer_of(name: str) -> int | None:
    return next((i for i, layer in enumerate(LAYERS) if _within(name, layer)), None)


def test_module_discovery_sees_the_packages_and_their_imports():
    assert {"bomp_core.planner", "bomp_core.cli.main", "bomp_ros.ros.planner_node", "bomp_ros.decisions.transitions",
            "sim.sim_node"} <= set(modules())
    assert any(i.target.startswith("bomp_core.model") for i in imports_of("bomp_core.cli.main"))


def test_the_cycle_search_finds_a_cycle_and_names_it():
    assert find_cycle({"a": ["b"], "b": ["c", "d"], "c": [], "d": ["b"]}) == ["b", "d", "b"]
    assert find_cycle({"a": ["b", "c"], "b": ["c"], "c": []}) is None


def test_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_library_imports_no_application_ros_or_sim_code():
    library = [i for i in all_imports() if i.source.startswith("bomp_core.") and not _within(i.source, APPLICATIONS)]
    bad = [i for i in library if _within(i.target, APPLICATIONS + HARNESS_AND_ROS)]
    bad += [i for i in all_imports() if i.source.startswith("bomp_core") and _within(i.target, HARNESS_AND_ROS)]
    assert not bad, "the library imports what it must not:\n" + "\n".join(map(str, sorted(set(bad), key=str)))


def test_the_ros_node_imports_no_sim_code():
    bad = [i for i in all_imports() if _within(i.source, ("bomp_ros",)) and _within(i.target, ("sim",))]
    assert not bad, "bomp_ros imports the simulator:\n" + "\n".join(map(str, bad))


def test_perception_imports_only_bomp_core_and_the_adapters():
    bad = [i for i in all_imports() if _within(i.source, (PERCEPTION,)) and not _within(i.target, PERCEPTION_MAY_IMPORT)]
    assert not bad, "perception imports what it must not:\n" + "\n".join(map(str, bad))


def test_perception_library_modules_are_free_of_ros():
    pure = [m for m in modules() if _within(m, (PERCEPTION,)) and not _within(m, PERCEPTION_ROS)]
    assert len(pure) >= 5
    bad = [f"{m}: {name}" for m in pure for name in sorted(third_party_of(m)) if distribution_of(name) == "ros"]
    assert not bad, "ROS in perception's library modules:\n" + "\n".join(bad)


def test_every_bomp_core_module_has_a_layer():
    unplaced = [m for m in modules() if m.startswith("bomp_core.") and layer_of(m) is None]
    assert not unplaced, f"modules outside every layer of LAYERS: {unplaced}"


def test_bomp_core_layers_import_only_downwards():
    upward = [
        i for i in all_imports()
        if (src := layer_of(i.source)) is not None and (dst := layer_of(i.target)) is not None and dst > src
    ]
    assert not upward, "imports of a higher layer:\n" + "\n".join(map(str, upward))


def test_third_party_imports_are_in_the_requirements_of_their_part():
    library, extras = setup_requirements()
    missing = []
    for source in modules():
        allowed = library.union(*(extras[e] for e in next(ex for parts, ex in EXTRAS_OF if _within(source, parts))))
        missing += [f"{source}: {name}" for name in sorted(third_party_of(source)) if distribution_of(name) not in allowed]
    assert not missing, "imports setup.py does not require for that part:\n" + "\n".join(missing)


def ros_layer_of(name: str) -> int | None:
    return next((i for i, layer in enumerate(ROS_LAYERS) if _within(name, layer)), None)


def test_every_bomp_ros_module_has_a_layer():
    unplaced = [m for m in modules() if m.startswith("bomp_ros.") and ros_layer_of(m) is None]
    assert not unplaced, f"modules outside every layer of ROS_LAYERS: {unplaced}"


def test_bomp_ros_parts_import_only_downwards():
    upward = [
        i for i in all_imports()
        if (src := ros_layer_of(i.source)) is not None and (dst := ros_layer_of(i.target)) is not None and dst > src
    ]
    assert not upward, "imports of a higher part of bomp_ros:\n" + "\n".join(map(str, upward))


def test_perception_and_the_adapter_helpers_stay_below_the_node():
    """Perception may use the world and the message helpers, not the node, its decisions or its
    planning; those helpers import nothing of the node either, and within bomp_ros only the node
    uses perception (the simulator's benches and scenes may)."""
    ours = [i for i in all_imports() if i.target.startswith("bomp_ros")]
    bad = [i for i in ours if _within(i.source, (PERCEPTION,)) and not _within(i.target, (PERCEPTION,) + PERCEPTION_MAY_IMPORT)]
    bad += [i for i in ours if _within(i.source, ROS_ADAPTER_HELPERS)
            and not _within(i.target, ("bomp_ros.params", "bomp_ros.status") + ROS_ADAPTER_HELPERS)]
    bad += [i for i in ours if _within(i.target, (PERCEPTION,)) and _within(i.source, ("bomp_ros",))
            and not _within(i.source, (PERCEPTION, "bomp_ros.ros"))]
    assert not bad, "imports across perception's bounds:\n" + "\n".join(map(str, bad))


def test_the_layer_rules_catch_an_upward_and_a_perception_import():
    assert ros_layer_of("bomp_ros.world.maps") < ros_layer_of("bomp_ros.decisions.supervisor")
    assert ros_layer_of("bomp_ros.perception.scan_node") == ros_layer_of("bomp_ros.ros.planner_node")
    assert not _within("bomp_ros.decisions.supervisor", (PERCEPTION,) + PERCEPTION_MAY_IMPORT)
    assert _within("bomp_ros.world.obstacles", PERCEPTION_MAY_IMPORT)


def test_no_module_is_over_the_line_limit():
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for p in modules().values()}
    over = {path: n for path, n in sizes.items() if n > MAX_LINES}
    assert not over, f"modules over {MAX_LINES} lines: {over}"


def test_overlapping_ros_domain_ranges_are_refused():
    import pytest
    from domains import DEFAULT_DOMAIN_IDS, check_domain_ranges

    check_domain_ranges({"a": range(0, 10), "b": range(10, 20), "c": DEFAULT_DOMAIN_IDS})
    with pytest.raises(pytest.UsageError, match="overlap"):
        check_domain_ranges({"a": range(0, 10), "b": range(5, 15)})
