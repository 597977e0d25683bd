"""The layering of ``src/``: each folder is one layer, and a module imports only the layers below.

The rules are the table in the README's Architecture section.  Every import statement counts,
including the ones inside functions, so a lazy import cannot hide a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
CORES = ("gra_plant", "gra_faults", "gra_observer", "gra_controller")
BASE = {"gra_contract"}
#: What each package (or each cores' node module) may import of this project.
ALLOWED: dict[str, set[str]] = {
    "gra_contract": set(),
    "gra_design": BASE,
    **{core: BASE | {"gra_design"} for core in CORES},
    "gra_ros": BASE | {"gra_design", "gra_interfaces"},
    "gra_bag": BASE,
    "node": BASE | {"gra_design", "gra_ros", "gra_bag", "gra_interfaces"},
    "gra_recorder": BASE | {"gra_design", "gra_ros", "gra_bag", "gra_interfaces"},
    # The four nodes in one process (--compose): it holds the cores' node classes.
    "gra_container": BASE | {"gra_design", "gra_ros", "gra_interfaces", *CORES},
    # The live view: its server module plain (contract, bag), its bridge a node.
    "gra_foxglove": BASE | {"gra_bag"},
    "gra_analysis": BASE | {"gra_design", "gra_bag", "gra_ros", "gra_interfaces", "gra_foxglove"},
    "gra_sil": BASE | {"gra_design", "gra_bag", "gra_ros", "gra_interfaces", "gra_analysis",
                       "gra_foxglove", *CORES},
}
PROJECT = set(ALLOWED) - {"node"} | {"gra_recorder", "gra_interfaces"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = path.relative_to(SRC).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(path: Path) -> set[str]:
    """Every project module named by an import in ``path``, at any depth."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return {n for n in names if n.split(".")[0] in PROJECT}


def _rule(module: str) -> str:
    package = module.split(".")[0]
    if module.endswith(".node") and package in (*CORES, "gra_recorder", "gra_foxglove"):
        return "node"
    return package


MODULES = _modules()


@pytest.mark.parametrize("module", sorted(MODULES))
def test_module_imports_only_the_layers_below_it(module):
    rule = _rule(module)
    own = module.split(".")[0]
    allowed = ALLOWED[rule] | {own}
    bad = sorted(n for n in _imports(MODULES[module]) if n.split(".")[0] not in allowed)
    assert not bad, f"{module} ({rule} layer) imports {bad}; allowed: {sorted(allowed)}"


def test_no_import_cycles():
    graph = {m: {n for n in _imports(p) if n in MODULES and n != m} for m, p in MODULES.items()}
    # A package's __init__ importing its own modules is not a cycle through the package.
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycle = stack[stack.index(n):] + [n]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_only_the_ros_layer_and_the_nodes_import_rclpy_at_module_level():
    offenders = []
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text())
        top = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
        names = {a.name for n in top if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module for n in top if isinstance(n, ast.ImportFrom) and n.module}
        if any(n.split(".")[0] == "rclpy" for n in names):
            if _rule(module) not in ("gra_ros", "node"):
                offenders.append(module)
    assert not offenders, f"rclpy imported at module level outside the ROS layer: {offenders}"
