"""The engine's import structure: the modules of blocksim/ import each other in one direction
only (no cycle, counting imports inside functions too), never import the block library, the
controllers or the CLI, and import each other only at module top level."""
from __future__ import annotations

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = "blocksim"
FORBIDDEN = ("blocks", "controllers", "cli")   # what plugs into the engine; the engine names none of it


def _module_name(path: str) -> str:
    rel = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
    return rel[: -len(".__init__")] if rel.endswith(".__init__") else rel


def _modules() -> dict[str, str]:
    """Module name -> file, for every module of the package."""
    out = {}
    for folder, _dirs, files in os.walk(os.path.join(ROOT, PACKAGE)):
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(folder, f)
                out[_module_name(path)] = path
    return out


def _imports(path: str, module: str, known: set[str]) -> list[tuple[str, int, bool]]:
    """(imported module, line, inside a function) for each import in the file: ``import x.y``,
    ``from x import y`` and ``from . import y`` (y a module when it is one), anywhere in the file."""
    tree = ast.parse(open(path, encoding="utf-8").read(), path)
    package = module if path.endswith("__init__.py") else module.rpartition(".")[0]
    found: list[tuple[str, int, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            local = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                found.extend((a.name, child.lineno, in_function) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - child.level + 1]
                    target = ".".join(base + ([child.module] if child.module else []))
                else:
                    target = child.module or ""
                for a in child.names:
                    sub = f"{target}.{a.name}"
                    found.append((sub if sub in known else target, child.lineno, in_function))
            visit(child, local)

    visit(tree, False)
    return found


def _graph() -> dict[str, set[str]]:
    """blocksim module -> the blocksim modules it imports."""
    mods = _modules()
    known = set(mods)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        for target, _line, _local in _imports(path, mod, known):
            if target in known and target != mod:
                graph[mod].add(target)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of ``graph`` as [a, b, ..., a], or None (depth-first search)."""
    state: dict[str, int] = {}       # 1: on the current path, 2: done
    path: list[str] = []

    def dfs(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                cycle = dfs(nxt)
                if cycle:
                    return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = dfs(node)
            if cycle:
                return cycle
    return None


def test_find_cycle_reports_a_cycle_and_only_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"a"}}) == ["a", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_import_walker_sees_relative_absolute_and_local_imports(tmp_path):
    src = ("from . import x\nfrom .y import f\nimport blocksim.z\n"
           "def g():\n    from blocksim import w\n")
    path = tmp_path / "m.py"
    path.write_text(src)
    known = {"blocksim", "blocksim.x", "blocksim.y", "blocksim.z", "blocksim.w"}
    got = _imports(str(path), "blocksim.m", known)
    assert got == [("blocksim.x", 1, False), ("blocksim.y", 2, False), ("blocksim.z", 3, False),
                   ("blocksim.w", 5, True)]


def test_the_walker_finds_the_pipeline():
    # a walker that saw no import would pass the tests below: it must see the stages' imports
    graph = _graph()
    assert {"blocksim.spec", "blocksim.params"} <= graph["blocksim.load"]
    assert "blocksim.load" in graph["blocksim.flatten"]
    assert {"blocksim.layout", "blocksim.params"} <= graph["blocksim.compiler"]
    assert {"blocksim.compiler", "blocksim.codegen", "blocksim.simulation"} <= graph["blocksim.api"]
    assert "blocksim.api" in graph["blocksim"]


def test_no_import_cycle_among_engine_modules():
    cycle = find_cycle(_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_engine_imports_no_block_library_controller_or_cli():
    mods = _modules()
    bad = [f"{os.path.relpath(path, ROOT)}:{line}: imports {target}"
           for mod, path in mods.items() for target, line, _local in _imports(path, mod, set(mods))
           if target.split(".")[0] in FORBIDDEN]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module", sorted(_modules()))
def test_no_engine_module_imports_another_inside_a_function(module):
    mods = _modules()
    path = mods[module]
    local = [f"{os.path.relpath(path, ROOT)}:{line}: imports {target} inside a function"
             for line, target in sorted({(line, target) for target, line, inside in _imports(path, module, set(mods))
                                         if inside and (target == PACKAGE or target.startswith(PACKAGE + "."))})]
    assert not local, "\n".join(local)
