"""Source-level inlining of block kernels into the generated schedule.

numba's own ``inline='always'`` copies and re-types a callee's IR at every call site, which
makes a schedule of a hundred blocks take minutes to compile. Pasting each kernel's body into
the schedule as source instead lets numba type the whole loop once: the arguments become the
views the schedule already holds, the kernel's local names get a per-site prefix, its module
globals are imported under unique aliases, and an early ``return`` becomes a ``break`` out of
a one-pass loop. A kernel that cannot be pasted this way (a ``return`` inside a loop, an
assignment to an argument, a nested function) is called instead, and numba inlines its IR.
"""
from __future__ import annotations

import ast
import builtins
import inspect
import textwrap
from dataclasses import dataclass, field

_BUILTINS = set(dir(builtins))


class NotInlinable(Exception):
    """This kernel's source cannot be pasted into the schedule."""


@dataclass
class KernelSource:
    """One kernel function's body, ready to be instantiated at call sites."""

    module: str
    args: list[str]
    body: list[ast.stmt]
    locals: set[str]
    globals: set[str]
    needs_loop: bool
    aliases: dict[str, str] = field(default_factory=dict)


def parse_kernel(fn) -> KernelSource:
    """Analyse a kernel; raises NotInlinable when its source cannot be pasted."""
    try:
        src = textwrap.dedent(inspect.getsource(fn))
    except (OSError, TypeError) as exc:
        raise NotInlinable(str(exc)) from None
    tree = ast.parse(src)
    fdef = tree.body[0]
    if not isinstance(fdef, ast.FunctionDef):
        raise NotInlinable("not a plain function")
    a = fdef.args
    if a.vararg or a.kwarg or a.kwonlyargs or a.posonlyargs or a.defaults:
        raise NotInlinable("only plain positional arguments are supported")
    args = [x.arg for x in a.args]
    body = list(fdef.body)
    if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant) \
            and isinstance(body[0].value.value, str):
        body = body[1:]
    if body and isinstance(body[-1], ast.Return) and body[-1].value is None:
        body = body[:-1]
    stored: set[str] = set()
    loaded: set[str] = set()
    needs_loop = False
    for node in ast.walk(ast.Module(body=body, type_ignores=[])):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef, ast.Global,
                             ast.Nonlocal, ast.Yield, ast.YieldFrom, ast.Try, ast.With, ast.ListComp,
                             ast.GeneratorExp, ast.DictComp, ast.SetComp)):
            raise NotInlinable(f"{type(node).__name__} is not supported")
        if isinstance(node, ast.Name):
            (stored if isinstance(node.ctx, (ast.Store, ast.Del)) else loaded).add(node.id)
        if isinstance(node, ast.Return):
            if node.value is not None:
                raise NotInlinable("a kernel returns nothing")
            needs_loop = True
    if stored & set(args):
        raise NotInlinable(f"assigns to its argument(s) {sorted(stored & set(args))}")
    if needs_loop:
        _check_returns_outside_loops(body)
    free = loaded - stored - set(args)
    globals_ = {n for n in free if n not in _BUILTINS or n in fn.__globals__}
    for n in globals_:
        if n not in fn.__globals__:
            raise NotInlinable(f"unknown name '{n}'")
    return KernelSource(fn.__module__, args, body, stored, globals_, needs_loop)


def _check_returns_outside_loops(body: list[ast.stmt]) -> None:
    def visit(stmts, in_loop):
        for s in stmts:
            if isinstance(s, ast.Return) and in_loop:
                raise NotInlinable("a return inside a loop")
            for name in ("body", "orelse"):
                inner = getattr(s, name, None)
                if isinstance(inner, list):
                    visit(inner, in_loop or isinstance(s, (ast.For, ast.While)))
    visit(body, False)


class _Rename(ast.NodeTransformer):
    def __init__(self, mapping: dict[str, str]):
        self.mapping = mapping

    def visit_Name(self, node: ast.Name) -> ast.AST:
        if node.id in self.mapping:
            return ast.copy_location(ast.Name(id=self.mapping[node.id], ctx=node.ctx), node)
        return node

    def visit_Return(self, node: ast.Return) -> ast.AST:
        return ast.copy_location(ast.Break(), node)


def instantiate(ks: KernelSource, prefix: str, argmap: dict[str, str], global_alias: dict[str, str],
                indent: str) -> list[str]:
    """The kernel body as source lines at ``indent``, arguments replaced by ``argmap`` names,
    locals prefixed, globals renamed to their aliases."""
    mapping = {name: f"{prefix}{name}" for name in ks.locals}
    mapping.update(argmap)
    mapping.update(global_alias)
    body = [_Rename(mapping).visit(ast.parse(ast.unparse(s)).body[0]) for s in ks.body]
    text = "\n".join(ast.unparse(ast.fix_missing_locations(s)) for s in body) if body else "pass"
    if ks.needs_loop:
        text = f"for {prefix}once in range(1):\n" + textwrap.indent(text, "    ")
    return [indent + line for line in text.splitlines()]
