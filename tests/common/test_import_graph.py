"""The project's import graph (ast over every ``.py`` file of its packages): no cycle between modules, and the
import direction ``sim_replay`` -> ``app`` -> ``control`` / ``tracker`` -> ``common``, where of ``app`` only
``app/commands`` (the composition root of the command line) may import ``sim_replay``; the production link has
no arm, takeoff or mode-change path (those are :mod:`sim_replay.flights.simulation_commands`); and no cycle
between the packages, each subpackage of ``sim_replay`` counted as one.

Every import counts, also one inside a function (a lazy import still closes a cycle at run time), except those
under ``if TYPE_CHECKING:`` (never executed). ``from package import name`` is an edge to the submodule when
``name`` is one, else to the package's ``__init__``.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("common", "tracker", "control", "app", "sim_replay", "benchmarks", "tools")


def _modules(root: Path, packages: tuple[str, ...]) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file under ``root/<package>``."""
    found: dict[str, Path] = {}
    for pkg in packages:
        for f in sorted((root / pkg).rglob("*.py")):
            parts = list(f.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join(parts)] = f
    return found


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _import_nodes(tree: ast.AST, type_checking: bool) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement of ``tree``; those in the body of ``if TYPE_CHECKING:`` only if ``type_checking``."""
    out: list[ast.Import | ast.ImportFrom] = []
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            out.append(node)
            continue
        if not type_checking and isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))
    return out


def import_graph(root: Path, packages: tuple[str, ...], type_checking: bool = False) -> dict[str, set[str]]:
    """Module -> the project modules it imports (edges between the modules under ``root/<package>``); imports
    under ``if TYPE_CHECKING:`` count only with ``type_checking``."""
    modules = _modules(root, packages)

    def resolve(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        edges: set[str] = set()
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in _import_nodes(tree, type_checking):
            if isinstance(node, ast.Import):
                edges.update(t for t in (resolve(a.name) for a in node.names) if t)
                continue
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                target = f"{source}.{alias.name}" if f"{source}.{alias.name}" in modules else resolve(source)
                if target:
                    edges.add(target)
        edges.discard(name)
        graph[name] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (each one import cycle or several), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        # iterative Tarjan: (node, iterator over its successors)
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, successors = work[-1]
            advanced = False
            for nxt in successors:
                if nxt not in graph:
                    continue
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                    advanced = True
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return sorted(found)


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    """The run-time import graph (what executes)."""
    return import_graph(ROOT, PACKAGES)


@pytest.fixture(scope="module")
def typed_graph() -> dict[str, set[str]]:
    """With the imports for type checkers too: the import direction holds for those as well."""
    return import_graph(ROOT, PACKAGES, type_checking=True)


def test_the_graph_covers_every_package_and_sees_lazy_imports(graph):
    assert {m.split(".")[0] for m in graph} == set(PACKAGES)
    assert len(graph) > 150, len(graph)
    # an import inside a function is an edge (app/commands/replay.py imports the closed loop lazily)
    assert "sim_replay.flights.closed_loop" in graph["app.commands.replay"]
    # "from package import submodule" is an edge to the submodule
    assert "sim_replay.mock_autopilot.vehicle" in graph["sim_replay.mock_autopilot"]


def test_no_import_cycle_between_modules(graph):
    found = cycles(graph)
    assert not found, "import cycles (each list imports itself round): " + "; ".join(
        " <-> ".join(c) for c in found)


def _unit(module: str) -> str:
    """The layer a module belongs to: a subpackage (or top module) of ``sim_replay``, ``app.commands`` (the
    composition root, above ``sim_replay``), or a top-level package."""
    parts = module.split(".")
    if parts[0] == "sim_replay":
        return ".".join(parts[:2])
    if module == "app.commands" or module.startswith("app.commands."):
        return "app.commands"
    return parts[0]


def test_the_packages_and_the_sim_replay_harnesses_are_layered(graph):
    """No cycle between packages either: each subpackage of ``sim_replay`` (one harness) builds on those below
    it (e.g. benchmarking -> flights -> report -> evaluation), never the other way round."""
    layers: dict[str, set[str]] = {}
    for module, targets in graph.items():
        layers.setdefault(_unit(module), set()).update(_unit(t) for t in targets if _unit(t) != _unit(module))
    assert {"sim_replay.flights", "sim_replay.benchmarking", "sim_replay.mock_autopilot"} <= set(layers)
    found = cycles(layers)
    assert not found, "packages that import each other (through some of their modules): " + "; ".join(
        " <-> ".join(c) for c in found)


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _who_imports(graph: dict[str, set[str]], importer: str, target: str) -> list[str]:
    """``"module -> imported"`` for every module in package ``importer`` that imports something in ``target``."""
    return sorted(f"{m} -> {t}" for m, targets in graph.items() if _in(m, importer)
                  for t in targets if _in(t, target))


@pytest.mark.parametrize("package", ["common", "tracker", "control", "app"])
def test_only_the_command_line_composition_root_imports_sim_replay(typed_graph, package):
    wrong = [line for line in _who_imports(typed_graph, package, "sim_replay")
             if not _in(line.split(" -> ")[0], "app.commands")]
    assert not wrong, f"{package} imports sim_replay outside app/commands: {wrong}"


@pytest.mark.parametrize("package, allowed", [
    ("common", {"common"}),
    ("tracker", {"tracker", "common"}),
    ("control", {"control", "common"}),
    ("app", {"app", "control", "tracker", "common", "sim_replay"}),
])
def test_each_package_imports_only_the_packages_below_it(typed_graph, package, allowed):
    wrong = sorted(f"{m} -> {t}" for m, targets in typed_graph.items() if m.split(".")[0] == package
                   for t in targets if t.split(".")[0] not in allowed)
    assert not wrong, f"{package} may import only {sorted(allowed)}: {wrong}"


def test_the_production_link_has_no_arm_takeoff_or_mode_change_path(typed_graph):
    assert not _who_imports(typed_graph, "app", "sim_replay.flights.simulation_commands")
    commands = ("MAV_CMD_COMPONENT_ARM_DISARM", "MAV_CMD_NAV_TAKEOFF", "MAV_CMD_DO_SET_MODE", "set_mode_encode",
                "set_mode_send")
    for path in sorted((ROOT / "app").rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        used = [c for c in commands if c in text]
        assert not used, f"{path.relative_to(ROOT)} uses {used}: arming, takeoff and mode changes are for " \
                         "simulation harnesses only (sim_replay/flights/simulation_commands.py)"
    from app.mavlink.link import AutopilotLink
    assert not hasattr(AutopilotLink, "simulation")


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_check_finds_a_cycle_through_a_lazy_import_and_ignores_type_checking_imports(tmp_path):
    _write(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/a.py": "from pkg.b import f\n",
        "pkg/b.py": "def f():\n    from pkg import a\n",                # lazy: still a cycle a <-> b
        "pkg/c.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg.d import D\n",
        "pkg/d.py": "from . import c\n",                                  # c -> d only for type checkers
        "pkg/sub/__init__.py": "from .e import E\n",
        "pkg/sub/e.py": "from pkg.sub import E\nE = 1\n",                  # package <-> its submodule
    })
    graph = import_graph(tmp_path, ("pkg",))
    assert graph["pkg.d"] == {"pkg.c"} and graph["pkg.c"] == set()
    assert cycles(graph) == [["pkg.a", "pkg.b"], ["pkg.sub", "pkg.sub.e"]]
    typed = import_graph(tmp_path, ("pkg",), type_checking=True)
    assert typed["pkg.c"] == {"pkg.d"} and ["pkg.c", "pkg.d"] in cycles(typed)
