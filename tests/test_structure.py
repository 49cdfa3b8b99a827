"""Package structure: module dependencies run one way (no import cycles, even inside functions)."""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import REPO

PKG = REPO / "hyp2former"


def _module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, name: str) -> set[str]:
    """Project modules imported anywhere in ``path`` (top level or inside functions)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("hyp2former"):
                out.add(mod)
                out.update(f"{mod}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("hyp2former"))
    return out


def _graph() -> dict[str, set[str]]:
    files = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        deps = {d for d in _imports(path, name) if d in files and d != name}
        # A package's __init__ re-exports its children; a child importing its own package's
        # __init__ is not a dependency cycle of modules, so edges into a parent package are dropped.
        graph[name] = {d for d in deps if not name.startswith(d + ".")}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state:
                found = visit(d)
                if found:
                    return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_no_import_cycles_between_modules():
    graph = {k: {d for d in v if not d.endswith("__init__")} for k, v in _graph().items()}
    # Packages (``__init__``) only re-export: drop edges from a package to its own submodules.
    graph = {k: {d for d in v if not d.startswith(k + ".")} for k, v in graph.items()}
    assert _cycle(graph) is None, " -> ".join(_cycle(graph) or [])


def test_the_two_reported_circles_are_gone():
    g = _graph()
    assert "hyp2former.model_zoo" not in g["hyp2former.config"]
    assert not any(d.startswith("hyp2former.model_zoo") for d in g["hyp2former.config"])
    assert not any(d.startswith("hyp2former.solver") for d in g["hyp2former.hyperbolic.proxies"])
