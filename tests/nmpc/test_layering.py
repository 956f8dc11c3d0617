"""Dependencies point one way: scenarios -> nmpc -> estimation (docs/architecture.md)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _imports(package):
    for path in (ROOT / package).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                yield path, [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                yield path, [node.module]


@pytest.mark.parametrize(
    "package, forbidden", [("nmpc", "scenarios"), ("estimation", "nmpc"), ("estimation", "scenarios")]
)
def test_imports_point_one_way(package, forbidden):
    bad = [
        (p.relative_to(ROOT), n)
        for p, names in _imports(package)
        for n in names
        if n == forbidden or n.startswith(forbidden + ".")
    ]
    assert not bad, f"{package} must not import {forbidden}: {bad}"


def _module_graph(package, top=ROOT):
    """``{module: {modules of the same package it imports}}``, every import counted (also those
    inside functions); relative imports resolved, and bare names of a folder's scripts
    (``import bench_horizon`` in benchmarks/)."""
    root = top / package
    mods = {}
    for path in root.rglob("*.py"):
        rel = path.relative_to(top).with_suffix("")
        name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        mods[name] = path
    graph = {m: set() for m in mods}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    base = ".".join(parts + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            for t in targets:
                if t not in mods and f"{package}.{t}" in mods:
                    t = f"{package}.{t}"
                while t and t not in mods:
                    t = t.rsplit(".", 1)[0] if "." in t else ""
                if t and t != name and not name.startswith(t + "."):  # a package's own __init__ above it
                    graph[name].add(t)
    return graph


def _cycles(graph):
    seen, stack, on, found = set(), [], set(), []

    def visit(m):
        seen.add(m)
        stack.append(m)
        on.add(m)
        for n in sorted(graph[m]):
            if n in on:
                found.append(stack[stack.index(n) :] + [n])
            elif n not in seen:
                visit(n)
        stack.pop()
        on.discard(m)

    for m in sorted(graph):
        if m not in seen:
            visit(m)
    return found


@pytest.mark.parametrize("package", ["estimation", "nmpc", "scenarios", "benchmarks"])
def test_no_import_circle_inside_a_package(package):
    cycles = _cycles(_module_graph(package))
    assert not cycles, f"import circles in {package}: " + "; ".join(" -> ".join(c) for c in cycles)


def test_the_circle_check_finds_a_circle_even_through_an_import_inside_a_function(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg import b\n")
    (pkg / "b.py").write_text("def f():\n    from pkg.a import g\n")
    (pkg / "c.py").write_text("from . import a\n")  # relative, no circle
    assert _cycles(_module_graph("pkg", tmp_path)) == [["pkg.a", "pkg.b", "pkg.a"]]
