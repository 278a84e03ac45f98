"""The packages import downwards only (adtrack < sim < envs < scenarios) and without circles.

Every module's imports are read with :mod:`ast`, without importing anything: ``import``
and ``from ... import`` statements anywhere in the file (module level, inside functions,
under ``if TYPE_CHECKING:``), and modules named by string to ``importlib.import_module``
or ``__import__`` (a string literal argument; in a file that calls them with a computed
name, every string literal that is exactly the dotted name of a submodule of the tree).
Plugins found through package metadata (entry points) are not seen. An edge
that goes to a higher layer is an upward import. Edges that run when the module is
imported (module and class level, outside ``if TYPE_CHECKING:``) form the import-time
graph, which must have no circle. Tests, benchmarks and examples are outside the layers.

No module takes another module's private names (a leading underscore, dunders aside):
neither ``from sim.readout import _helper`` (absolute or relative, anywhere in the file)
nor ``readout._helper`` through a name bound to a project module by an import.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The layers, lowest first: a module may import its own layer and the ones below it.
LAYERS = ("adtrack", "sim", "envs", "scenarios")

#: Upward imports that still exist, as (importing module, imported module). The list only
#: shrinks: the test fails when an entry is no longer found, so remove it with its fix.
KNOWN_UPWARD: frozenset[tuple[str, str]] = frozenset()

#: Private names that one module still takes from another, as (importing module, module,
#: name). Shrinks only, like KNOWN_UPWARD: a fixed entry fails the test until removed.
KNOWN_PRIVATE: frozenset[tuple[str, str, str]] = frozenset()


@dataclass(frozen=True)
class Edge:
    """``source`` imports ``target`` at ``line``; ``at_import`` when it runs on import."""

    source: str
    target: str
    line: int
    at_import: bool


def module_names(root: Path, packages: tuple[str, ...] = LAYERS) -> dict[str, Path]:
    """Dotted name -> file of every module of ``packages`` under ``root``."""
    names: dict[str, Path] = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            names[".".join(parts)] = path
    return names


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _from_base(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute module that ``node`` (``from ... import``) in ``module`` imports from."""
    base = node.module or ""
    if not node.level:
        return base
    package = module.split(".")
    if not is_package:
        package = package[:-1]
    package = package[: len(package) - (node.level - 1)]
    return ".".join([*package, base] if base else package)


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _dynamic_import_call(node: ast.AST) -> ast.Call | None:
    if not isinstance(node, ast.Call):
        return None
    func = node.func
    name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
    return node if name in ("import_module", "__import__") else None


class _Reader(ast.NodeVisitor):
    """Collect the imports of one module, noting which run when it is imported."""

    def __init__(self, module: str, is_package: bool, known: set[str]) -> None:
        self.module, self.is_package, self.known = module, is_package, known
        self.edges: list[Edge] = []
        self.strings: list[tuple[str, int, bool]] = []
        self.computed_dynamic = False
        self._deferred = 0  # depth inside function bodies and TYPE_CHECKING blocks

    def _add(self, target: str, line: int) -> None:
        self.edges.append(Edge(self.module, target, line, self._deferred == 0))

    def _resolve(self, base: str, names: list[str]) -> list[str]:
        """``from base import name``: the submodule when ``base.name`` is one, else base."""
        targets = [f"{base}.{n}" for n in names if f"{base}.{n}" in self.known]
        return targets if len(targets) == len(names) else [base, *targets]

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self._add(alias.name, node.lineno)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        base = _from_base(self.module, self.is_package, node)
        for target in self._resolve(base, [a.name for a in node.names]):
            self._add(target, node.lineno)

    def visit_If(self, node: ast.If) -> None:
        if _is_type_checking(node.test):
            self._deferred += 1
            for child in node.body:
                self.visit(child)
            self._deferred -= 1
            for child in node.orelse:
                self.visit(child)
        else:
            self.generic_visit(node)

    def _visit_function(self, node: ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda) -> None:
        self._deferred += 1
        self.generic_visit(node)
        self._deferred -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _visit_function

    def visit_Call(self, node: ast.Call) -> None:
        call = _dynamic_import_call(node)
        if call is not None and call.args:
            first = call.args[0]
            if isinstance(first, ast.Constant) and isinstance(first.value, str):
                self._add(first.value, node.lineno)
            else:
                self.computed_dynamic = True
        self.generic_visit(node)

    def visit_Constant(self, node: ast.Constant) -> None:
        if isinstance(node.value, str) and "." in node.value and node.value in self.known:
            self.strings.append((node.value, node.lineno, self._deferred == 0))


def import_edges(root: Path, packages: tuple[str, ...] = LAYERS) -> list[Edge]:
    """Every import edge between modules of ``packages`` under ``root`` (see module doc)."""
    modules = module_names(root, packages)
    known = set(modules)
    edges: list[Edge] = []
    for name, path in modules.items():
        reader = _Reader(name, path.name == "__init__.py", known)
        reader.visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
        found = reader.edges
        if reader.computed_dynamic:
            # A module that imports names computed at run time: its module-name strings
            # (a COMMAND_MODULES tuple, say) are what it imports.
            found += [Edge(name, s, line, False) for s, line, _ in reader.strings if s != name]
        edges += [e for e in found if e.target.split(".")[0] in packages and e.target != name]
    return edges


def private_imports(root: Path, packages: tuple[str, ...] = LAYERS) -> dict[tuple[str, str, str],
                                                                           int]:
    """(module, other module, private name) -> first line, over the modules of ``packages``.

    A private name is taken by ``from other import _name`` and by ``alias._name`` (or
    ``package.module._name``) where ``alias`` is bound to a module of ``packages`` by an
    import of the same file.
    """
    modules = module_names(root, packages)
    found: dict[tuple[str, str, str], int] = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        aliases: dict[str, str] = {}  # local name -> project module it is bound to
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name in modules:
                        local = alias.asname or alias.name.split(".")[0]
                        aliases[local] = alias.name if alias.asname else local
            elif isinstance(node, ast.ImportFrom):
                base = _from_base(name, path.name == "__init__.py", node)
                if base.split(".")[0] not in packages:
                    continue
                for alias in node.names:
                    if _is_private(alias.name) and base != name:
                        found.setdefault((name, base, alias.name), node.lineno)
                    elif f"{base}.{alias.name}" in modules:
                        aliases[alias.asname or alias.name] = f"{base}.{alias.name}"
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and _is_private(node.attr):
                owner = _dotted(node.value, aliases)
                if owner in modules and owner != name:
                    found.setdefault((name, owner, node.attr), node.lineno)
    return found


def _dotted(node: ast.expr, aliases: dict[str, str]) -> str | None:
    """``a.b.c`` with ``a`` replaced by the module it is bound to; None for other forms."""
    if isinstance(node, ast.Name):
        return aliases.get(node.id)
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value, aliases)
        return None if base is None else f"{base}.{node.attr}"
    return None


def private_problems(found: dict[tuple[str, str, str], int],
                     known: frozenset[tuple[str, str, str]]) -> list[str]:
    """Messages for private names taken that ``known`` does not list, and stale entries."""
    problems = [f"{m} (line {found[m, other, n]}) takes {n} from {other}: make it public "
                f"(a name, a docstring) or move it to the module that uses it"
                for m, other, n in sorted(set(found) - known)]
    problems += [f"{m} no longer takes {n} from {other}: remove it from the known list"
                 for m, other, n in sorted(known - set(found))]
    return problems


def upward_imports(edges: list[Edge], layers: tuple[str, ...] = LAYERS) -> set[tuple[str, str]]:
    """The (source, target) pairs whose target sits in a higher layer than the source."""
    rank = {package: i for i, package in enumerate(layers)}
    return {
        (e.source, e.target)
        for e in edges
        if rank[e.target.split(".")[0]] > rank[e.source.split(".")[0]]
    }


def layer_problems(edges: list[Edge], known: frozenset[tuple[str, str]]) -> list[str]:
    """Messages for upward imports not in ``known`` and for ``known`` entries now gone."""
    found = upward_imports(edges)
    where = {(e.source, e.target): e.line for e in edges}
    problems = [
        f"{s} (line {where[s, t]}) imports {t}, a higher layer" for s, t in sorted(found - known)
    ]
    problems += [f"{s} no longer imports {t}: remove it from the known list" for s, t in
                 sorted(known - found)]
    return problems


def import_cycles(edges: list[Edge]) -> list[list[str]]:
    """Circles of the import-time graph (strongly connected components of 2+ modules)."""
    graph: dict[str, set[str]] = {}
    for e in edges:
        if e.at_import:
            graph.setdefault(e.source, set()).add(e.target)
            graph.setdefault(e.target, set())
    # Tarjan's algorithm, iterative (the graph has a few hundred modules).
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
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
                        cycles.append(sorted(component))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(graph[child]))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return sorted(cycles)


# --------------------------------------------------------------------------- the tree


def test_no_import_goes_up_a_layer_beyond_the_known_list():
    problems = layer_problems(import_edges(ROOT), KNOWN_UPWARD)
    assert not problems, "adtrack < sim < envs < scenarios:\n" + "\n".join(problems)


def test_no_circle_at_import_time():
    cycles = import_cycles(import_edges(ROOT))
    assert not cycles, "import-time circles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_tree_is_read():
    # guards the two tests above against reading nothing
    edges = import_edges(ROOT)
    assert ("scenarios.cli", "scenarios.runner") in {(e.source, e.target) for e in edges}
    assert any(e.source == "envs.loop" and e.target == "sim.session" for e in edges)
    assert len(module_names(ROOT)) > 50


# --------------------------------------------------------------------------- the checker


def _tree(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    for package in LAYERS:
        (root / package).mkdir(exist_ok=True)
        (root / package / "__init__.py").touch()
    return root


def test_checker_catches_upward_imports_of_every_kind(tmp_path: Path):
    root = _tree(tmp_path, {
        "adtrack/a.py": "def f():\n    from envs import loop\n",
        "sim/s.py": "from typing import TYPE_CHECKING\n"
                    "if TYPE_CHECKING:\n    import scenarios.run\n",
        "envs/loop.py": "import importlib\nM = importlib.import_module('scenarios.run')\n",
        "envs/cli.py": "import importlib\nNAMES = ('scenarios.run',)\n"
                       "def load(n):\n    return importlib.import_module(n)\n",
        "scenarios/run.py": "from ..sim import s\nfrom envs import loop\nimport adtrack.a\n",
    })
    assert upward_imports(import_edges(root)) == {
        ("adtrack.a", "envs.loop"),
        ("sim.s", "scenarios.run"),
        ("envs.loop", "scenarios.run"),
        ("envs.cli", "scenarios.run"),
    }


def test_known_list_names_new_violations_and_fixed_ones(tmp_path: Path):
    root = _tree(tmp_path, {
        "sim/s.py": "import envs.loop\n",
        "adtrack/a.py": "import scenarios.run\n",
        "envs/loop.py": "", "scenarios/run.py": "",
    })
    known = frozenset({("sim.s", "envs.loop"), ("sim.t", "envs.loop")})
    assert layer_problems(import_edges(root), known) == [
        "adtrack.a (line 1) imports scenarios.run, a higher layer",
        "sim.t no longer imports envs.loop: remove it from the known list",
    ]


def test_checker_passes_downward_and_same_layer_imports(tmp_path: Path):
    root = _tree(tmp_path, {
        "adtrack/core.py": "import numpy\n",
        "adtrack/eval/__init__.py": "from .metrics import iou\n",
        "adtrack/eval/metrics.py": "from adtrack import core\n\ndef iou():\n    pass\n",
        "sim/world.py": "from adtrack.eval.metrics import iou\n",
        "scenarios/run.py": "from sim import world\nfrom envs import __name__ as n\n",
    })
    edges = import_edges(root)
    assert upward_imports(edges) == set()
    assert import_cycles(edges) == []
    pairs = {(e.source, e.target) for e in edges}
    assert {("adtrack.eval", "adtrack.eval.metrics"), ("adtrack.eval.metrics", "adtrack.core"),
            ("sim.world", "adtrack.eval.metrics"), ("scenarios.run", "sim.world")} <= pairs
    assert not any(e.target == "numpy" for e in edges)  # third-party modules are not layers


def test_checker_finds_circles_at_import_time_only(tmp_path: Path):
    root = _tree(tmp_path, {
        "adtrack/colors.py": "from adtrack.feats import pool\n",
        "adtrack/feats.py": "from adtrack.mid import x\n\ndef pool():\n    pass\n",
        "adtrack/mid.py": "import adtrack.colors\nx = 1\n",
        "adtrack/late.py": "def f():\n    from adtrack import back\n",
        "adtrack/back.py": "import adtrack.late\n",
        "sim/hint.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                       "    from sim.user import User\n",
        "sim/user.py": "from sim.hint import hint\n",
    })
    assert import_cycles(import_edges(root)) == [["adtrack.colors", "adtrack.feats", "adtrack.mid"]]


@pytest.mark.parametrize("line", ["from . import b", "from .b import thing", "import adtrack.b"])
def test_checker_resolves_relative_and_absolute_forms(tmp_path: Path, line: str):
    root = _tree(tmp_path, {"adtrack/a.py": line + "\n", "adtrack/b.py": "thing = 1\n"})
    assert ("adtrack.a", "adtrack.b") in {(e.source, e.target) for e in import_edges(root)}


def test_no_module_takes_another_modules_private_names_beyond_the_known_list():
    problems = private_problems(private_imports(ROOT), KNOWN_PRIVATE)
    assert not problems, "private names taken across modules:\n" + "\n".join(problems)


def test_private_name_checker_sees_every_form(tmp_path: Path):
    root = _tree(tmp_path, {
        "sim/readout.py": "def _read_out():\n    pass\n\ndef expose():\n    pass\n",
        "sim/sensor.py": "from sim.readout import _read_out, expose\n",
        "sim/glare.py": "def f():\n    from .readout import _read_out\n",
        "sim/camera.py": "from sim import readout\nx = readout._read_out\n",
        "sim/world.py": "import sim.readout\nx = sim.readout._grid\n",
        "sim/lamps.py": "import sim.readout as ro\nx = ro._lut\n",
        "envs/loop.py": "from sim import _private_module\n",
        "envs/clean.py": ("import numpy as np\nfrom numpy import _core\nfrom sim import readout\n"
                          "from sim.readout import expose\nx = readout.__name__\n"
                          "y = np._NoValue\n\ndef _own():\n    pass\n\nz = _own\n"),
    })
    assert private_imports(root) == {
        ("sim.sensor", "sim.readout", "_read_out"): 1,
        ("sim.glare", "sim.readout", "_read_out"): 2,
        ("sim.camera", "sim.readout", "_read_out"): 2,
        ("sim.world", "sim.readout", "_grid"): 2,
        ("sim.lamps", "sim.readout", "_lut"): 2,
        ("envs.loop", "sim", "_private_module"): 1,
    }


def test_private_known_list_names_new_takers_and_fixed_ones(tmp_path: Path):
    root = _tree(tmp_path, {
        "sim/readout.py": "def _a():\n    pass\n",
        "sim/sensor.py": "from sim.readout import _a\n",
        "sim/glare.py": "from sim.readout import _a\n",
    })
    known = frozenset({("sim.sensor", "sim.readout", "_a"), ("sim.isp", "sim.readout", "_b")})
    assert private_problems(private_imports(root), known) == [
        "sim.glare (line 1) takes _a from sim.readout: make it public (a name, a docstring) "
        "or move it to the module that uses it",
        "sim.isp no longer takes _b from sim.readout: remove it from the known list",
    ]
