"""Lookup-table blocks: 1-D table (linear, nearest or previous) and 2-D table (bilinear).

Breakpoint and table values are ordinary parameters (changeable at run time); their
lengths/shape are fixed when the diagram is compiled.
"""
from __future__ import annotations

import numpy as np

from blocksim.block import Block, In, Out, Param, ParamError
from blocksim.registry import register

_METHODS = ("linear", "nearest", "previous")
_EXTRAP = ("clip", "linear")


def _breakpoints(name: str, values) -> np.ndarray:
    bp = np.atleast_1d(np.asarray(values, dtype=float)).ravel()
    if bp.size == 0:
        raise ParamError(f"parameter '{name}' must have at least one value")
    if not np.all(np.isfinite(bp)):
        raise ParamError(f"parameter '{name}' must contain finite numbers")
    bad = np.nonzero(np.diff(bp) <= 0.0)[0]
    if bad.size:
        i = int(bad[0])
        raise ParamError(f"parameter '{name}' must be strictly increasing: element {i + 1} ({bp[i + 1]:g}) "
                         f"does not exceed element {i} ({bp[i]:g})")
    return bp


@register
class Lookup1D(Block):
    """1-D lookup table (Simulink's 1-D Lookup Table), applied to each input element.

    Equations: with breakpoints b_0 < … < b_{N-1} and table values t_0 … t_{N-1}, for each
    element: 'linear': y = t_k + (u - b_k)·(t_{k+1} - t_k)/(b_{k+1} - b_k) for
    b_k <= u <= b_{k+1} (numpy.interp); outside [b_0, b_{N-1}] 'clip' gives the end value and
    'linear' extends the first/last segment. 'nearest': t_k of the closest breakpoint (a tie
    takes the upper one). 'previous': t_k of the largest b_k <= u. 'nearest' and 'previous'
    always clip. A single breakpoint gives a constant.
    """

    type_name = "lookup.Lookup1D"
    params = {
        "breakpoints": Param("vector", required=True, table=True, doc="input values, strictly increasing"),
        "table": Param("vector", required=True, table=True, doc="output values, one per breakpoint"),
        "method": Param("choice", "linear", choices=_METHODS, structural=True,
                        doc="'linear' interpolation, 'nearest' breakpoint or 'previous' breakpoint (flat)"),
        "extrapolation": Param("choice", "clip", choices=_EXTRAP, structural=True,
                               doc="outside the breakpoints: 'clip' to the end values or 'linear'"),
    }
    inputs = {"u": In(doc="table input")}
    outputs = {"y": Out(width="u", doc="table output")}

    def __init__(self, name, values):
        super().__init__(name, values)
        self._check()

    def _check(self) -> tuple[np.ndarray, np.ndarray]:
        v = self.values
        bp = _breakpoints("breakpoints", v["breakpoints"])
        tab = np.atleast_1d(np.asarray(v["table"], dtype=float)).ravel()
        if tab.size != bp.size:
            raise ParamError(f"parameter 'table' has {tab.size} values but 'breakpoints' has {bp.size}; "
                             "they must have the same length")
        if v["extrapolation"] == "linear" and v["method"] != "linear":
            raise ParamError(f"parameter 'extrapolation': 'linear' needs method 'linear', got {v['method']!r}")
        return bp, tab

    def pack(self):
        bp, tab = self._check()
        head = [float(_METHODS.index(self.values["method"])), float(_EXTRAP.index(self.values["extrapolation"])),
                float(bp.size)]
        return np.concatenate([head, bp, tab])

    # p = [method, extrapolation, N, breakpoints[N], table[N]]
    @staticmethod
    def output(t, x, z, u, p, y):
        method = p[0]
        extrap = p[1]
        n = int(p[2])
        ob = 3
        ot = 3 + n
        for i in range(y.size):
            v = u[i]
            if n == 1:
                y[i] = p[ot]
                continue
            # segment k with b_k <= v < b_{k+1}, limited to 0 … n-2
            if v <= p[ob]:
                k = 0
            elif v >= p[ob + n - 1]:
                k = n - 2
            else:
                lo = 0
                hi = n - 1
                while hi - lo > 1:
                    mid = (lo + hi) // 2
                    if p[ob + mid] <= v:
                        lo = mid
                    else:
                        hi = mid
                k = lo
            b0 = p[ob + k]
            b1 = p[ob + k + 1]
            t0 = p[ot + k]
            t1 = p[ot + k + 1]
            if method == 0.0:
                if extrap == 0.0:
                    v = min(max(v, p[ob]), p[ob + n - 1])
                y[i] = t0 + (v - b0) * (t1 - t0) / (b1 - b0)
            elif method == 1.0:
                if v - b0 < b1 - v:
                    y[i] = t0
                else:
                    y[i] = t1
            else:
                if v < b1:
                    y[i] = t0
                else:
                    y[i] = t1


@register
class Lookup2D(Block):
    """2-D lookup table with bilinear interpolation (Simulink's 2-D Lookup Table), elementwise.

    Equations: inputs are first clipped to [r_0, r_{R-1}] and [c_0, c_{C-1}]; with
    r_i <= u_row <= r_{i+1}, c_j <= u_col <= c_{j+1}, f = (u_row - r_i)/(r_{i+1} - r_i) and
    g = (u_col - c_j)/(c_{j+1} - c_j):
    y = (1-f)(1-g)·T[i,j] + (1-f)g·T[i,j+1] + f(1-g)·T[i+1,j] + fg·T[i+1,j+1],
    ``table`` T of shape (R, C). A single breakpoint along an axis makes y constant along it.
    """

    type_name = "lookup.Lookup2D"
    params = {
        "row_breakpoints": Param("vector", required=True, table=True, doc="breakpoints of u_row, strictly increasing"),
        "col_breakpoints": Param("vector", required=True, table=True, doc="breakpoints of u_col, strictly increasing"),
        "table": Param("matrix", required=True, table=True, doc="table values, one row per row breakpoint"),
    }
    inputs = {
        "u_row": In(doc="row input, looked up in ``row_breakpoints``"),
        "u_col": In(width="u_row", doc="column input, looked up in ``col_breakpoints``"),
    }
    outputs = {"y": Out(width="u_row", doc="table output")}

    def __init__(self, name, values):
        super().__init__(name, values)
        self._check()

    def _check(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rb = _breakpoints("row_breakpoints", self.values["row_breakpoints"])
        cb = _breakpoints("col_breakpoints", self.values["col_breakpoints"])
        tab = np.asarray(self.values["table"], dtype=float)
        if tab.shape != (rb.size, cb.size):
            raise ParamError(f"parameter 'table' must have shape {rb.size}x{cb.size} (row x column breakpoints), "
                             f"got {tab.shape[0]}x{tab.shape[1]}")
        return rb, cb, tab

    def configure(self, in_widths):
        out = super().configure(in_widths)
        if out.get("y") is None:
            out["y"] = in_widths.get("u_col")
        return out

    def pack(self):
        rb, cb, tab = self._check()
        return np.concatenate([[float(rb.size), float(cb.size)], rb, cb, tab.ravel()])

    # p = [R, C, row breakpoints[R], col breakpoints[C], table[R*C] row-major]
    @staticmethod
    def output(t, x, z, u, p, y):
        nr = int(p[0])
        nc = int(p[1])
        orb = 2
        ocb = 2 + nr
        ot = 2 + nr + nc
        n = y.size
        for e in range(n):
            # row axis
            v = min(max(u[e], p[orb]), p[orb + nr - 1])
            i = 0
            f = 0.0
            if nr > 1:
                lo = 0
                hi = nr - 1
                while hi - lo > 1:
                    mid = (lo + hi) // 2
                    if p[orb + mid] <= v:
                        lo = mid
                    else:
                        hi = mid
                i = lo
                f = (v - p[orb + i]) / (p[orb + i + 1] - p[orb + i])
            i1 = i + 1 if nr > 1 else i
            # column axis
            w = min(max(u[n + e], p[ocb]), p[ocb + nc - 1])
            j = 0
            g = 0.0
            if nc > 1:
                lo = 0
                hi = nc - 1
                while hi - lo > 1:
                    mid = (lo + hi) // 2
                    if p[ocb + mid] <= w:
                        lo = mid
                    else:
                        hi = mid
                j = lo
                g = (w - p[ocb + j]) / (p[ocb + j + 1] - p[ocb + j])
            j1 = j + 1 if nc > 1 else j
            y[e] = ((1.0 - f) * (1.0 - g) * p[ot + i * nc + j] + (1.0 - f) * g * p[ot + i * nc + j1]
                    + f * (1.0 - g) * p[ot + i1 * nc + j] + f * g * p[ot + i1 * nc + j1])
