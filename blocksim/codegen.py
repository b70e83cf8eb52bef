"""Code generation: the Python source of one schedule for a layout, compiled with numba.

The source goes to a cache folder under a name that hashes the source itself and the source
files of every block kernel it calls, so numba's on-disk cache (which does not notice a
change in a called function in another file) never runs stale code.
"""
from __future__ import annotations

import ast
import atexit
import contextlib
import hashlib
import importlib
import importlib.util
import inspect
import os
import re
import shutil
import stat
import sys
import tempfile
import time
from dataclasses import dataclass, field
from types import ModuleType
from typing import Callable

import numba

from . import structure
from .errors import PathError
from .inliner import NotInlinable, instantiate, parse_kernel, partial_eval
from .layout import Layout, Node
from .nbutil import CacheWarning  # noqa: F401 - re-exported: the warning of an unusable cache
from .nbutil import NOALIAS, guard_cache, guard_module, raise_unswitch_threshold, warn_cache
from .version import __version__

SEGMENT_THRESHOLD = int(os.environ.get("BLOCKSIM_SEGMENT_THRESHOLD", "200"))  # lines, above: segments
SEGMENT_LINES = int(os.environ.get("BLOCKSIM_SEGMENT_LINES", "100"))          # lines per segment
SCALARIZE = os.environ.get("BLOCKSIM_SCALARIZE", "1") != "0"     # scalar replacement in segments


def _const_int(node) -> int | None:
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return node.value
    return None


_M = re.compile(r"m\d+")


def _m_names(node, ctx: type | None = None) -> set[int]:
    """The offsets of the scalar-replaced elements ``m<offset>`` that ``node`` names (only the
    loads or only the stores with ``ctx`` ast.Load or ast.Store)."""
    return {int(x.id[1:]) for x in ast.walk(node) if isinstance(x, ast.Name) and _M.fullmatch(x.id)
            and (ctx is None or isinstance(x.ctx, ctx))}


def _place(stmts: list, kinds: dict[int, str | None]) -> list:
    """Insert the loads and stores of a scalar-replaced segment: ``m<a> = mem[a]`` just before the
    first statement that uses element a, and the store back (``kinds[a]``: 'always', 'full' or
    None) just after the last; where every use lies in one branch of an ``if`` on a run-time
    value (a rate's hit flag), inside that branch, so that a controller's parameters are not
    loaded on the steps it does not run."""
    uses = [_m_names(st) for st in stmts]
    first: dict[int, int] = {}
    last: dict[int, int] = {}
    inner: dict[tuple[int, str], dict[int, str | None]] = {}
    for a, kind in kinds.items():
        idx = [i for i, u in enumerate(uses) if a in u]
        if not idx:
            continue
        st = stmts[idx[0]]
        if len(idx) == 1 and isinstance(st, ast.If) and a not in _m_names(st.test):
            in_body = any(a in _m_names(x) for x in st.body)
            in_else = any(a in _m_names(x) for x in st.orelse)
            if in_body != in_else:
                inner.setdefault((idx[0], "body" if in_body else "orelse"), {})[a] = kind
                continue
        first[a], last[a] = idx[0], idx[-1]
    for (i, branch), sub in inner.items():
        setattr(stmts[i], branch, _place(getattr(stmts[i], branch), sub))
    out: list = []
    for i, st in enumerate(stmts):
        out += [ast.parse(f"m{a} = mem[{a}]").body[0] for a in sorted(a for a, j in first.items() if j == i)]
        out.append(st)
    # the stores at the end of this statement list (nothing after the last use touches them)
    out += [ast.parse(f"mem[{a}] = m{a}").body[0] for a in sorted(last) if kinds[a] == "always"]
    full = [a for a in sorted(last) if kinds[a] == "full"]
    if full:
        out.append(ast.parse("if full:\n" + "".join(f"    mem[{a}] = m{a}\n" for a in full)).body[0])
    return out

# How kernels enter the schedule: 'source' pastes their bodies (fast to compile and to run),
# 'numba' calls them with numba's IR inlining, 'never' calls them (slow; for debugging).
INLINE_MODES = ("source", "numba", "never")
_KERNELS: dict[tuple[str, str, str], object] = {}


def inline_mode() -> str:
    mode = os.environ.get("BLOCKSIM_INLINE", "source")
    if mode not in INLINE_MODES:
        raise ValueError(f"BLOCKSIM_INLINE must be one of {', '.join(INLINE_MODES)}, got {mode!r}")
    return mode


def _kernel_function(module: str, qualname: str, which: str):
    obj: object = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    fn = inspect.getattr_static(obj, which)
    return fn.__func__ if isinstance(fn, staticmethod) else fn


def kernel(module: str, qualname: str, which: str):
    """The numba-compiled kernel ``which`` of block class ``module.qualname`` (memoised)."""
    key = (module, qualname, which)
    if key not in _KERNELS:
        inline = "never" if inline_mode() == "never" else "always"
        _KERNELS[key] = numba.njit(cache=True, nogil=True, inline=inline, error_model="numpy")(
            _kernel_function(module, qualname, which))
        guard_cache(_KERNELS[key])
    return _KERNELS[key]


def _default_root(cache_dir: str | None = None) -> str:
    return cache_dir or os.environ.get("BLOCKSIM_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "blocksim")


def _unusable(root: str) -> str | None:
    """Why ``root`` cannot hold this user's compile cache (None: it can). Created when missing; it
    must be a folder this process can write (tried, not guessed from the mode bits) and that no
    other user can write: numba loads its cache files with pickle, so whoever can write them can
    run code in every later run."""
    try:
        if os.path.lexists(root) and not os.path.isdir(root):
            return "not a folder"
        os.makedirs(root, exist_ok=True)
        for folder, what in ((root, "it"), (os.path.join(root, "__pycache__"), "its __pycache__")):
            if folder != root and not os.path.lexists(folder):
                continue
            st = os.stat(folder)
            if not stat.S_ISDIR(st.st_mode):
                return f"{what} is not a folder"
            if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
                return f"{what} belongs to another user"
            if st.st_mode & stat.S_IWOTH:
                return f"{what} is writable by every user"
        fd, probe = tempfile.mkstemp(prefix=".blocksim-probe-", dir=root)
        os.close(fd)
        os.remove(probe)
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


_ROOTS: dict[str, str] = {}      # a cache folder asked for -> the folder used (itself or a fallback)


def _fallback(root: str, cause: str) -> str:
    """A private temporary folder in place of the unusable cache folder ``root``, removed at exit,
    with one :class:`CacheWarning`; the same one for every later schedule of this process."""
    if root not in _ROOTS or _ROOTS[root] == root:
        try:
            tmp = tempfile.mkdtemp(prefix="blocksim-cache-")
        except OSError as exc:
            raise PathError(root, f"cannot use the compile cache folder ({cause}), nor a temporary one "
                                  f"({exc.strerror or exc}): set BLOCKSIM_CACHE_DIR to a writable folder") from None
        atexit.register(shutil.rmtree, tmp, ignore_errors=True)
        warn_cache(f"{root}: warning: cannot use the compile cache folder ({cause}): compiling in {tmp}, "
                   f"removed at exit (set BLOCKSIM_CACHE_DIR to a writable folder of your own)")
        _ROOTS[root] = tmp
    return _ROOTS[root]


def cache_root(cache_dir: str | None = None) -> str:
    """Where generated schedules live: ``cache_dir``, ``$BLOCKSIM_CACHE_DIR`` or ``~/.cache/blocksim``,
    created when missing; a private temporary folder (with a :class:`CacheWarning`) when that
    one cannot be used (not writable, not a folder, writable by other users)."""
    root = _default_root(cache_dir)
    if root not in _ROOTS:
        cause = _unusable(root)
        return _fallback(root, cause) if cause else _ROOTS.setdefault(root, root)
    return _ROOTS[root]


def _sl(a: int, b: int) -> str:
    return f"{a}:{b}"


class _Gen:
    """Writes the schedule.

    Signals, states, parameters and scratch live in one float64 array ``mem`` at offsets fixed
    at compile time; every view a kernel needs is made once before the step loop. After one
    length check, LLVM sees every access as a constant offset from one base pointer: it knows
    which of them cannot alias, forwards values between the blocks of one step, and unrolls the
    kernels' loops into straight-line code. Without log writes in the loop it also keeps the
    states in registers from step to step; with them it does not (see benchmarks/README.md)."""

    def __init__(self, layout: Layout):
        L = self.layout = layout
        self.kernels: dict[str, tuple[str, str, str]] = {}
        self.views: dict[str, str] = {}
        self.rates = sorted({(n.rate.period_ticks, n.rate.offset_ticks) for n in layout.nodes
                             if n.rate.kind == "discrete" and n.rate.period_ticks > 1})
        self.n_work = max(L.n_x, 1)
        self.off = {"sig": 0}
        self.off["x"] = L.n_sig
        self.off["z"] = self.off["x"] + L.n_x
        self.off["p"] = self.off["z"] + L.n_z
        self.off["ub"] = self.off["p"] + L.n_p
        self.off["work"] = self.off["ub"] + max(L.n_ub, 1)
        self.n_mem = self.off["work"] + 3 * self.n_work
        self.mode = inline_mode()
        self.sources: dict[tuple[str, str, str], object] = {}
        self.imports: dict[tuple[str, str], str] = {}
        self.sites = 0
        self.segments: list[tuple[str, list[str], str]] = []
        self.constants: dict[str, str] = {}
        self.constant_sizes: dict[str, int] = {}
        self.segmented = self._weight() > SEGMENT_THRESHOLD

    def _weight(self) -> int:
        """Roughly how many lines the step loop would have with every kernel pasted inline."""
        total = 0
        for n in self.layout.nodes:
            for which in ("output", "update", "derivative", "project"):
                if getattr(n.cls, which) is None:
                    continue
                src = self.kernel_source(n, which) if self.mode == "source" else None
                lines = len(ast.unparse(ast.Module(body=src.body, type_ignores=[])).splitlines()) if src else 1
                copies = 2 if (which == "output" and n.rate.kind == "continuous" and self.layout.n_x) else 1
                total += lines * copies + len(n.u_sources)
        return total

    def at(self, region: str, i: int) -> str:
        return f"mem[{self.off[region] + i}]"

    def sl(self, region: str, a: int, b: int) -> str:
        o = self.off[region]
        return self.view(f"mem[{o + a}:{o + b}]")

    def kname(self, node: Node, which: str) -> str:
        cls = node.cls
        name = f"K_{cls.__name__}_{which}"
        key = (cls.__module__, cls.__qualname__, which)
        while name in self.kernels and self.kernels[name] != key:
            name += "_"
        self.kernels[name] = key
        return name

    def view(self, expr: str) -> str:
        if expr not in self.views:
            self.views[expr] = f"v{len(self.views)}"
        return self.views[expr]

    def u_arg(self, node: Node, out: list[str], ind: str) -> str:
        if node.u_slice is not None:
            return self.sl("sig", *node.u_slice)
        if not node.u_sources:
            return self.sl("ub", 0, 0)
        pos = node.ub_slice[0]
        for a, b in node.u_sources:
            for j in range(b - a):
                out.append(f"{ind}{self.at('ub', pos + j)} = {self.at('sig', a + j)}")
            pos += b - a
        return self.sl("ub", *node.ub_slice)

    def call(self, node: Node, which: str, ind: str, last: str | None) -> list[str]:
        out: list[str] = []
        u = self.u_arg(node, out, ind)
        args = [self.sl("x", *node.x_slice), self.sl("z", *node.z_slice), u, self.p_arg(node)]
        if last:
            args.append(last)
        src = self.kernel_source(node, which) if self.mode == "source" else None
        if src is None:
            out.append(f"{ind}{self.kname(node, which)}(t, {', '.join(args)})  # {node.path}")
            return out
        self.sites += 1
        argmap = dict(zip(src.args, ["t", *args]))
        out.append(f"{ind}# {node.path}: {node.cls.type_name}.{which}")
        out += instantiate(src, f"_b{self.sites}_", argmap, self.global_aliases(src), ind)
        return out

    def p_arg(self, node: Node) -> str:
        """The parameters a kernel reads: a view of ``mem``, or, for a block whose every parameter
        is structural (a Sum's signs, a Mux's port count), a module-level constant array, whose
        values LLVM then folds into the code (a Sum of '+-' compiles to one subtraction)."""
        params = node.cls.params
        if not params or not all(spec.structural for spec in params.values()):
            return self.sl("p", *node.p_slice)
        name = f"_P{node.index}"
        if name not in self.constants:
            values = ", ".join(repr(float(v)) for v in node._packed)
            self.constants[name] = f"{name} = _np.array([{values}], dtype=_np.float64)  # {node.path}"
            self.constant_sizes[name] = len(node._packed)
        return name

    def kernel_source(self, node: Node, which: str):
        key = (node.cls.__module__, node.cls.__qualname__, which)
        if key not in self.sources:
            try:
                self.sources[key] = parse_kernel(_kernel_function(*key))
            except NotInlinable:
                self.sources[key] = None      # called instead; numba inlines its IR
        return self.sources[key]

    def global_aliases(self, src) -> dict[str, str]:
        out = {}
        for name in sorted(src.globals):
            key = (src.module, name)
            if key not in self.imports:
                self.imports[key] = f"_G{len(self.imports)}_{name}"
            out[name] = self.imports[key]
        return out

    def guard(self, node: Node) -> str | None:
        r = node.rate
        if r.kind == "discrete" and r.period_ticks > 1:
            return f"h{self.rates.index((r.period_ticks, r.offset_ticks))}"
        return None

    def guarded(self, node: Node, which: str, ind: str, last: str | None) -> list[str]:
        g = self.guard(node)
        if g:
            return [f"{ind}if {g}:"] + self.call(node, which, ind + "    ", last)
        return self.call(node, which, ind, last)

    # -- the phases of one step ----------------------------------------------------------------
    def with_output(self) -> list[Node]:
        return [n for n in self.layout.nodes if n.cls.output is not None and not n.external and n.block.out_widths]

    def major(self, ind: str) -> list[str]:
        return self.place([self.guarded(n, "output", "", self.sl("sig", *n.y_slice)) for n in self.with_output()],
                          ind)

    def minor(self, ind: str, only: set[str] | None = None) -> list[str]:
        """The continuous outputs at a solver stage: only those that a derivative or a projection
        reads, directly or through other continuous blocks (the major pass of the next step
        recomputes every output, so the others need not follow the stages)."""
        needed = self.stage_closure()
        return self.place([self.call(n, "output", "", self.sl("sig", *n.y_slice))
                           for n in self.with_output() if n.path in needed
                           and (only is None or n.path in only)], ind)

    def stage_closure(self) -> set[str]:
        if getattr(self, "_stage_closure", None) is None:
            cont = {n.path: n for n in self.with_output() if n.rate.kind == "continuous"}
            readers = [n for n in self.layout.nodes if n.block.n_x and (n.cls.derivative is not None
                                                                         or n.cls.project is not None)]
            need: set[str] = set()
            stack = [src for n in readers for src, _ in n.drivers.values()]
            while stack:
                path = stack.pop()
                if path in cont and path not in need:
                    need.add(path)
                    stack += [src for src, _ in cont[path].drivers.values()]
            self._stage_closure = need
        return self._stage_closure

    def modal_closure(self) -> set[str]:
        """The continuous blocks with mode states and every continuous block that reads them,
        directly or through others: the outputs that a change of mode can change."""
        cont = [n for n in self.with_output() if n.rate.kind == "continuous"]
        out = {n.path for n in cont if n.cls.update is not None and n.block.n_z}
        for n in cont:                     # sorted order: a reader comes after what it reads
            if any(src in out for src, _ in n.drivers.values()):
                out.add(n.path)
        return out

    def updates(self, ind: str) -> list[str]:
        # A continuous block may keep discrete "mode" states (a diode's conduction state, Simulink's
        # mode vector): its update runs once per base step, so the mode holds through the stages.
        return self.place([self.guarded(n, "update", "", self.sl("sig", *n.y_slice)) for n in self.layout.nodes
                           if n.cls.update is not None and n.block.n_z], ind)

    def derivatives(self, ind: str) -> list[str]:
        """Every continuous block's dx/dt into the DX row of the work area."""
        w = self.n_work
        items = []
        for n in self.layout.nodes:
            if n.cls.derivative is not None and n.block.n_x:
                a, b = n.x_slice
                items.append(self.call(n, "derivative", "", self.sl("work", w + a, w + b)))
        return self.place(items, ind)

    def projections(self, ind: str) -> list[str]:
        """Every ``project`` kernel after the step: the new state corrected in place, with the
        state at the start of the step (the X0 row of the work area) for reference."""
        items = []
        for n in self.layout.nodes:
            if n.cls.project is not None and n.block.n_x:
                a, b = n.x_slice
                items.append(self.call(n, "project", "", self.sl("work", a, b)))
        return self.place(items, ind)

    # -- segments --------------------------------------------------------------------------------
    def place(self, items: list[list[str]], ind: str) -> list[str]:
        """The calls of one phase, inline at ``ind``, or (for a large diagram) split into segment
        functions of bounded size: numba's compile time grows faster than linearly with the
        size of one function, and a hundred inlined blocks in one loop would take minutes."""
        if not self.segmented:
            return [ind + line for item in items for line in item]
        out: list[str] = []
        group: list[list[str]] = []
        size = 0
        for item in items:
            if group and size + len(item) > SEGMENT_LINES:
                out.append(ind + self.segment(group))
                group, size = [], 0
            group.append(item)
            size += len(item)
        if group:
            out.append(ind + self.segment(group))
        return out

    def segment(self, group: list[list[str]]) -> str:
        """A segment function for ``group``; its source is written by ``finish_segments`` once
        every segment is known (scalar replacement needs to know what the others read)."""
        name = f"segment{len(self.segments)}"
        lines = [line for item in group for line in item]
        used_h = sorted({int(i) for i in re.findall(r"\bh(\d+)\b", "\n".join(lines))})
        flags = "".join(f", h{i}" for i in used_h)
        self.segments.append((name, lines, flags))
        return f"{name}(t, k, base, part{flags})"

    def view_range(self, name: str) -> tuple[int, int]:
        """The [start, end) offsets in ``mem`` of the view called ``name``."""
        if len(getattr(self, "_ranges", ())) != len(self.views):
            self._ranges = {v: tuple(map(int, re.match(r"mem\[(\d+):(\d+)\]", e).groups()))
                            for e, v in self.views.items()}
        return self._ranges[name]

    def finish_segments(self, live: set[int]) -> list[list[str]]:
        """The source of every segment. With scalar replacement (``BLOCKSIM_SCALARIZE``, default
        on) each segment's element accesses at constant offsets of ``mem`` become local
        variables (``_place``: loaded before the first use, stored back after the last) and are
        stored back only where something else can read them (another segment, the log, a later call of the same
        segment, a state); a signal that only this segment reads is stored back only when the
        call's ``full`` flag is set (the outputs at the end of a chunk, which Python reads).
        Without it every block output of a stage was stored to ``mem`` and loaded again by the
        next block."""
        plans = [self.scalarize(lines) if SCALARIZE else None for _, lines, _ in self.segments]
        # every address that some segment may read before writing it (a value from outside)
        exposed = set(live)
        for plan in plans:
            if plan is not None:
                exposed |= plan["ue"] | plan["bound"]
        sig_end = self.off["x"]
        ub0, ub1 = self.off["ub"], self.off["work"]
        out = []
        for (name, lines, flags), plan in zip(self.segments, plans):
            head = ["@njit(cache=True, nogil=True, error_model='numpy')",
                    f"def {name}(t, k, base, full{flags}):", "    mem = _view(base, 0, N_MEM)"]
            if plan is None:
                text = "\n".join(lines)
                names = set(self.views.values())
                for i in sorted({int(i) for i in re.findall(r"\bv(\d+)\b", text) if f"v{i}" in names}):
                    a, b = self.view_range(f"v{i}")
                    head.append(f"    v{i} = _view(base, {a}, {b - a})")
                out.append([*head, *["    " + line for line in lines], "    return"])
                continue
            for v in sorted(plan["views"], key=lambda v: int(v[1:])):
                a, b = self.view_range(v)
                head.append(f"    {v} = _view(base, {a}, {b - a})")
            kinds = {}
            for a in plan["touched"]:
                local = a < sig_end or ub0 <= a < ub1
                if a not in plan["writes"]:
                    kinds[a] = None
                elif not local or a in exposed or a not in plan["defined"]:
                    kinds[a] = "always"
                else:
                    kinds[a] = "full" if a < sig_end else None
            stmts = _place(plan["tree"].body, kinds)
            body = ast.unparse(ast.fix_missing_locations(ast.Module(body=stmts, type_ignores=[]))).splitlines()
            out.append([*head, *["    " + line for line in body or ["pass"]], "    return"])
        return out

    def scalarize(self, lines: list[str]) -> dict | None:
        """Partially evaluate a segment's source (view lengths folded, short loops unrolled) and
        replace its accesses at constant offsets of ``mem`` by locals ``m<offset>``. Returns the
        new body and what it reads and writes, or None where the source does not parse."""
        sizes = {}
        names = set(self.views.values())
        for v in set(re.findall(r"\bv\d+\b", "\n".join(lines))) & names:
            a, b = self.view_range(v)
            sizes[v] = b - a
        for name, n in self.constant_sizes.items():
            sizes[name] = n
        try:
            stmts = partial_eval("\n".join(lines), sizes)
        except SyntaxError:
            return None
        mod = ast.Module(body=stmts, type_ignores=[])
        base = {v: self.view_range(v)[0] for v in sizes if v.startswith("v")}
        base["mem"] = 0
        n_mem = self.n_mem
        bound: set[int] = set()          # addresses some access reaches through memory
        parents = {}
        for node in ast.walk(mod):
            for child in ast.iter_child_nodes(node):
                parents[child] = node

        def addr(sub):
            if isinstance(sub, ast.Subscript) and isinstance(sub.value, ast.Name) and sub.value.id in base:
                i = _const_int(sub.slice)
                length = n_mem if sub.value.id == "mem" else sizes[sub.value.id]
                if i is not None and -length <= i < length:
                    return base[sub.value.id] + (i if i >= 0 else length + i)
            return None

        for node in ast.walk(mod):
            if isinstance(node, ast.Name) and node.id in base:
                par = parents.get(node)
                if isinstance(par, ast.Subscript) and par.value is node and addr(par) is not None:
                    continue
                if isinstance(par, ast.Attribute) and par.value is node and par.attr == "size":
                    continue
                if node.id == "mem":
                    return None         # mem used as a whole: leave the segment as it is
                a0 = base[node.id]
                bound.update(range(a0, a0 + sizes[node.id]))

        class Replace(ast.NodeTransformer):
            def visit_Subscript(self, node):
                a = addr(node)
                if a is not None and a not in bound:
                    return ast.copy_location(ast.Name(id=f"m{a}", ctx=node.ctx), node)
                return self.generic_visit(node)

            def visit_Assign(self, node):
                self.generic_visit(node)
                if len(node.targets) == 1 and isinstance(node.targets[0], ast.Name) \
                        and _M.fullmatch(node.targets[0].id):
                    node.value = ast.Call(func=ast.Name(id="float", ctx=ast.Load()), args=[node.value], keywords=[])
                return node

        mod = ast.fix_missing_locations(Replace().visit(mod))
        ue: set[int] = set()
        writes: set[int] = set()

        def m_loads(node):
            return _m_names(node, ast.Load)

        def m_stores(node):
            return _m_names(node, ast.Store)

        def flow(stmts, defined):
            for s in stmts:
                if isinstance(s, ast.If):
                    ue.update(a for a in m_loads(s.test) if a not in defined)
                    d1, d2 = flow(s.body, set(defined)), flow(s.orelse, set(defined))
                    defined = d1 & d2
                elif isinstance(s, (ast.For, ast.While)):
                    head = s.iter if isinstance(s, ast.For) else s.test
                    ue.update(a for a in m_loads(head) if a not in defined)
                    flow(s.body + s.orelse, set(defined))
                elif isinstance(s, ast.AugAssign):
                    ue.update(a for a in m_loads(s) | m_stores(s.target) if a not in defined)
                    writes.update(m_stores(s))
                    defined = defined | m_stores(s)
                else:
                    ue.update(a for a in m_loads(s) if a not in defined)
                    st = m_stores(s)
                    writes.update(st)
                    defined = defined | st
            return defined

        defined = flow(mod.body, set())
        touched = _m_names(mod)
        views = {x.id for x in ast.walk(mod) if isinstance(x, ast.Name) and x.id in sizes and x.id.startswith("v")}
        return dict(tree=mod, ue=ue, bound=bound, writes=writes, defined=defined, touched=touched, views=views)

    def solver(self, ind: str) -> list[str]:
        """One step of the fixed-step solver. The stages run in a loop so that the continuous
        blocks' outputs and derivatives appear once in the source whatever the method."""
        nx_ = self.layout.n_x
        if nx_ == 0:
            return []
        ox, ow, nw = self.off["x"], self.off["work"], self.n_work
        X, X0, DX, ACC = (f"mem[{ox} + j]", f"mem[{ow} + j]", f"mem[{ow + nw} + j]", f"mem[{ow + 2 * nw} + j]")
        loop = f"{ind}for j in range({nx_}):"
        i2 = ind + "    "
        method = self.layout.method
        proj = self.projections(ind)
        # Continuous blocks with mode states changed them in the updates: the continuous outputs
        # are evaluated again before the first stage, so that every stage sees the new modes.
        modal = self.modal_closure()
        if proj:
            # the projections see the end of the step
            proj = [f"{ind}t = t0 + dt", *proj]
        if method == "ode1":
            save = [loop, f"{ind}    {X0} = {X}"] if proj else []
            again = self.minor(ind, modal) if modal else []
            return [*save, *again, *self.derivatives(ind), loop, f"{ind}    {X} += dt * {DX}", *proj]
        # ode2 (Heun): k1 at t, k2 at t + dt from x0 + dt k1, weights 1/2 1/2
        # ode4 (classical RK4): k1..k4 at t, t + dt/2, t + dt/2, t + dt, weights 1 2 2 1 / 6
        stages, scale = (2, "0.5 * dt") if method == "ode2" else (4, "dt / 6.0")
        a = "dt" if method == "ode2" else "(h if s < 3 else dt)"
        w = "1.0" if method == "ode2" else "(1.0 if s == 0 or s == 3 else 2.0)"
        return [loop, f"{ind}    {X0} = {X}", f"{ind}    {ACC} = 0.0",
                f"{ind}for s in range({stages}):",
                f"{i2}if s > 0:",
                f"{i2}    a = {a}",
                f"{i2}    for j in range({nx_}):",
                f"{i2}        {X} = {X0} + a * {DX}",
                f"{i2}    t = t0 + a",
                *self.minor(i2 + "    "),
                *([f"{i2}else:", *self.minor(i2 + "    ", modal)] if modal else []),
                *self.derivatives(i2),
                f"{i2}ws = {w}",
                f"{i2}for j in range({nx_}):",
                f"{i2}    {ACC} += ws * {DX}",
                loop, f"{ind}    {X} = {X0} + {scale} * {ACC}", *proj]

    def prologue(self, body: list[str]) -> list[str]:
        text = "\n".join(body)
        used = {int(i) for i in re.findall(r"\bv(\d+)\b", text)}
        return ["    if mem.shape[0] != N_MEM:",
                "        raise ValueError('the state array does not match the compiled layout')",
                *(["    base = mem.ctypes.data"] if self.segmented else []),
                *[f"    {name} = {expr}" for expr, name in self.views.items() if int(name[1:]) in used]]

    def source(self) -> str:
        L = self.layout
        rates = self.rates
        cols = [j for s in L.log_signals for j in range(*s.sig)]
        major = self.major("")
        updates = self.updates("")
        solver = self.solver("")
        counters = [line for i, (n, o) in enumerate(rates)
                    for line in (f"c{i} += 1", f"if c{i} == {n}:", f"    c{i} = 0")]

        def loop(ind: str, logging: bool) -> list[str]:
            """The step loop, with or without the log writes: without them in its body LLVM
            keeps the states in registers from step to step (advance() runs about twice as fast)."""
            log = ["if lc == 0:",
                   "    log[row, 0] = t",
                   *[f"    log[row, {c + 1}] = {self.at('sig', j)}" for c, j in enumerate(cols)],
                   "    row += 1",
                   "lc += 1",
                   "if lc == dec:",
                   "    lc = 0"] if logging else []
            step = ["k = k0 + i", "t0 = k * dt", "t = t0", *[f"h{i} = c{i} == 0" for i in range(len(rates))],
                    *major, *log, *updates, *solver, *counters]
            return [f"{ind}for i in range(n):", *[ind + "    " + line for line in step]]

        # The segments' ``full`` flag: False in the loop, True for the outputs at the end, typed as
        # run-time booleans (as the compile workers type them): a literal False or True would make
        # numba compile every segment once for each value, in this process.
        flags = ["    part = n < 0", "    whole = not part"] if self.segmented else []
        body = [
            *flags,
            "    row = 0",
            "    lc = k0 % dec",
            "    h = 0.5 * dt",
            *[f"    c{i} = ({'k0' if o == 0 else f'k0 - {o}'}) % {n}" for i, (n, o) in enumerate(rates)],
            "    if log_on:",
            *loop("        ", True),
            "    else:",
            *loop("        ", False),
            # The outputs at the final time, after the loop: a conditional exit in the middle of
            # the loop body would also keep LLVM from holding the states in registers.
            "    k = k0 + n",
            "    t0 = k * dt",
            "    t = t0",
            *[f"    h{i} = c{i} == 0" for i in range(len(rates))],
            *["    " + re.sub(r"(segment\d+\(t, k, base), part", r"\1, whole", line) for line in major],
            "    return row",
        ]
        # noalias (mem and log never overlap) lets LLVM keep the states in registers across the
        # log stores. Not with segments: they reach mem through its address, not the argument.
        noalias = ", noalias=True" if NOALIAS and not self.segmented else ""
        chunk = [f"@njit(cache=True, nogil=True, error_model='numpy'{noalias})",
                 "def chunk(k0, n, dt, mem, log, log_on, dec):",
                 *self.prologue(body), *body]
        batch = [
            "@njit(cache=True, parallel=True, error_model='numpy')",
            "def chunk_batch(k0, n, dt, mem, log, log_on, dec, rows):",
            "    for b in prange(mem.shape[0]):",
            "        rows[b] = chunk(k0, n, dt, mem[b], log[b], log_on, dec)",
            "    return",
            "",
            "",
            "@njit(cache=True, parallel=True, error_model='numpy')",
            "def advance_batch(k0s, n, dt, mem, no_log):",
            "    # each member from its own step, without logging (blocksim.batch.Batch)",
            "    for b in prange(mem.shape[0]):",
            "        chunk(k0s[b], n, dt, mem[b], no_log, False, 1)",
            "    return",
        ]
        o = self.off
        head = [
            f"# Generated by blocksim {__version__} for diagram '{L.model.name}'.",
            "# Do not edit: regenerated whenever the diagram or a block kernel changes.",
            "import numpy as _np",
            "from numba import njit, prange",
            "from blocksim.codegen import kernel as _kernel",
            "from blocksim.nbutil import view as _view",
            *[f"from {m} import {name} as {alias}" for (m, name), alias in self.imports.items()],
            "",
            f"N_SIG, N_X, N_Z, N_P, N_UB, N_LOG = {L.n_sig}, {L.n_x}, {L.n_z}, {L.n_p}, {max(L.n_ub, 1)}, "
            f"{len(cols) + 1}",
            f"O_SIG, O_X, O_Z, O_P, O_UB, O_WORK = {o['sig']}, {o['x']}, {o['z']}, {o['p']}, {o['ub']}, {o['work']}",
            f"N_WORK, N_MEM = {self.n_work}, {self.n_mem}",
            "",
        ]
        kern = [f"{name} = _kernel({m!r}, {q!r}, {w!r})" for name, (m, q, w) in sorted(self.kernels.items())]
        # read outside the segments: the logged signals
        segs = [line for seg in self.finish_segments({j for j in cols}) for line in seg + ["", ""]]
        consts = list(self.constants.values())
        return "\n".join(head + kern + consts + ["", ""] + segs + chunk + ["", ""] + batch) + "\n"


def _kernel_files_digest(modules: set[str]) -> str:
    """A hash of the source files of every module whose kernels the schedule calls or pastes,
    so that a change anywhere in them (a helper, a constant) gives a new schedule."""
    h = hashlib.sha256()
    for module in sorted(modules):
        mod = importlib.import_module(module)
        try:
            src = inspect.getsource(mod)
        except (OSError, TypeError):
            src = module
        h.update(module.encode() + b"\0" + src.encode() + b"\0")
    return h.hexdigest()


@dataclass
class CompileInfo:
    """How a schedule came to be: ``status`` is ``"compiled"`` (numba compiled it in this
    process, ``reason`` says why: :func:`blocksim.structure.reason`), ``"cache"`` (loaded from
    numba's on-disk cache) or ``"process"`` (already loaded in this process); ``seconds``: the
    time of each stage (``layout``, ``generate``, ``import``, ``compile``), as far as known."""

    digest: str
    status: str
    reason: str = ""
    seconds: dict[str, float] = field(default_factory=dict)


_KERNEL_NAMES = ("output", "update", "derivative", "project")
_GENERATOR_FILES = ("codegen.py", "inliner.py", "nbutil.py", "layout.py", "version.py")


def _kernel_modules(layout: Layout) -> set[str]:
    """Every module whose code the schedule may call or paste: each block class's own module and
    the modules its kernels are defined in (a base class's)."""
    out = set()
    for node in layout.nodes:
        out.add(node.cls.__module__)
        for which in _KERNEL_NAMES:
            fn = getattr(node.cls, which, None)
            if fn is not None:
                out.add(getattr(fn, "__module__", None) or node.cls.__module__)
    return out


def _source_key(layout: Layout, kernels: str, settings: str) -> str:
    """A hash of everything the generated source depends on, without generating it: the generator's
    own files, the settings, and each placed block's class, rate, slices, wiring and (for a block
    whose parameters are all structural, pasted as constants) its packed numbers."""
    h = hashlib.sha256()
    here = os.path.dirname(os.path.abspath(__file__))
    for name in _GENERATOR_FILES:
        with open(os.path.join(here, name), "rb") as fh:
            h.update(fh.read())
    h.update(f"{kernels} {settings} {SCALARIZE} {layout.model.name!r} {layout.method} {layout.n_sig} {layout.n_x} "
             f"{layout.n_z} {layout.n_p} {layout.n_ub}".encode())
    for n in layout.nodes:
        r = n.rate
        structural = sorted((k, repr(getattr(n.block.values[k], "tolist", lambda: n.block.values[k])()))
                            for k, spec in n.cls.params.items() if spec.structural)
        h.update(repr((n.path, n.cls.__module__, n.cls.__qualname__, r.kind, r.period_ticks, r.offset_ticks,
                       n.in_ports and list(n.in_ports), n.out_ports, n.out_slices, n.y_slice, n.x_slice, n.z_slice,
                       n.p_slice, n.u_sources, n.u_slice, n.ub_slice, n.external, n.block.n_x, n.block.n_z,
                       n.block.out_widths, n.drivers, structural,
                       n._packed.tolist() if all(spec.structural for spec in n.cls.params.values()) else None)
                      ).encode())
    h.update(repr([(s.name, s.label, s.sig) for s in layout.log_signals]).encode())
    return h.hexdigest()[:24]


def _schedule_digest(source: str, kernels: str, settings: str) -> str:
    h = hashlib.sha256()
    h.update(source.encode())
    h.update(kernels.encode())
    h.update(settings.encode())
    return h.hexdigest()[:20]


def _indexed_source(root: str, key: str, kernels: str, settings: str) -> tuple[str, str] | None:
    """(digest, source) of the schedule generated before for source key ``key``, when the cache
    holds it intact (its text hashes to the digest the index names); None otherwise."""
    try:
        with open(os.path.join(root, f"source-{key}.txt"), encoding="ascii") as fh:
            digest = fh.read(64).strip()
        if not re.fullmatch(r"[0-9a-f]{20}", digest):
            return None
        path = os.path.join(root, f"blocksim_schedule_{digest}.py")
        if not stat.S_ISREG(os.stat(path).st_mode):
            return None
        with open(path, encoding="utf-8") as fh:
            source = fh.read()
    except (OSError, ValueError):
        return None
    return (digest, source) if _schedule_digest(source, kernels, settings) == digest else None


def _index_source(root: str, key: str, digest: str) -> None:
    """Record that source key ``key`` generates schedule ``digest`` (best effort: a cache that
    cannot hold it generates the source again next time)."""
    structure.write_quietly(os.path.join(root, f"source-{key}.txt"), digest + "\n")


def build_schedule(layout: Layout, cache_dir: str | None = None,
                   on_compile: Callable[[str], None] | None = None) -> tuple[ModuleType, str, str, CompileInfo]:
    """Generate, write and import the schedule module; returns (module, source, digest, info).
    ``on_compile(reason)`` is called before numba compiles a schedule that no cache holds (a
    large one's segments here, the step loop when the Simulation first calls it). A layout whose
    source key (:func:`_source_key`) the cache has seen reuses that source, verified against its
    digest, instead of generating it again."""
    t0 = time.perf_counter()
    kernels = _kernel_files_digest(_kernel_modules(layout))
    settings = (f"numba {numba.__version__} python {sys.version} inline {inline_mode()} "
                f"segments {SEGMENT_THRESHOLD} {SEGMENT_LINES} unswitch {raise_unswitch_threshold()} noalias {NOALIAS}")
    engine = f"kernels {kernels[:20]}, {settings}"
    key = _source_key(layout, kernels, settings)
    root = cache_root(cache_dir)
    hit = _indexed_source(root, key, kernels, settings)
    if hit is not None:
        digest, source = hit
    else:
        source = _Gen(layout).source()
        digest = _schedule_digest(source, kernels, settings)
    info = CompileInfo(digest, "process", seconds={"generate": time.perf_counter() - t0})
    mod_name = f"blocksim_schedule_{digest}"
    if mod_name in sys.modules:
        return sys.modules[mod_name], source, digest, info
    t1 = time.perf_counter()
    try:
        path = _cached_source(root, mod_name, source)
    except OSError as exc:          # the folder went bad since it was checked: a temporary one
        asked = _default_root(cache_dir)
        if root != asked:
            raise PathError(root, f"cannot write the compile cache: {exc.strerror or exc}") from None
        root = _fallback(asked, exc.strerror or str(exc))
        try:
            path = _cached_source(root, mod_name, source)
        except OSError as exc2:
            raise PathError(root, f"cannot write the compile cache: {exc2.strerror or exc2}") from None
    spec = importlib.util.spec_from_file_location(mod_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    # the verified source, compiled here: the file is not read again (nor a .pyc beside it)
    try:
        exec(compile(source, path, "exec"), module.__dict__)
    except BaseException:
        del sys.modules[mod_name]
        raise
    guard_module(module)
    info.seconds["import"] = time.perf_counter() - t1
    segments = [m.group(1) for m in _SEGMENT_DEF.finditer(source)]
    now = structure.describe(layout, engine)
    known = structure.known_structures(root, layout.model.file)
    if _in_numba_cache(module, ["chunk", *segments]):
        info.status = "cache"
    else:
        info.status, info.reason = "compiled", structure.reason(known, now)
        if on_compile is not None:
            on_compile(info.reason)
        t2 = time.perf_counter()
        _precompile_segments(module, path, mod_name, source)
        info.seconds["compile"] = time.perf_counter() - t2
    if not known or known[0] != now:
        structure.remember(root, layout.model.file, digest, now)
    if hit is None:
        _index_source(root, key, digest)
    return module, source, digest, info


def _cached_source(root: str, mod_name: str, source: str) -> str:
    """The path of ``mod_name``'s file in ``root``, holding exactly ``source``: a file that is
    missing, or differs (truncated, edited, not a regular file), is written again, to a
    temporary file beside it then renamed over it (a racing process sees the old file or the
    new one, never a part), with one :class:`CacheWarning` when there was one to replace.
    OSError when it cannot be written."""
    path = os.path.join(root, mod_name + ".py")
    data = source.encode("utf-8")
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            found: bytes | None = b""
        elif st.st_size != len(data):
            found = b""
        else:
            with open(path, "rb") as fh:
                found = fh.read(len(data) + 1)
    except FileNotFoundError:
        found = None
    except OSError:
        found = b""
    if found == data:
        return path
    fd, tmp = tempfile.mkstemp(prefix=f".{mod_name}.", suffix=".tmp", dir=root)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise
    if found is not None:
        warn_cache(f"{path}: warning: the cached schedule did not match its source (truncated or edited): "
                   f"written again")
    return path


_SEGMENT_DEF = re.compile(r"^def (segment\d+)\(t, k, base, full((?:, h\d+)*)\):", re.M)
_WORKER = """
import importlib.util, sys
from numba import types
from blocksim.nbutil import guard_module, raise_unswitch_threshold
raise_unswitch_threshold()
path, name = sys.argv[1], sys.argv[2]
spec = importlib.util.spec_from_file_location(name, path)
module = importlib.util.module_from_spec(spec)
sys.modules[name] = module            # as in the main process: numba records the module's name
with open(path, encoding="utf-8") as fh:   # compiled as the main process does: no .pyc read
    exec(compile(fh.read(), path, "exec"), module.__dict__)
guard_module(module)
for item in sys.argv[3:]:
    seg, flags = item.split(":")
    getattr(module, seg).compile((types.float64, types.int64, types.uint64) + (types.boolean,) * (1 + int(flags)))
"""


def compile_workers() -> int:
    """How many processes compile a new schedule's segments (``BLOCKSIM_COMPILE_WORKERS``; default
    the number of CPUs, at most 4; 0 or 1: compile them in this process)."""
    value = os.environ.get("BLOCKSIM_COMPILE_WORKERS")
    if value is None:
        return min(os.cpu_count() or 1, 4)
    try:
        return max(int(value), 0)
    except ValueError:
        raise ValueError(f"BLOCKSIM_COMPILE_WORKERS must be an integer, got {value!r}") from None


def _in_numba_cache(module: ModuleType, names: list[str]) -> bool:
    """Whether numba's on-disk cache holds these functions of ``module`` (wherever NUMBA_CACHE_DIR
    puts it); False when unsure."""
    try:
        return all(os.path.exists(getattr(module, name)._cache._cache_file._index_path) for name in names)
    except AttributeError:       # another numba's internals: assume not cached
        return False


def _precompile_segments(module: ModuleType, path: str, mod_name: str, source: str) -> None:
    """Compile the segment functions of a schedule that is not in numba's cache yet in parallel
    worker processes, which leave them in the on-disk cache; the step loop compiled here then
    loads them. numba compiles under a process-wide lock, so this is the only way to use more
    than one core, and the segments are most of a large diagram's compile time. Any failure
    leaves the work to this process, as without workers."""
    import subprocess   # here, not at the top: only a new large schedule starts workers
    found = list(_SEGMENT_DEF.finditer(source))
    workers = min(compile_workers(), len(found) // 2)
    if workers < 2:
        return
    if _in_numba_cache(module, [m.group(1) for m in found]):
        return                       # compiled before: numba loads them from its cache
    # (name, number of hit flags, size in characters up to the next segment)
    segs = [(m.group(1), m.group(2).count(","), nxt - m.start())
            for m, nxt in zip(found, [m.start() for m in found[1:]] + [len(source)])]
    shares: list[list[str]] = [[] for _ in range(workers)]
    load = [0] * workers
    for name, flags, size in sorted(segs, key=lambda x: -x[2]):   # largest first, to the least loaded
        j = load.index(min(load))
        shares[j].append(f"{name}:{flags}")
        load[j] += size
    # the workers import what this process imports (blocksim, the block modules) from where it does
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p and os.path.isdir(p)))
    procs = []
    try:
        for share in shares:
            procs.append(subprocess.Popen([sys.executable, "-c", _WORKER, path, mod_name, *share], env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        for proc in procs:
            proc.wait(timeout=600)
    except (OSError, subprocess.SubprocessError):
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
