"""Helpers to exercise one block's kernels outside a diagram (for unit tests of a block)."""
from __future__ import annotations

import re
from typing import Any

import numba
import numpy as np

from . import registry
from .block import Block, coerce_values, pad_parameters, parameter_capacity


class BlockHarness:
    """One configured block with its packed parameters and states, kernels callable directly.

    ``jit=True`` calls the numba-compiled kernels (what the schedule runs); ``False`` the Python ones.
    """

    def __init__(self, type_name: str, params: dict[str, Any] | None = None,
                 in_widths: dict[str, int] | None = None, period_s: float = 0.0, seed: int = 0,
                 jit: bool = True):
        cls = registry.lookup(type_name)
        self.block: Block = cls("harness", coerce_values(cls, dict(params or {})))
        ports = self.block.input_ports()
        widths = {name: (in_widths or {}).get(name, 1) for name in ports}
        out_widths = self.block.configure(widths)
        self.block.in_widths = widths
        self.block.out_widths = {k: (1 if v is None else v) for k, v in out_widths.items()}
        self.block.period_s = period_s
        packed = np.asarray(self.block.pack(), dtype=float).ravel()
        self.p = pad_parameters(packed, parameter_capacity(cls, packed.size))   # as the schedule lays it out
        self.x = np.asarray(self.block.initial_x(seed), dtype=float).copy()
        self.z = np.asarray(self.block.initial_z(seed), dtype=float).copy()
        self.n_y = sum(self.block.out_widths.values())
        wrap = numba.njit if jit else (lambda f: f)
        self._out = wrap(cls.output) if cls.output is not None else None
        self._upd = wrap(cls.update) if cls.update is not None else None
        self._der = wrap(cls.derivative) if cls.derivative is not None else None

    def _u(self, u: Any) -> np.ndarray:
        return np.atleast_1d(np.asarray(u if u is not None else [], dtype=float)).ravel()

    def output(self, t: float, u: Any = None) -> np.ndarray:
        """Outputs at time t for inputs u (all ports concatenated)."""
        y = np.zeros(self.n_y)
        if self._out is not None:
            self._out(float(t), self.x, self.z, self._u(u), self.p, y)
        return y

    def update(self, t: float, u: Any = None) -> None:
        """One discrete update (in place on ``self.z``), given the outputs at the same hit, as the
        schedule does."""
        if self._upd is not None:
            y = self.output(t, u)
            self._upd(float(t), self.x, self.z, self._u(u), self.p, y)

    def derivative(self, t: float, u: Any = None) -> np.ndarray:
        """dx/dt at time t."""
        dx = np.zeros(self.x.size)
        if self._der is not None:
            self._der(float(t), self.x, self.z, self._u(u), self.p, dx)
        return dx


#: A line a command prints on stderr before numba compiles a new schedule (cli.announce_compile).
COMPILE_NOTE = re.compile(r"^[^\n]*: compiling \([^\n]*\)\n", re.M)


def without_compile_notes(stderr: str) -> str:
    """``stderr`` of a blocksim command without its "NAME: compiling (why)" lines, for tests that
    check the rest of it exactly (whether a schedule compiles depends on the cache)."""
    return COMPILE_NOTE.sub("", stderr)
