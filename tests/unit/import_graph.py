"""The project's import graph, read from the source with `ast` (nothing is imported).

Every import counts: at module level, inside a function, under `if TYPE_CHECKING:`. A
`from pkg import name` where `pkg.name` is a module is an edge to that submodule, else to
`pkg`; a relative import is resolved against the importing module. Imports of modules outside
the project are kept by their top-level name (`asyncio`, `socket`, `numpy`...), so a test can
ask what a part of the project reaches outside it too.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: The packages whose modules make the graph.
PACKAGES = ("gcs", "vehicle_sim", "linkwire", "linktest", "benchmarks")


@dataclass(frozen=True)
class Edge:
    """One import statement's target, as the importing module names it."""

    target: str  # a project module, or the top-level name of an outside one
    in_function: bool  # inside a def (run when called, not when the module is imported)
    line: int
    type_only: bool = False  # under `if TYPE_CHECKING:` (never run)

    @property
    def at_import(self) -> bool:
        """Whether importing the module runs this import."""
        return not self.in_function and not self.type_only

    @property
    def internal(self) -> bool:
        return self.target.split(".", 1)[0] in PACKAGES


def project_modules(root: Path = ROOT) -> dict[str, Path]:
    """Every module of the packages, by dotted name (a package by its own name)."""
    modules: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def _resolve(name: str, modules: Mapping[str, Path]) -> str | None:
    """The project module a dotted name lives in (its longest prefix that is one)."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def _target(name: str, modules: Mapping[str, Path]) -> str:
    inside = _resolve(name, modules)
    return inside if inside is not None else name.split(".", 1)[0]


def _is_type_checking(node: ast.AST) -> bool:
    """`if TYPE_CHECKING:` or `if typing.TYPE_CHECKING:`."""
    if not isinstance(node, ast.If):
        return False
    test = node.test
    return ((isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
            or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def _imports(tree: ast.AST) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool, bool]]:
    """Every import statement with whether it sits inside a function, and whether under
    `if TYPE_CHECKING:` (its body, not its else)."""
    stack: list[tuple[ast.AST, bool, bool]] = [(tree, False, False)]
    while stack:
        node, in_function, type_only = stack.pop()
        checking = _is_type_checking(node)
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef |
                                                     ast.Lambda)
            only = type_only or (checking and isinstance(node, ast.If) and child in node.body)
            if isinstance(child, ast.Import | ast.ImportFrom):
                yield child, in_function, only
            stack.append((child, inner, only))


def import_graph(root: Path = ROOT) -> dict[str, list[Edge]]:
    """Each project module's imports (itself excluded)."""
    modules = project_modules(root)
    graph: dict[str, list[Edge]] = {}
    for module, path in modules.items():
        is_package = path.name == "__init__.py"
        edges: list[Edge] = []
        for node, in_function, type_only in _imports(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            else:
                base = node.module or ""
                if node.level:
                    parts = module.split(".") if is_package else module.split(".")[:-1]
                    parts = parts[:len(parts) - node.level + 1]
                    base = ".".join(parts + ([node.module] if node.module else []))
                names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                         for alias in node.names]
            edges.extend(Edge(_target(name, modules), in_function, node.lineno, type_only)
                         for name in names if _target(name, modules) != module)
        graph[module] = edges
    return graph


def internal_graph(graph: Mapping[str, Iterable[Edge]]) -> dict[str, set[str]]:
    """The graph's edges between project modules only."""
    return {m: {e.target for e in edges if e.internal} for m, edges in graph.items()}


def strongly_connected(graph: Mapping[str, set[str]]) -> list[frozenset[str]]:
    """The components of more than one module (each an import cycle), by Tarjan's
    algorithm, iterative so that no recursion limit bounds the graph."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[frozenset[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work: list[tuple[str, Iterator[str]]] = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, successors = work[-1]
            w = next(successors, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                component: set[str] = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    component.add(w)
                    if w == v:
                        break
                if len(component) > 1:
                    found.append(frozenset(component))
    return found


def _parents(module: str) -> list[str]:
    parts = module.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts))]


def reachable(graph: Mapping[str, Iterable[Edge]], start: str, *,
              at_import: bool = False) -> dict[str, str]:
    """Every module (project or outside) that `start`'s imports reach, each with the project
    module that imports it on the way (for a failure's message). With `at_import`, what
    `import start` loads: only the imports that run then (module level, not under
    TYPE_CHECKING), and every module's parent packages (Python imports those first)."""
    via: dict[str, str] = {}
    todo = [start]
    seen = {start}
    while todo:
        module = todo.pop()
        targets = [(e.target, e.internal) for e in graph.get(module, ())
                   if e.at_import or not at_import]
        if at_import:
            targets += [(parent, True) for parent in _parents(module) if parent in graph]
        for target, internal in targets:
            if target not in seen:
                seen.add(target)
                via[target] = module
                if internal:
                    todo.append(target)
    return via


def in_package(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")
