"""Code generation: the Python source of one schedule for a layout, compiled with numba.

The source goes to a cache folder under a name that hashes the source itself and the source
files of every block kernel it calls, so numba's on-disk cache (which does not notice a
change in a called function in another file) never runs stale code.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import os
import sys
from types import ModuleType

import numba

from . import __version__
from .compiler import Layout, Node

_INLINE = os.environ.get("BLOCKSIM_INLINE", "always")
_KERNELS: dict[tuple[str, str, str], object] = {}


def kernel(module: str, qualname: str, which: str):
    """The numba-compiled kernel ``which`` of block class ``module.qualname`` (memoised)."""
    key = (module, qualname, which)
    if key not in _KERNELS:
        obj: object = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
        fn = inspect.getattr_static(obj, which)
        fn = fn.__func__ if isinstance(fn, staticmethod) else fn
        _KERNELS[key] = numba.njit(cache=True, nogil=True, inline=_INLINE, error_model="numpy")(fn)
    return _KERNELS[key]


def cache_root(cache_dir: str | None = None) -> str:
    """Where generated schedules live: ``cache_dir``, ``$BLOCKSIM_CACHE_DIR`` or ``~/.cache/blocksim``."""
    root = cache_dir or os.environ.get("BLOCKSIM_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "blocksim")
    os.makedirs(root, exist_ok=True)
    return root


def _sl(a: int, b: int) -> str:
    return f"{a}:{b}"


class _Gen:
    """Writes the schedule.

    Signals, states, parameters and scratch live in one float64 array ``mem`` at offsets fixed
    at compile time; every view a kernel needs is made once before the step loop. After one
    length check, LLVM then sees every access as a constant offset from one base pointer: it
    knows which accesses cannot alias, keeps values in registers, and unrolls the kernels'
    loops into straight-line code."""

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
        self.n_mem = self.off["work"] + 5 * self.n_work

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
        args = [self.sl("x", *node.x_slice), self.sl("z", *node.z_slice), u, self.sl("p", *node.p_slice)]
        if last:
            args.append(last)
        out.append(f"{ind}{self.kname(node, which)}(t, {', '.join(args)})  # {node.path}")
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
        out: list[str] = []
        for n in self.with_output():
            out += self.guarded(n, "output", ind, self.sl("sig", *n.y_slice))
        return out

    def minor(self, ind: str) -> list[str]:
        out: list[str] = []
        for n in self.with_output():
            if n.rate.kind == "continuous":
                out += self.call(n, "output", ind, self.sl("sig", *n.y_slice))
        return out

    def updates(self, ind: str) -> list[str]:
        out: list[str] = []
        for n in self.layout.nodes:
            if n.cls.update is not None and n.block.n_z and n.rate.kind != "continuous":
                out += self.guarded(n, "update", ind, None)
        return out

    def derivatives(self, ind: str, stage: int) -> list[str]:
        out: list[str] = []
        w = stage * self.n_work
        for n in self.layout.nodes:
            if n.cls.derivative is not None and n.block.n_x:
                a, b = n.x_slice
                out += self.call(n, "derivative", ind, self.sl("work", w + a, w + b))
        return out

    def solver(self, ind: str) -> list[str]:
        nx_ = self.layout.n_x
        if nx_ == 0:
            return []
        ox, ow, nw = self.off["x"], self.off["work"], self.n_work
        X = f"mem[{ox} + j]"
        K = [f"mem[{ow + s * nw} + j]" for s in range(5)]   # K[0] holds x at the step's start
        loop = f"{ind}for j in range({nx_}):"
        if self.layout.method == "ode1":
            return [*self.derivatives(ind, 1), loop, f"{ind}    {X} += dt * {K[1]}"]
        if self.layout.method == "ode2":
            return [*self.derivatives(ind, 1),
                    loop, f"{ind}    {K[0]} = {X}", f"{ind}    {X} = {K[0]} + dt * {K[1]}",
                    f"{ind}t = t1", *self.minor(ind), *self.derivatives(ind, 2),
                    loop, f"{ind}    {X} = {K[0]} + 0.5 * dt * ({K[1]} + {K[2]})"]
        return [*self.derivatives(ind, 1),
                loop, f"{ind}    {K[0]} = {X}", f"{ind}    {X} = {K[0]} + h * {K[1]}",
                f"{ind}t = t0 + h", *self.minor(ind), *self.derivatives(ind, 2),
                loop, f"{ind}    {X} = {K[0]} + h * {K[2]}",
                *self.minor(ind), *self.derivatives(ind, 3),
                loop, f"{ind}    {X} = {K[0]} + dt * {K[3]}",
                f"{ind}t = t1", *self.minor(ind), *self.derivatives(ind, 4),
                loop, f"{ind}    {X} = {K[0]} + dt / 6.0 * ({K[1]} + 2.0 * {K[2]} + 2.0 * {K[3]} + {K[4]})"]

    def prologue(self) -> list[str]:
        return [f"    if mem.shape[0] != N_MEM:",
                "        raise ValueError('the state array does not match the compiled layout')",
                *[f"    {name} = {expr}" for expr, name in self.views.items()]]

    def source(self) -> str:
        L = self.layout
        rates = self.rates
        cols = [j for s in L.log_signals for j in range(*s.sig)]
        ind = "        "
        body = [
            "    row = 0",
            "    lc = k0 % dec",
            "    h = 0.5 * dt",
            *[f"    c{i} = ({'k0' if o == 0 else f'k0 - {o}'}) % {n}" for i, (n, o) in enumerate(rates)],
            "    for i in range(n):",
            "        k = k0 + i",
            "        t0 = k * dt",
            "        t1 = (k + 1) * dt",
            "        t = t0",
            *[f"        h{i} = c{i} == 0" for i in range(len(rates))],
            *self.major(ind),
            "        if log_on:",
            "            if lc == 0:",
            "                log[row, 0] = t",
            *[f"                log[row, {c + 1}] = {self.at('sig', j)}" for c, j in enumerate(cols)],
            "                row += 1",
            "            lc += 1",
            "            if lc == dec:",
            "                lc = 0",
            *self.updates(ind),
            *self.solver(ind),
            *[line for i, (n, o) in enumerate(rates)
              for line in (f"        c{i} += 1", f"        if c{i} == {n}:", f"            c{i} = 0")],
            "    return row",
        ]
        chunk = ["@njit(cache=True, nogil=True, error_model='numpy')",
                 "def chunk(k0, n, dt, mem, log, log_on, dec):", *self.prologue(), *body]
        at_body = ["    t = k * dt",
                   *[f"    h{i} = (k - {o}) % {n} == 0" for i, (n, o) in enumerate(rates)],
                   *self.major("    "), "    return"]
        at = ["@njit(cache=True, nogil=True, error_model='numpy')",
              "def outputs_at(k, dt, mem):", *self.prologue(), *at_body]
        batch = [
            "@njit(cache=True, parallel=True, error_model='numpy')",
            "def chunk_batch(k0, n, dt, mem, log, log_on, dec, rows):",
            "    for b in prange(mem.shape[0]):",
            "        rows[b] = chunk(k0, n, dt, mem[b], log[b], log_on, dec)",
            "    return",
        ]
        o = self.off
        head = [
            f"# Generated by blocksim {__version__} for diagram '{L.model.name}' ({L.model.file}).",
            "# Do not edit: regenerated whenever the diagram or a block kernel changes.",
            "from numba import njit, prange",
            "from blocksim.codegen import kernel as _kernel",
            "",
            f"N_SIG, N_X, N_Z, N_P, N_UB, N_LOG = {L.n_sig}, {L.n_x}, {L.n_z}, {L.n_p}, {max(L.n_ub, 1)}, "
            f"{len(cols) + 1}",
            f"O_SIG, O_X, O_Z, O_P, O_UB, O_WORK = {o['sig']}, {o['x']}, {o['z']}, {o['p']}, {o['ub']}, {o['work']}",
            f"N_WORK, N_MEM = {self.n_work}, {self.n_mem}",
            "",
        ]
        kern = [f"{name} = _kernel({m!r}, {q!r}, {w!r})" for name, (m, q, w) in sorted(self.kernels.items())]
        return "\n".join(head + kern + ["", ""] + chunk + ["", ""] + at + ["", ""] + batch) + "\n"


def _kernel_files_digest(kernels: dict[str, tuple[str, str, str]]) -> str:
    h = hashlib.sha256()
    for module in sorted({m for m, _, _ in kernels.values()}):
        mod = importlib.import_module(module)
        try:
            src = inspect.getsource(mod)
        except (OSError, TypeError):
            src = module
        h.update(module.encode() + b"\0" + src.encode() + b"\0")
    return h.hexdigest()


def build_schedule(layout: Layout, cache_dir: str | None = None) -> tuple[ModuleType, str, str]:
    """Generate, write and import the schedule module; returns (module, source, digest)."""
    gen = _Gen(layout)
    source = gen.source()
    h = hashlib.sha256()
    h.update(source.encode())
    h.update(_kernel_files_digest(gen.kernels).encode())
    h.update(f"numba {numba.__version__} python {sys.version}".encode())
    digest = h.hexdigest()[:20]
    root = cache_root(cache_dir)
    mod_name = f"blocksim_schedule_{digest}"
    path = os.path.join(root, mod_name + ".py")
    if not os.path.exists(path):
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(source)
        os.replace(tmp, path)
    if mod_name in sys.modules:
        return sys.modules[mod_name], source, digest
    spec = importlib.util.spec_from_file_location(mod_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    spec.loader.exec_module(module)
    return module, source, digest
