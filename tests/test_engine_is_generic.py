"""The engine (blocksim/) names no block of a shipped diagram and no registered block type: what a
diagram's blocks mean is declared in the diagram (its ``metrics:`` and ``plots:`` sections), not
hard-coded in the engine.

A string literal of a module in blocksim/ (parsed with ast, so comments and docstrings of prose are
read as the code holds them) fails the test when it equals the flattened path of a block or
subsystem of a diagram under diagrams/, or starts with ``NAME.`` or ``NAME/`` for such a path
(``"seq.udc_ref_v"``, ``"ctrl/pi.u"``), or equals the type name of a block registered by blocks/
or controllers/ (``"power.HBridge"``).
"""
from __future__ import annotations

import ast
import glob
import os

import pytest

import blocksim
from blocksim import registry
from blocksim.expr import CONSTANTS, FUNCTIONS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _diagram_names() -> set[str]:
    """Every block and subsystem path of every shipped diagram, and every prefix of those paths."""
    names: set[str] = set()
    for path in sorted(glob.glob(os.path.join(ROOT, "diagrams", "*.yaml"))):
        model = blocksim.load(path)
        for block in [*model.blocks, *model.subsystems]:
            parts = block.split("/")
            names.update("/".join(parts[:k]) for k in range(1, len(parts) + 1))
    names.discard("")
    return names


def _type_names() -> set[str]:
    registry.load_libraries()
    return {name for name, cls in registry.all_types().items()
            if cls.__module__.split(".")[0] in ("blocks", "controllers")}


def _literals(source: str) -> list[tuple[int, str]]:
    """The string literals of ``source`` but those of ``__all__`` (names of the module's own
    functions, such as ``load``, which a diagram may also give a block)."""
    tree = ast.parse(source)
    exported = {id(node) for stmt in ast.walk(tree) if isinstance(stmt, ast.Assign)
                and any(isinstance(t, ast.Name) and t.id == "__all__" for t in stmt.targets)
                for node in ast.walk(stmt.value)}
    return [(node.lineno, node.value) for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in exported]


def offending(source: str, names: set[str], types: set[str]) -> list[tuple[int, str]]:
    """The (line, literal) pairs of ``source`` that name a diagram block or a block type."""
    prefixes = tuple(f"{n}{sep}" for n in names for sep in "./")
    return [(line, text) for line, text in _literals(source)
            if (text in names and text not in LANGUAGE) or text in types or text.startswith(prefixes)]


LANGUAGE = frozenset(FUNCTIONS) | frozenset(CONSTANTS)
"""The names of the parameter-expression language (``pi``, ``sin``, ...): the engine's own words,
which a diagram may also give a block (``first_order_pi.yaml`` has a block ``pi``); a literal equal
to one of them is not a block's name, but ``"pi.u"`` still is."""


@pytest.fixture(scope="module")
def known() -> tuple[set[str], set[str]]:
    return _diagram_names(), _type_names()


def test_the_names_are_collected(known):
    names, types = known
    assert {"dc", "seq", "xf", "motor", "motor/current"} <= names       # top-level blocks and a subsystem's block
    assert {"power.HBridge", "sources.Step", "discrete.PID"} <= types


def test_the_check_finds_block_names_but_not_the_expression_language():
    names, types = {"seq", "pi", "ctrl/pi"}, {"power.HBridge"}
    source = 'A = "seq.udc_ref_v"\nB = "pi"\nC = "pi.u"\nD = "power.HBridge"\nE = "ctrl/pi"\nF = "sequence"\n'
    assert [line for line, _text in offending(source, names, types)] == [1, 3, 4, 5]


def test_no_engine_module_names_a_diagram_block_or_a_block_type(known):
    names, types = known
    found = []
    for path in sorted(glob.glob(os.path.join(ROOT, "blocksim", "*.py"))):
        with open(path, encoding="utf-8") as fh:
            found += [f"{os.path.relpath(path, ROOT)}:{line}: {text!r}"
                      for line, text in offending(fh.read(), names, types)]
    assert not found, "the engine names blocks of shipped diagrams:\n" + "\n".join(found)


def test_the_check_catches_a_hard_coded_signal(known):
    # the reference signal the comparison once hard-coded, and a block type
    names, types = known
    src = 'REFERENCE_SIGNAL = "seq.udc_ref_v"\nHOLD = "seq.hold"\nT = "power.HBridge"\nOK = "diagram"\n'
    assert [t for _l, t in offending(src, names, types)] == ["seq.udc_ref_v", "seq.hold", "power.HBridge"]
