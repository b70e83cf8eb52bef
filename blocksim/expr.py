"""A small safe evaluator for parameter expressions: arithmetic, names, a few math functions.

Expressions are parsed with :mod:`ast` and only allow-listed nodes are evaluated; nothing is
ever passed to ``eval``. Lists (``[1, 2*a]``) give vectors, nested lists matrices.
"""
from __future__ import annotations

import ast
import difflib
import math
import operator
from typing import Any, Mapping

import numpy as np

from .limits import quote

FUNCTIONS: dict[str, Any] = {
    "sqrt": math.sqrt, "exp": math.exp, "log": math.log, "log10": math.log10, "log2": math.log2,
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin, "acos": math.acos,
    "atan": math.atan, "atan2": math.atan2, "sinh": math.sinh, "cosh": math.cosh, "tanh": math.tanh,
    "abs": abs, "min": min, "max": max, "floor": math.floor, "ceil": math.ceil, "round": round,
    "hypot": math.hypot, "radians": math.radians, "degrees": math.degrees,
}
CONSTANTS: dict[str, float] = {"pi": math.pi, "e": math.e, "inf": math.inf}
#: The boolean spellings of YAML 1.1 (PyYAML's, so ``--set filter_on=off`` means what
#: ``filter_on: off`` means in the file); Python's ``True``/``False`` are literals anyway.
BOOLEAN_WORDS: dict[str, bool] = {spelling: value for words, value in (("true yes on", True), ("false no off", False))
                                  for word in words.split() for spelling in (word, word.capitalize(), word.upper())}

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow, ast.Mod: operator.mod, ast.FloorDiv: operator.floordiv}
_UNOPS = {ast.USub: operator.neg, ast.UAdd: operator.pos}


class ExpressionError(ValueError):
    """An expression that is malformed, unsafe or refers to an unknown name."""


def _describe(node: ast.AST) -> str:
    if isinstance(node, ast.Attribute):
        return "attribute access is not allowed"
    if isinstance(node, ast.Subscript):
        return "subscripts are not allowed"
    if isinstance(node, ast.Lambda):
        return "lambda is not allowed"
    return f"'{type(node).__name__}' is not allowed"


def _name_list(names: Mapping[str, Any], most: int = 20) -> str:
    """The names in scope, sorted, at most ``most`` of them (then how many more)."""
    shown = sorted(map(str, names))
    more = f", and {len(shown) - most} more" if len(shown) > most else ""
    return ", ".join(n if len(n) <= 40 else n[:40] + "..." for n in shown[:most]) + more


def _huge_power(base: Any, exponent: Any) -> bool:
    """An integer power whose exact value would have more bits than any float64 (Python would
    compute it exactly, taking minutes for ``10**10**10``)."""
    if isinstance(base, bool) or isinstance(exponent, bool):
        return False
    if not (isinstance(base, int) and isinstance(exponent, int)) or exponent <= 0 or abs(base) <= 1:
        return False
    return exponent * math.log2(abs(base)) > 1100


def evaluate(text: str, names: Mapping[str, Any]) -> Any:
    """Evaluate a parameter expression with the given names in scope.

    Returns a float, a bool, a nested list of floats, or a string literal.
    Raises :class:`ExpressionError` with a message fit to show the user.
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"invalid expression {quote(text)}: {exc.msg}") from None
    except ValueError as exc:        # e.g. a NUL character
        raise ExpressionError(f"invalid expression {quote(text)}: {exc}") from None
    except (RecursionError, MemoryError):
        raise ExpressionError(f"expression {quote(text)} is nested too deeply") from None

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant):
            if isinstance(node.value, (int, float, bool, str)):
                return node.value
            raise ExpressionError(f"constant {quote(node.value)} is not allowed")
        if isinstance(node, ast.Name):
            if node.id in names:
                return names[node.id]
            if node.id in CONSTANTS:
                return CONSTANTS[node.id]
            if node.id in BOOLEAN_WORDS:
                return BOOLEAN_WORDS[node.id]
            if node.id.startswith("__") or node.id in FUNCTIONS:
                raise ExpressionError(f"name {quote(node.id)} is not allowed here")
            close = difflib.get_close_matches(node.id, [str(n) for n in names] + list(CONSTANTS), n=3) \
                if len(node.id) <= 100 else []
            hint = f"; did you mean {', '.join(map(repr, close))}?" if close else \
                (f" (names defined here: {_name_list(names)})" if names else " (no parameters are defined here)")
            raise ExpressionError(f"unknown name {quote(node.id)} in expression {quote(text)}{hint}")
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            left, right = ev(node.left), ev(node.right)
            if isinstance(left, str) or isinstance(right, str):
                raise ExpressionError(f"cannot evaluate {quote(text)}: text cannot be used in arithmetic")
            if isinstance(node.op, ast.Pow) and _huge_power(left, right):
                raise ExpressionError(f"cannot evaluate {quote(text)}: the result is too large")
            if isinstance(left, list) or isinstance(right, list):
                return (_BINOPS[type(node.op)](np.asarray(left, float), np.asarray(right, float))).tolist()
            if isinstance(node.op, ast.Pow) and isinstance(left, int) and isinstance(right, int) \
                    and abs(right) > 64:
                left = float(left)      # huge integer powers would take forever; floats overflow cleanly
            return _BINOPS[type(node.op)](left, right)
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNOPS:
            val = ev(node.operand)
            if isinstance(val, list):
                return (_UNOPS[type(node.op)](np.asarray(val, float))).tolist()
            return _UNOPS[type(node.op)](val)
        if isinstance(node, (ast.List, ast.Tuple)):
            return [ev(e) for e in node.elts]
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name):
                raise ExpressionError(f"unsafe expression {quote(text)}: {_describe(node.func)}")
            fname = node.func.id
            if fname not in FUNCTIONS:
                raise ExpressionError(
                    f"unsafe expression {quote(text)}: call to {quote(fname)} is not allowed "
                    f"(allowed: {', '.join(sorted(FUNCTIONS))})")
            if node.keywords:
                raise ExpressionError(f"keyword arguments are not allowed in {quote(text)}")
            return FUNCTIONS[fname](*[ev(a) for a in node.args])
        raise ExpressionError(f"unsafe expression {quote(text)}: {_describe(node)}")

    try:
        return ev(tree)
    except ExpressionError:
        raise
    except RecursionError:
        raise ExpressionError(f"expression {quote(text)} is nested too deeply") from None
    except (ArithmeticError, ValueError, TypeError, OverflowError) as exc:
        raise ExpressionError(f"cannot evaluate {quote(text)}: {exc}") from None
