"""The house rules of the layout (README, "Layout"), checked on the source: who may import whom,
no import cycle, short functions in the core, and no path outside the repository."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "torchladar"

#: the modules a user imports to simulate, laser to range estimate (README, "From laser to range estimate")
CORE = ("waveform", "scene", "photodetector", "filters", "signal", "stages", "receiver", "levels", "estimation",
        "detection", "budget", "link_budget", "simulator", "readout", "directions", "checkpoints", "chunking",
        "report", "device", "validation", "config", "compose", "impairments", "rng", "units", "constants", "memory",
        "resources")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(path: Path) -> set[str]:
    """Every module an import statement of ``path`` names (function-level imports included)."""
    name = module_name(path)
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")[: len(name.split(".")) - node.level + (path.name == "__init__.py")]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)
    return out


MODULES = {module_name(p): p for p in PACKAGE.rglob("*.py")}
GRAPH = {m: {i for i in imported(p) if i in MODULES and i != m} for m, p in MODULES.items()}


def is_core(module: str) -> bool:
    return module.split(".")[1] in CORE if module.count(".") else False


def test_the_library_imports_no_benchmark_tool_or_test():
    for module, path in MODULES.items():
        bad = [i for i in imported(path) if i.split(".")[0] in ("benchmarks", "tools", "tests")]
        assert not bad, f"{module} imports {bad}: the library must stand without them"


def test_the_core_imports_neither_the_app_nor_the_experiments_nor_figures():
    for module in filter(is_core, MODULES):
        bad = [i for i in GRAPH[module] if i.count(".") and i.split(".")[1] in ("app", "experiments", "plots", "collect",
                                                                             "data")]
        assert not bad, f"core module {module} imports {bad}"


def test_there_is_no_import_cycle():
    """Tarjan's strongly connected components of the package's import graph (all imports,
    lazy ones included: a lazy import hides a cycle, it does not remove it)."""
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


@pytest.mark.parametrize("module", sorted(filter(is_core, MODULES)))
def test_core_functions_are_at_most_60_lines(module):
    long = [(node.name, node.end_lineno - node.lineno + 1) for node in ast.walk(ast.parse(MODULES[module].read_text()))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= 60]
    assert not long, f"{module}: {long}"


def test_nothing_cites_a_path_outside_the_repository():
    pattern = re.compile(r"DESIGN\.md|shared/thesis|\.\./shared")
    files = [p for d in ("torchladar", "docs", "tests", "benchmarks", "tools", "examples") for p in (ROOT / d).rglob("*")
             if p.suffix in (".py", ".md", ".yaml") and p.name != Path(__file__).name] + [ROOT / "README.md"]
    hits = [str(p.relative_to(ROOT)) for p in files if pattern.search(p.read_text(errors="replace"))]
    assert not hits, f"these cite files users do not have: {hits}"
