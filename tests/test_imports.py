"""No import circles among VOAR's modules (imports inside functions count too)."""

from __future__ import annotations

import ast
from pathlib import Path

import voar

ROOT = Path(voar.__file__).parent


def import_graph() -> dict[str, set[str]]:
    """Module -> the VOAR modules it imports anywhere in its text."""
    modules = {}
    for path in ROOT.rglob("*.py"):
        name = ".".join(("voar", *path.relative_to(ROOT).with_suffix("").parts))
        modules[name.removesuffix(".__init__")] = path
    graph = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*parts, base] if base else parts)
                targets = [base, *(f"{base}.{alias.name}" for alias in node.names)]
            else:
                continue
            graph[name].update(t for t in targets if t in modules and t != name)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected groups of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_finder_finds_a_circle():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_module_imports_itself_round_a_circle():
    graph = import_graph()
    assert "voar.pipeline" in graph and "voar.site.terrain" in graph["voar.site"]
    assert circles(graph) == []


def third_party_imports() -> dict[str, set[str]]:
    """Module -> the top-level third-party packages it imports anywhere in its text."""
    out = {}
    for path in ROOT.rglob("*.py"):
        name = ".".join(("voar", *path.relative_to(ROOT).with_suffix("").parts)).removesuffix(".__init__")
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                found.add(node.module.split(".")[0])
        out[name] = found
    return out


#: Who may import what (docs/architecture.md, "Folders and what they may import").
ONLY_IN = {
    "ray": ("voar.optimize.backends", "voar.jobs."),
    "numba": ("voar.kernels._jit",),
    "pydantic": ("voar.config",),
    "click": ("voar.cli", "voar.cli_options", "voar.jobs.cli"),
    "ortools": ("voar.route.",),
    "pymavlink": ("voar.mission.",),
    "rasterio": ("voar.site.",),
    "matplotlib": ("voar.plots.", "voar.report"),
    "pycolmap": ("voar.simulate.",),
    "duckdb": ("voar.store.", "voar.jobs.analysis"),
}


def test_each_heavy_dependency_stays_in_its_folder():
    for module, packages in third_party_imports().items():
        for package, allowed in ONLY_IN.items():
            if package in packages:
                assert any(module == a or (a.endswith(".") and module.startswith(a)) for a in allowed), f"{module} imports {package}"


def test_the_layers_point_one_way():
    graph = import_graph()
    for module, targets in graph.items():
        if module.startswith(("voar.kernels", "voar.site")):
            assert not {
                t
                for t in targets
                if t.startswith(("voar.optimize", "voar.route", "voar.mission", "voar.privacy", "voar.pipeline", "voar.jobs"))
            }, module
        if module not in ("voar.cli",):
            assert "voar.cli" not in targets and "voar.jobs.cli" not in targets or module == "voar.cli", module
        if not module.startswith(("voar.cli", "voar.jobs", "voar.simulate")):
            assert "voar.pipeline" not in targets, f"{module} imports the pipeline"
