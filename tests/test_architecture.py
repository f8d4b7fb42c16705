"""The dependency rule, read from the imports of every module (function-local ones included).

    pdmp (the method) <- planner.scenarios <- planner.missions <- planner (the process)
    bus <- drivers <- agents;  bus <- sim;  bus <- viz;  stack -> everything, nothing -> stack

and no two modules import each other, directly or round a longer cycle.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("pdmp", "planner", "bus", "drivers", "agents", "sim", "viz", "stack")

# What each package may import of the project (itself always).
ALLOWED = {
    "pdmp": set(),
    "planner": {"pdmp", "bus", "viz"},
    "bus": set(),
    "drivers": {"bus"},
    "agents": {"bus", "drivers", "viz"},
    "sim": {"bus", "viz"},
    "viz": {"bus"},
    "stack": set(PACKAGES),
}
# The method's third-party dependencies: nothing of the stack's (Zenoh, PyBullet, Rerun,
# MAVSDK) and no plotting.
METHOD_THIRD_PARTY = {"numpy", "scipy", "qpsolvers"}


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, root: Path = ROOT) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module_name(path, root).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.add(name)
            # ``from pkg import submodule`` imports the submodule
            for alias in node.names:
                found.add(f"{name}.{alias.name}")
    return found


def project_modules() -> dict[str, Path]:
    modules = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            modules[module_name(path)] = path
    return modules


MODULES = project_modules()


def project_edges() -> dict[str, set[str]]:
    """Module -> the project modules it imports (the nearest existing module of a name)."""
    edges = {}
    for name, path in MODULES.items():
        targets = set()
        for imported in imports_of(path):
            while imported and imported not in MODULES:
                imported = imported.rpartition(".")[0]
            if imported and imported != name:
                targets.add(imported)
        edges[name] = targets
    return edges


EDGES = project_edges()


def test_every_package_is_found():
    for package in PACKAGES:
        assert package in MODULES, f"{package}/__init__.py missing"


@pytest.mark.parametrize("package", PACKAGES)
def test_each_package_imports_only_what_the_rule_allows(package):
    wrong = sorted(
        f"{module} imports {target}"
        for module, targets in EDGES.items() if module.split(".")[0] == package
        for target in targets
        if target.split(".")[0] not in ALLOWED[package] | {package})
    assert not wrong, "\n".join(wrong)


def test_the_method_imports_nothing_of_the_stack_and_no_heavy_third_party():
    standard = set(sys.stdlib_module_names) | {"__future__"}
    wrong = []
    for name, path in MODULES.items():
        if name.split(".")[0] != "pdmp":
            continue
        for imported in imports_of(path):
            top = imported.split(".")[0]
            if top and top not in standard | METHOD_THIRD_PARTY | {"pdmp"}:
                wrong.append(f"{name} imports {imported}")
    assert not wrong, "\n".join(sorted(set(wrong)))


def test_inside_planner_scenarios_missions_and_the_process_are_layered():
    """scenarios <- missions <- the process (node, main): never the other way round."""
    def layer(module: str) -> int:
        parts = module.split(".")
        if len(parts) > 1 and parts[1] == "scenarios":
            return 0
        if len(parts) > 1 and parts[1] == "missions":
            return 1
        return 2

    wrong = [f"{module} imports {target}"
             for module, targets in EDGES.items() if module.startswith("planner.")
             for target in targets if target.startswith("planner.")
             and layer(target) > layer(module)]
    # the planner's offline helpers (workflow, demo cache, plots) sit with the process layer
    assert not wrong, "\n".join(sorted(wrong))


def test_no_module_cycles():
    """Tarjan's strongly connected components of the module graph: all of size one."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def visit(node: str) -> None:
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for target in EDGES.get(node, ()):
            # a package's __init__ re-exporting its modules is not a cycle of ideas
            if node.startswith(target + ".") or target.startswith(node + "."):
                continue
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for node in sorted(EDGES):
        if node not in index:
            visit(node)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_nothing_imports_the_stack():
    wrong = [f"{module} imports {target}" for module, targets in EDGES.items()
             if not module.startswith("stack") for target in targets
             if target.split(".")[0] == "stack"]
    assert not wrong, "\n".join(sorted(wrong))


def test_the_check_can_fail(tmp_path):
    """A function-local import (the kind that hid the old cycles) and a relative one are seen."""
    (tmp_path / "pdmp").mkdir()
    module = tmp_path / "pdmp" / "_x.py"
    module.write_text("from . import _dmp\n\ndef f():\n    from sim.node import SimNode\n"
                      "    return SimNode\n")
    found = imports_of(module, tmp_path)
    assert {"sim.node", "pdmp._dmp"} <= found
    assert "sim" not in ALLOWED["pdmp"]
