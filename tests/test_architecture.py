"""The architecture of docs/ARCHITECTURE.md as a test, read from the sources with ``ast``.

Every ``.py`` file of the packages in ws/src (``ws/src/<pkg>/<pkg>/**``), of their ``test/`` folders,
of ``tests/`` and the root ``conftest.py`` is parsed; every import statement counts, also those inside
functions and under ``if TYPE_CHECKING:``. Checked: no import cycle between our modules; every
import points to the same or a lower layer; flocking_core imports nothing of ROS; the robot-side
package uses only the robot's part of flocking_core; no private name (leading underscore) is
imported from or looked up in another module of ours; modules and functions stay small.
"""
from __future__ import annotations

import ast
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "ws" / "src"
OUR_PACKAGES = ("flocking_core", "flocking_interfaces", "flocking_ros", "ld_flocking", "swarm_sim",
                "trial_manager", "overhead_tracker", "lab_view", "flock_bringup", "flock_testbeds", "flock_bench",
                "flock_studies", "flock_cli")
MAX_MODULE_LINES = 300
MAX_FUNCTION_LINES = 60

# Layers, lowest first; a module may import its own and lower layers only. A layer is a tuple of
# units (a module or a package prefix); in a layer marked "peers" no unit imports another one.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("flocking_core", "flocking_core.rng", "flocking_core.checks", "flocking_core.jit_cache")),
    ("base", ("flocking_core.ld",)),
    ("base", ("flocking_core.world",)),
    ("base", ("flocking_core.physics",)),
    ("base", ("flocking_core.vision",)),
    ("base", ("flocking_core.trial",)),
    ("base", ("flocking_core.lab",)),
    ("base", ("flocking_core.optimize",)),
    ("base", ("flocking_interfaces",)),
    ("base", ("flocking_ros",)),
    ("peers", ("ld_flocking", "swarm_sim", "trial_manager", "overhead_tracker", "lab_view")),
    ("base", ("flock_bringup",)),
    ("base", ("flock_testbeds",)),
    ("base", ("flock_bench",)),
    ("base", ("flock_studies",)),
    ("base", ("flock_cli",)),
)
# The robot side runs on the robot: of flocking_core it may use only these units.
ROBOT_SIDE = {"ld_flocking": ("flocking_core", "flocking_core.rng", "flocking_core.checks",
                              "flocking_core.jit_cache", "flocking_core.ld")}
# What the robot side (ld_flocking and every module of ours it imports) may import from outside: the standard
# library, these (requirements-robot.txt) and ROS 2's rclpy and message packages; ROS 1 in the Scout bridge only
# (it runs under the system's python3 with Debian's rospy).
ROBOT_EXTERNALS = {"numpy", "numba", "yaml", "rclpy", "rcl_interfaces", "builtin_interfaces", "geometry_msgs",
                   "std_msgs"}
ROBOT_ROS1 = {"ld_flocking.scout_bridge": {"rospy", "rosgraph", "geometry_msgs"}}
ROS_PREFIXES = ("rcl", "rmw", "rosidl", "ament", "launch", "ros2", "tf2", "message_filters")
ROS_SUFFIXES = ("_msgs", "_srvs", "_interfaces")
NUMBA_DECORATORS = {"njit", "jit"}


@dataclass(frozen=True)
class Import:
    """One import of a module of ours: importer, imported module, the name taken from it, line."""

    importer: str
    target: str
    name: str | None
    line: int


@dataclass
class Module:
    """One parsed source file: dotted name, path, syntax tree and whether it is a package module."""

    name: str
    path: Path
    tree: ast.Module
    lines: int
    in_package: bool
    imports: list[Import] = field(default_factory=list)
    externals: list[tuple[str, int]] = field(default_factory=list)

    def where(self, line: int) -> str:
        """``path:line`` relative to the repository root."""
        return f"{self.path.relative_to(ROOT)}:{line}"


def module_name(path: Path) -> tuple[str, bool]:
    """Dotted module name of a source file and whether it belongs to a package of ws/src."""
    rel = path.relative_to(ROOT)
    parts = list(rel.with_suffix("").parts)
    in_package = False
    if rel.parts[:2] == ("ws", "src"):
        parts = parts[3:] if rel.parts[3] == rel.parts[2] else parts[2:]
        in_package = rel.parts[3] == rel.parts[2]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts), in_package


def source_files() -> list[Path]:
    """Every Python file the architecture covers (package modules, package tests, tests/)."""
    files = [ROOT / "conftest.py", *sorted((ROOT / "tests").rglob("*.py"))]
    for pkg in sorted(p for p in SRC.iterdir() if p.is_dir()):
        for sub in (pkg / pkg.name, pkg / "test"):
            files += sorted(sub.rglob("*.py")) if sub.is_dir() else []
    return [f for f in files if f.is_file()]


def resolve(known: set[str], dotted: str) -> str:
    """Return the longest known module that ``dotted`` names or lies in (itself when none is known)."""
    parts = dotted.split(".")
    for end in range(len(parts), 0, -1):
        if ".".join(parts[:end]) in known:
            return ".".join(parts[:end])
    return dotted


def is_ours(dotted: str) -> bool:
    """Whether a dotted name lies in one of the packages of this repository."""
    return dotted.split(".")[0] in OUR_PACKAGES


def from_base(mod: Module, node: ast.ImportFrom) -> str:
    """Return the absolute module a ``from ... import`` statement reads (relative levels resolved)."""
    if not node.level:
        return node.module or ""
    package = mod.name.split(".")
    is_init = mod.path.name == "__init__.py"
    package = package[:len(package) - (node.level - 1) - (0 if is_init else 1)]
    return ".".join(package + ([node.module] if node.module else []))


def read_imports(mod: Module, known: set[str]) -> None:
    """Fill ``mod.imports`` (ours) and ``mod.externals`` (third-party and standard library)."""
    for node in ast.walk(mod.tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if is_ours(alias.name):
                    mod.imports.append(Import(mod.name, resolve(known, alias.name), None, node.lineno))
                else:
                    mod.externals.append((alias.name, node.lineno))
        elif isinstance(node, ast.ImportFrom):
            base = from_base(mod, node)
            if not is_ours(base):
                mod.externals.append((base, node.lineno))
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in known:
                    mod.imports.append(Import(mod.name, sub, None, node.lineno))
                else:
                    mod.imports.append(Import(mod.name, resolve(known, base), alias.name, node.lineno))


def load(paths: dict[str, tuple[Path, str, bool]]) -> dict[str, Module]:
    """Parse sources given as ``{module name: (path, source, in_package)}`` and read their imports."""
    modules = {name: Module(name, path, ast.parse(text, str(path)), len(text.splitlines()), in_pkg)
               for name, (path, text, in_pkg) in paths.items()}
    for mod in modules.values():
        read_imports(mod, set(modules))
    return modules


def repository() -> dict[str, Module]:
    """Parse the modules of this repository."""
    paths = {}
    for path in source_files():
        name, in_package = module_name(path)
        paths[name] = (path, path.read_text(encoding="utf-8"), in_package)
    return load(paths)


def cycles(modules: dict[str, Module]) -> list[str]:
    """One line per import edge that lies on a cycle (Tarjan's strongly connected components)."""
    graph = {m: sorted({i.target for i in mod.imports if i.target in modules and i.target != m})
             for m, mod in modules.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    components: list[set[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for nxt in graph[node]:
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = {stack.pop()}
            while node not in component:
                component.add(stack.pop())
            if len(component) > 1:
                components.append(component)

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return [f"{modules[i.importer].where(i.line)}: {i.importer} -> {i.target} is on the cycle "
            f"{' <-> '.join(sorted(comp))}"
            for comp in components for m in sorted(comp) for i in modules[m].imports if i.target in comp]


def unit_of(dotted: str) -> tuple[int, str] | None:
    """(layer index, unit) of a module of ours; None when no layer names it."""
    best: tuple[int, str] | None = None
    for rank, (_, units) in enumerate(LAYERS):
        for unit in units:
            matches = dotted == unit or (unit != "flocking_core" and dotted.startswith(unit + "."))
            if matches and (best is None or len(unit) > len(best[1])):
                best = (rank, unit)
    return best


def is_ros(dotted: str) -> bool:
    """Whether a third-party module is part of ROS (rclpy, message packages, launch ...)."""
    top = dotted.split(".")[0]
    return top.startswith(ROS_PREFIXES) or top.endswith(ROS_SUFFIXES)


def layer_violations(modules: dict[str, Module]) -> list[str]:
    """One line per import that points upwards, sideways between peers, or out of bounds."""
    out = []
    for mod in modules.values():
        here = unit_of(mod.name)
        if here is None:
            if mod.in_package:
                out.append(f"{mod.where(1)}: {mod.name} is in no layer (add it to LAYERS)")
            continue
        top = mod.name.split(".")[0]
        for imp in mod.imports:
            there = unit_of(imp.target)
            if there is None:
                out.append(f"{mod.where(imp.line)}: {imp.target} is in no layer (add it to LAYERS)")
            elif there[0] > here[0] or (there[0] == here[0] and there[1] != here[1]
                                        and LAYERS[here[0]][0] == "peers"):
                out.append(f"{mod.where(imp.line)}: {here[1]} must not import {imp.target} ({there[1]} "
                           f"is {'above it' if there[0] > here[0] else 'a peer'})")
            elif top in ROBOT_SIDE and there[1].startswith("flocking_core") and there[1] not in ROBOT_SIDE[top]:
                out.append(f"{mod.where(imp.line)}: {top} runs on the robot and may not import {imp.target}")
        if top == "flocking_core":
            out += [f"{mod.where(line)}: flocking_core is ROS-free but imports {name}"
                    for name, line in mod.externals if is_ros(name)]
    return out


def is_private(name: str) -> bool:
    """Tell whether a name has a leading underscore and is not a dunder."""
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def dotted_name(node: ast.expr) -> str | None:
    """``a.b.c`` for a chain of attribute look-ups on a name, else None."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        inner = dotted_name(node.value)
        return None if inner is None else f"{inner}.{node.attr}"
    return None


def module_aliases(mod: Module, known: set[str]) -> dict[str, str]:
    """Local names bound to modules of ours (``import a.b as x``, ``from a import b``)."""
    aliases = {}
    for node in ast.walk(mod.tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if is_ours(alias.name):
                    local = alias.asname or alias.name.split(".")[0]
                    aliases[local] = alias.name if alias.asname else local
        elif isinstance(node, ast.ImportFrom):
            base = from_base(mod, node)
            for alias in node.names:
                if f"{base}.{alias.name}" in known:
                    aliases[alias.asname or alias.name] = f"{base}.{alias.name}"
    return aliases


def private_violations(modules: dict[str, Module]) -> list[str]:
    """One line per private name imported from, or looked up in, another module of ours."""
    known = set(modules)
    out = []
    for mod in modules.values():
        for imp in mod.imports:
            name = imp.name if imp.name is not None else imp.target.rsplit(".", 1)[-1]
            if imp.target != mod.name and is_private(name):
                out.append(f"{mod.where(imp.line)}: imports the private name {name} from {imp.target}")
        aliases = module_aliases(mod, known)
        for node in ast.walk(mod.tree):
            if isinstance(node, ast.Attribute) and is_private(node.attr):
                base = dotted_name(node.value)
                if base is None or base.split(".")[0] not in aliases:
                    continue
                target = ".".join([aliases[base.split(".")[0]], *base.split(".")[1:]])
                if target in known and target != mod.name:
                    out.append(f"{mod.where(node.lineno)}: uses the private name {node.attr} of {target}")
    return out


def is_documented_kernel(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    """Tell a numba-compiled function whose docstring says (with the word "kernel") why it is long."""
    def decorator_name(dec: ast.expr) -> str | None:
        target = dec.func if isinstance(dec, ast.Call) else dec
        name = dotted_name(target)
        return None if name is None else name.rsplit(".", 1)[-1]

    compiled = any(decorator_name(d) in NUMBA_DECORATORS for d in node.decorator_list)
    doc = ast.get_docstring(node) or ""
    return compiled and re.search(r"\bkernel\b", doc, re.IGNORECASE) is not None


def size_violations(modules: dict[str, Module]) -> list[str]:
    """One line per package module over MAX_MODULE_LINES and function over MAX_FUNCTION_LINES."""
    out = []
    for mod in modules.values():
        if not mod.in_package:
            continue
        if mod.lines > MAX_MODULE_LINES:
            out.append(f"{mod.where(1)}: module has {mod.lines} lines (at most {MAX_MODULE_LINES})")
        for node in ast.walk(mod.tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = (node.end_lineno or node.lineno) - node.lineno + 1
                if length > MAX_FUNCTION_LINES and not is_documented_kernel(node):
                    out.append(f"{mod.where(node.lineno)}: function {node.name} has {length} lines "
                               f"(at most {MAX_FUNCTION_LINES}; a numba kernel may say why in its docstring)")
    return out


def report(title: str, violations: list[str]) -> str:
    """Format the failure message: a title and one violation a line."""
    unique = sorted(set(violations))
    return f"{len(unique)} {title}:\n" + "\n".join(unique)


# --- the checks on this repository ------------------------------------------------------------

MODULES = repository()


def test_the_graph_is_read() -> None:
    names = set(MODULES)
    assert {"flocking_core.ld.law", "ld_flocking.node", "flock_cli.cli"} <= names
    assert any(i.target.startswith("flocking_core.ld") for i in MODULES["ld_flocking.node"].imports)


def test_no_import_cycles() -> None:
    found = cycles(MODULES)
    assert not found, report("imports on a cycle", found)


def test_layers_import_downwards_only() -> None:
    found = layer_violations(MODULES)
    assert not found, report("imports against the layers", found)


def test_no_private_names_across_modules() -> None:
    found = private_violations(MODULES)
    assert not found, report("private names used across modules", found)


def test_modules_and_functions_are_small() -> None:
    found = size_violations(MODULES)
    assert not found, report("modules or functions too long", found)


# --- the checks can fail -----------------------------------------------------------------------

def synthetic(sources: dict[str, str]) -> dict[str, Module]:
    """Modules from in-memory sources, named as if they were package modules of ws/src."""
    def path(name: str) -> Path:
        top = name.split(".")[0]
        return SRC / top / Path(*name.split(".")).with_suffix(".py")

    return load({name: (path(name), text, True) for name, text in sources.items()})


def test_the_checks_find_violations() -> None:
    mods = synthetic({
        "flocking_core.ld.law": "def f():\n    from flocking_core.trial import task\n",
        "flocking_core.trial.task": "import rclpy\nfrom flocking_core.ld.law import _hidden\n",
        "ld_flocking.node": "import swarm_sim.sim_node as s\nfrom flocking_core.world import layout\ns._x\n",
        "swarm_sim.sim_node": "def g():\n" + "    pass\n" * MAX_FUNCTION_LINES,
    })
    assert len(cycles(mods)) == 2
    layers = layer_violations(mods)
    assert any("flocking_core.ld must not import flocking_core.trial.task" in v for v in layers)
    assert any("must not import swarm_sim.sim_node (swarm_sim is a peer)" in v for v in layers)
    assert any("runs on the robot and may not import flocking_core.world" in v for v in layers)
    assert any("ROS-free but imports rclpy" in v for v in layers)
    private = private_violations(mods)
    assert any("_hidden" in v for v in private) and any("_x of swarm_sim.sim_node" in v for v in private)
    assert [v.split(": ", 1)[0] for v in size_violations(mods)] == ["ws/src/swarm_sim/swarm_sim/sim_node.py:1"]


# --- the robot side stands alone ------------------------------------------------------------------

def robot_closure(modules: dict[str, Module]) -> set[str]:
    """Return the modules of ours that the robot side's packages import, directly or through others."""
    todo = [m for m, mod in modules.items() if mod.in_package and m.split(".")[0] in ROBOT_SIDE]
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        if name in seen or name not in modules:
            continue
        seen.add(name)
        todo += [i.target for i in modules[name].imports]
    return seen


def robot_external_violations(modules: dict[str, Module]) -> list[str]:
    """One line per import, in the robot side's closure, of a third-party module a robot install lacks."""
    out = []
    for name in sorted(robot_closure(modules)):
        allowed = ROBOT_EXTERNALS | ROBOT_ROS1.get(name, set())
        for external, line in modules[name].externals:
            top = external.split(".")[0]
            if top not in allowed and top not in sys.stdlib_module_names and top != "__future__":
                out.append(f"{modules[name].where(line)}: {name} is on the robot side and imports {external}, "
                           "which a robot install lacks (requirements-robot.txt; ROBOT_EXTERNALS)")
    return out


def test_the_robot_side_imports_only_the_robot_install() -> None:
    closure = robot_closure(MODULES)
    assert {"ld_flocking.node", "ld_flocking.robot_main", "flocking_ros.discovery_env"} <= closure
    assert not {m for m in closure if m.split(".")[0] in ("flock_cli", "swarm_sim", "trial_manager")}
    found = robot_external_violations(MODULES)
    assert not found, report("robot-side imports outside the robot install", found)


def test_the_robot_check_follows_imports() -> None:
    mods = synthetic({
        "ld_flocking.node": "from flocking_ros import camera\nimport rclpy\n",
        "flocking_ros.camera": "def f():\n    import cv2\n",
        "flocking_ros.unused": "import pybullet\n",
        "ld_flocking.scout_bridge": "import rospy\n",
        "ld_flocking.other": "import rospy\n",
    })
    found = robot_external_violations(mods)
    assert len(found) == 2
    assert any("flocking_ros.camera is on the robot side and imports cv2" in v for v in found)
    assert any("ld_flocking.other is on the robot side and imports rospy" in v for v in found)
