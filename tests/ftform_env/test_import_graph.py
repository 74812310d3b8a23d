"""The modules of ``ftform_env`` import one another without a circle.

The graph counts every import statement, at module level or inside a function (a lazy
import that closes a loop is still a loop), and each module imports in a fresh
interpreter on its own.
"""
from __future__ import annotations

import ast
import os
import pathlib
import subprocess
import sys

import ftform_env

PKG = pathlib.Path(ftform_env.__file__).parent


def _modules(pkg=PKG):
    mods = {}
    for path in sorted(pkg.rglob("*.py")):
        parts = list(path.relative_to(pkg.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        mods[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return mods


def _targets(mod, is_pkg, node, mods):
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        if node.level:
            base = mod.split(".") if is_pkg else mod.split(".")[:-1]
            base = base[:len(base) - (node.level - 1)]
            pkg = ".".join(base + ([node.module] if node.module else []))
        else:
            pkg = node.module or ""
        names = [f"{pkg}.{a.name}" if f"{pkg}.{a.name}" in mods else pkg for a in node.names]
    return {n for n in names if n in mods and n != mod}


def import_graph(pkg=PKG):
    """``{module: modules it imports}`` within the package, from the source."""
    mods = _modules(pkg)
    return {m: set().union(*[_targets(m, is_pkg, n, mods) for n in ast.walk(ast.parse(path.read_text()))
                             if isinstance(n, (ast.Import, ast.ImportFrom))])
            for m, (path, is_pkg) in mods.items()}


def cycles(graph):
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_ftform_env_has_no_import_circle():
    graph = import_graph()
    assert "ftform_env.config" in graph and "ftform_env.model_table" in graph["ftform_env.config"]
    assert cycles(graph) == [], f"import circles in ftform_env: {cycles(graph)}"


def test_the_cycle_finder_finds_a_lazy_loop(tmp_path):
    pkg = tmp_path / "loop_pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import x\n")
    (pkg / "b.py").write_text("x = 1\n\ndef f():\n    from . import c\n")
    (pkg / "c.py").write_text("import loop_pkg.a\n")
    (pkg / "d.py").write_text("from .a import x\n")
    assert cycles(import_graph(pkg)) == [["loop_pkg.a", "loop_pkg.b", "loop_pkg.c"]]


def test_each_module_imports_alone_in_a_fresh_interpreter():
    names = sorted(m for m in _modules() if not m.endswith("__main__"))
    code = ("import importlib, sys\n"
            "for name in sys.argv[1:]:\n"
            "    for m in [k for k in sys.modules if k == 'ftform_env' or k.startswith('ftform_env.')]:\n"
            "        del sys.modules[m]\n"
            "    importlib.import_module(name)\n"
            "print('ok', len(sys.argv) - 1)")
    env = dict(os.environ, PYTHONPATH=str(PKG.parent) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", code, *names], capture_output=True, text=True, env=env,
                         cwd=PKG.parent, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["ok", str(len(names))]
