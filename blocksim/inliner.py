"""Source-level inlining of block kernels into the generated schedule.

numba's own ``inline='always'`` copies and re-types a callee's IR at every call site, which
makes a schedule of a hundred blocks take minutes to compile. Pasting each kernel's body into
the schedule as source instead lets numba type the whole loop once: the arguments become the
views the schedule already holds, the kernel's local names get a per-site prefix, its module
globals are imported under unique aliases (except module-level non-negative integer constants,
such as a block module's named port and parameter positions: they are pasted as their values,
so that the partial evaluation below sees constant indices and the generated source reads as if
the kernel had written the numbers), and an early ``return`` becomes a ``break`` out of a
one-pass loop. A kernel that cannot be pasted this way (a ``return`` inside a loop, an
assignment to an argument, a nested function) is called instead, and numba inlines its IR.
"""
from __future__ import annotations

import ast
import builtins
import copy
import inspect
import os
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
    constants: dict[str, int] = field(default_factory=dict)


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
    # non-negative only: a negative literal pasted into ``c ** 2`` would change its meaning
    constants = {n: v for n in globals_ if type(v := fn.__globals__[n]) is int and v >= 0}
    return KernelSource(fn.__module__, args, body, stored, globals_ - set(constants), needs_loop,
                        constants=constants)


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
    def __init__(self, mapping: dict[str, str], constants: dict[str, int]):
        self.mapping, self.constants = mapping, constants

    def visit_Name(self, node: ast.Name) -> ast.AST:
        if node.id in self.constants:
            return ast.copy_location(ast.Constant(self.constants[node.id]), node)
        if node.id in self.mapping:
            return ast.copy_location(ast.Name(id=self.mapping[node.id], ctx=node.ctx), node)
        return node

    def visit_Return(self, node: ast.Return) -> ast.AST:
        return ast.copy_location(ast.Break(), node)


def instantiate(ks: KernelSource, prefix: str, argmap: dict[str, str], global_alias: dict[str, str],
                indent: str) -> list[str]:
    """The kernel body as source lines at ``indent``, arguments replaced by ``argmap`` names,
    locals prefixed, globals renamed to their aliases, integer constants replaced by their values."""
    mapping = {name: f"{prefix}{name}" for name in ks.locals}
    mapping.update(argmap)
    mapping.update(global_alias)
    body = [_Rename(mapping, ks.constants).visit(ast.parse(ast.unparse(s)).body[0]) for s in ks.body]
    text = "\n".join(ast.unparse(ast.fix_missing_locations(s)) for s in body) if body else "pass"
    if ks.needs_loop:
        text = f"for {prefix}once in range(1):\n" + textwrap.indent(text, "    ")
    return [indent + line for line in text.splitlines()]


# -- partial evaluation of a schedule segment ------------------------------------------------------
# Inside a segment every view's length is known when the source is generated. Folding the lengths
# and the integer arithmetic on them, unrolling the loops over them and dropping the branches they
# decide leaves the kernels' element accesses at constant indices, which the code generator then
# turns into local variables (scalar replacement: see codegen._Gen.scalarize).

UNROLL_MAX = int(os.environ.get("BLOCKSIM_UNROLL_MAX", "16"))   # iterations; longer loops stay loops

_INT_OPS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
            ast.FloorDiv: lambda a, b: a // b if b else None, ast.Mod: lambda a, b: a % b if b else None,
            ast.LShift: lambda a, b: a << b if 0 <= b < 64 else None,
            ast.RShift: lambda a, b: a >> b if 0 <= b < 64 else None,
            ast.BitAnd: lambda a, b: a & b, ast.BitOr: lambda a, b: a | b, ast.BitXor: lambda a, b: a ^ b}
_UNARY_OPS = {ast.USub: lambda a: -a, ast.UAdd: lambda a: +a, ast.Not: lambda a: not a}
_CMP_OPS = {ast.Eq: lambda a, b: a == b, ast.NotEq: lambda a, b: a != b, ast.Lt: lambda a, b: a < b,
            ast.LtE: lambda a, b: a <= b, ast.Gt: lambda a, b: a > b, ast.GtE: lambda a, b: a >= b}


def _int(node) -> int | bool | None:
    if isinstance(node, ast.Constant) and type(node.value) in (int, bool):
        return node.value
    return None


class _Subst(ast.NodeTransformer):
    """Known integers in, integer constant expressions folded (floats are left alone)."""

    def __init__(self, env: dict[str, int], sizes: dict[str, int]):
        self.env, self.sizes = env, sizes

    def visit_Name(self, node):
        if isinstance(node.ctx, ast.Load) and node.id in self.env:
            return ast.copy_location(ast.Constant(self.env[node.id]), node)
        return node

    def visit_Attribute(self, node):
        if isinstance(node.value, ast.Name) and node.value.id in self.sizes and node.attr == "size" \
                and isinstance(node.ctx, ast.Load):
            return ast.copy_location(ast.Constant(self.sizes[node.value.id]), node)
        return self.generic_visit(node)

    def visit_Call(self, node):
        if isinstance(node.func, ast.Name) and node.func.id == "len" and node.func.id not in self.env \
                and len(node.args) == 1 and not node.keywords and isinstance(node.args[0], ast.Name) \
                and node.args[0].id in self.sizes:
            return ast.copy_location(ast.Constant(self.sizes[node.args[0].id]), node)
        return self.generic_visit(node)

    def visit_BinOp(self, node):
        self.generic_visit(node)
        a, b = _int(node.left), _int(node.right)
        op = _INT_OPS.get(type(node.op))
        if a is not None and b is not None and op is not None:
            v = op(a, b)
            if v is not None:
                return ast.copy_location(ast.Constant(v), node)
        return node

    def visit_UnaryOp(self, node):
        self.generic_visit(node)
        a = _int(node.operand)
        op = _UNARY_OPS.get(type(node.op))
        if a is not None and op is not None:
            return ast.copy_location(ast.Constant(op(a)), node)
        return node

    def visit_Compare(self, node):
        self.generic_visit(node)
        vals = [_int(node.left)] + [_int(c) for c in node.comparators]
        if all(v is not None for v in vals) and all(type(op) in _CMP_OPS for op in node.ops):
            ok = all(_CMP_OPS[type(op)](a, b) for op, a, b in zip(node.ops, vals, vals[1:]))
            return ast.copy_location(ast.Constant(ok), node)
        return node

    def visit_BoolOp(self, node):
        self.generic_visit(node)
        vals = [_int(v) for v in node.values]
        if all(type(v) is bool for v in vals):
            v = all(vals) if isinstance(node.op, ast.And) else any(vals)
            return ast.copy_location(ast.Constant(v), node)
        return node

    def visit_IfExp(self, node):
        self.generic_visit(node)
        c = _int(node.test)
        if c is not None:
            return node.body if c else node.orelse
        return node


def _stored_names(nodes) -> set[str]:
    out = set()
    for n in nodes:
        for x in ast.walk(n):
            if isinstance(x, ast.Name) and isinstance(x.ctx, (ast.Store, ast.Del)):
                out.add(x.id)
    return out


def _breaks(stmts) -> bool:
    """Whether a ``break`` or ``continue`` in ``stmts`` leaves or continues the enclosing loop."""
    for s in stmts:
        if isinstance(s, (ast.Break, ast.Continue)):
            return True
        if isinstance(s, ast.If) and (_breaks(s.body) or _breaks(s.orelse)):
            return True
        if isinstance(s, (ast.For, ast.While)) and _breaks(s.orelse):
            return True
    return False


class _Folder:
    def __init__(self, sizes: dict[str, int]):
        self.sizes = sizes

    def expr(self, e, env):
        return _Subst(env, self.sizes).visit(e)

    def target(self, t, env):
        """A store target: names untouched, the subexpressions of subscripts and attributes folded."""
        if isinstance(t, ast.Subscript):
            t.value = self.target(t.value, env) if not isinstance(t.value, ast.Name) else t.value
            t.slice = self.expr(t.slice, env)
        elif isinstance(t, (ast.Tuple, ast.List)):
            t.elts = [self.target(x, env) for x in t.elts]
        elif isinstance(t, ast.Starred):
            t.value = self.target(t.value, env)
        elif isinstance(t, ast.Attribute):
            t.value = self.expr(t.value, env)
        return t

    def stmts(self, stmts, env: dict[str, int]) -> list:
        out: list = []
        for s in stmts:
            out += self.stmt(s, env)
        return out

    def stmt(self, s, env):
        if isinstance(s, ast.Assign):
            s.value = self.expr(s.value, env)
            v = _int(s.value)
            for t in s.targets:
                for name in _stored_names([t]):
                    env.pop(name, None)
            s.targets = [self.target(t, env) for t in s.targets]
            if v is not None:
                for t in s.targets:
                    if isinstance(t, ast.Name):
                        env[t.id] = v
            return [s]
        if isinstance(s, ast.AugAssign):
            s.value = self.expr(s.value, env)
            for name in _stored_names([s.target]):
                env.pop(name, None)
            s.target = self.target(s.target, env)
            return [s]
        if isinstance(s, ast.Expr):
            s.value = self.expr(s.value, env)
            return [s]
        if isinstance(s, ast.If):
            s.test = self.expr(s.test, env)
            c = _int(s.test)
            if c is not None:
                return self.stmts(s.body if c else s.orelse, env)
            e1, e2 = dict(env), dict(env)
            s.body = self.stmts(s.body, e1) or [ast.Pass()]
            s.orelse = self.stmts(s.orelse, e2)
            env.clear()
            env.update({k: v for k, v in e1.items() if k in e2 and e2[k] == v and type(e2[k]) is type(v)})
            return [s]
        if isinstance(s, ast.For):
            return self.loop(s, env)
        if isinstance(s, ast.While):
            for name in _stored_names(s.body + s.orelse):
                env.pop(name, None)
            s.test = self.expr(s.test, env)
            s.body = self.stmts(s.body, dict(env)) or [ast.Pass()]
            s.orelse = self.stmts(s.orelse, dict(env))
            for name in _stored_names(s.body + s.orelse):
                env.pop(name, None)
            return [s]
        if isinstance(s, (ast.Pass, ast.Break, ast.Continue)):
            return [s]
        for name in _stored_names([s]):      # anything else: left as it is
            env.pop(name, None)
        return [s]

    def loop(self, s: ast.For, env):
        it = self.expr(s.iter, env)
        args = it.args if isinstance(it, ast.Call) and isinstance(it.func, ast.Name) and it.func.id == "range" \
            and "range" not in env and not it.keywords else None
        vals = [_int(a) for a in args] if args is not None and 1 <= len(args) <= 3 else None
        if vals is not None and all(v is not None for v in vals) and isinstance(s.target, ast.Name) \
                and not s.orelse and (len(vals) < 3 or vals[2] != 0):
            r = range(*vals)
            if len(r) <= UNROLL_MAX:
                out, e = [], dict(env)
                for v in r:
                    e[s.target.id] = v
                    body = self.stmts(copy.deepcopy(s.body), e)
                    if _breaks(body):
                        break
                    out += body
                else:
                    env.clear()
                    env.update(e)
                    return out
        s.iter = it
        names = _stored_names([s.target] + s.body + s.orelse)
        for name in names:
            env.pop(name, None)
        s.body = self.stmts(s.body, dict(env)) or [ast.Pass()]
        s.orelse = self.stmts(s.orelse, dict(env))
        return [s]


def partial_eval(source: str, sizes: dict[str, int]) -> list[ast.stmt]:
    """The statements of ``source`` with the lengths ``sizes`` (array name -> length) folded, loops
    over constant ranges of at most ``UNROLL_MAX`` iterations unrolled and constant branches
    resolved."""
    return _Folder(sizes).stmts(ast.parse(source).body, {})
