"""Small helpers shared by the benchmark scripts: interleaved repeated timing and tables.

Nothing here asserts a timing: the scripts print what they measured, with the goals next to it.
"""
from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if REPO not in sys.path:          # run from anywhere: import blocksim and blocks from this checkout
    sys.path.insert(0, REPO)


@dataclass
class Contender:
    """One thing to time: ``fn()`` does ``steps`` simulation steps (or one unit of work)."""

    name: str
    fn: Callable[[], object]
    steps: int = 1
    times: list[float] = field(default_factory=list)

    @property
    def best(self) -> float:
        return min(self.times)

    @property
    def median(self) -> float:
        return statistics.median(self.times)

    def rate(self, which: str = "best") -> float:
        """Steps per second from the best (or median) time."""
        return self.steps / (self.best if which == "best" else self.median)


def blocksim_contenders(sim, stop: float, n: int, h5: str) -> list[Contender]:
    """The four ways of running blocksim that every benchmark times: ``run`` with the log in
    memory, in HDF5 and off, and the raw compiled loop writing ``n`` steps to a buffer."""
    m = sim.module
    buf = np.zeros((n + 2, m.N_LOG))

    def raw():
        sim.reset()
        return m.chunk(0, n, sim.dt, sim.mem, buf, True, 1)

    return [
        Contender("blocksim run, log in memory", lambda: sim.run(stop_time=stop, log=None), n),
        Contender("blocksim run, HDF5 log (gzip)", lambda: sim.run(stop_time=stop, log=h5), n),
        Contender("blocksim run, no log", lambda: sim.run(stop_time=stop, log=False), n),
        Contender("blocksim raw chunk (log to buffer)", raw, n),
    ]


def interleave(contenders: list[Contender], reps: int, warmup: int = 1) -> None:
    """Time every contender ``reps`` times, interleaved: each round runs each contender once,
    in an order rotated from round to round, so that slow phases of a noisy machine hit all of
    them alike. ``warmup`` untimed rounds first (JIT, caches, page faults)."""
    for _ in range(warmup):
        for c in contenders:
            c.fn()
    n = len(contenders)
    for r in range(reps):
        for j in range(n):
            c = contenders[(j + r) % n]
            t0 = time.perf_counter()
            c.fn()
            c.times.append(time.perf_counter() - t0)


def fmt_rate(x: float) -> str:
    if x >= 1e6:
        return f"{x / 1e6:8.2f} M"
    if x >= 1e3:
        return f"{x / 1e3:8.2f} k"
    return f"{x:8.2f}  "


def fmt_time(s: float) -> str:
    if s >= 1.0:
        return f"{s:8.3f} s "
    if s >= 1e-3:
        return f"{s * 1e3:8.3f} ms"
    return f"{s * 1e6:8.1f} us"


def rate_table(contenders: list[Contender], title: str) -> str:
    w = max(len(c.name) for c in contenders)
    lines = [title, f"  {'contender':<{w}}  {'steps':>9}  {'best time':>11}  {'median time':>11}  "
                    f"{'steps/s (best)':>15}  {'steps/s (median)':>16}  {'ns/step':>8}"]
    for c in contenders:
        lines.append(f"  {c.name:<{w}}  {c.steps:>9d}  {fmt_time(c.best):>11}  {fmt_time(c.median):>11}  "
                     f"{fmt_rate(c.rate('best')):>14}  {fmt_rate(c.rate('median')):>15}   "
                     f"{1e9 * c.best / c.steps:8.2f}")
    return "\n".join(lines)


def ratio_line(num: Contender, den: Contender, goal: float | None = None, label: str | None = None) -> str:
    """``num``'s speed over ``den``'s, from best and from median times (higher: ``num`` faster)."""
    rb = num.rate("best") / den.rate("best")
    rm = num.rate("median") / den.rate("median")
    text = f"  {label or (num.name + ' / ' + den.name)}: {rb:.3g} (best)  {rm:.3g} (median)"
    if goal is not None:
        text += f"   goal >= {goal:g}: {'met' if rb >= goal else 'MISSED'}"
    return text


def machine_line() -> str:
    import numba
    import numpy
    return (f"machine: {platform.machine()} {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"python {platform.python_version()}, numpy {numpy.__version__}, numba {numba.__version__}; "
            f"{time.strftime('%Y-%m-%d %H:%M')}")
