"""Routing blocks: mux, demux, selector."""
from __future__ import annotations

import numpy as np

from blocksim.block import Block, In, Out, Param, ParamError, WidthError
from blocksim.registry import register

from .helpers import copy_input


@register
class Mux(Block):
    """Concatenate the inputs into one vector.

    Equations: y = [u1; u2; …; uN].
    """

    type_name = "routing.Mux"
    params = {"n_inputs": Param("int", 2, min=1, structural=True, doc="number of input ports")}
    outputs = {"y": Out(width=1, doc="[u1, u2, …, uN], width Σ n_j")}

    def input_ports(self):
        return {f"u{j + 1}": In(doc=f"piece {j + 1} of y (``n_inputs`` ports)") for j in range(self.values["n_inputs"])}

    def configure(self, in_widths):
        widths = [in_widths.get(name) for name in self.input_ports()]
        return {"y": None if any(w is None for w in widths) else int(sum(widths))}

    output = staticmethod(copy_input)


@register
class Demux(Block):
    """Split a vector into consecutive pieces.

    Equations: y_k = u[o_k : o_k + w_k] with o_k = w_1 + … + w_{k−1}.
    The widths w_k come from ``widths`` when it is given (``n_outputs`` must then be 0 or
    len(widths)); otherwise u is split into ``n_outputs`` equal pieces (2 when ``n_outputs``
    is 0), and its width must be a multiple of that number.
    """

    type_name = "routing.Demux"
    params = {"widths": Param("vector", [], structural=True, doc="width of each output (empty: equal split)"),
              "n_outputs": Param("int", 0, min=0, structural=True,
                                 doc="number of equal-width outputs (0: len(widths), or 2 without widths)")}
    inputs = {"u": In(doc="the vector to split, width Σ w_k")}

    def __init__(self, name, values):
        super().__init__(name, values)
        ws = self.values["widths"]
        if ws.size:
            if np.any(ws < 1) or np.any(ws != np.round(ws)):
                raise ParamError(f"parameter 'widths' must hold positive integers, got {ws.tolist()}")
            n = self.values["n_outputs"]
            if n not in (0, ws.size):
                raise ParamError(f"parameter 'n_outputs' = {n} does not match 'widths', which has {ws.size} "
                                 "elements")

    def _n(self):
        ws = self.values["widths"]
        if ws.size:
            return int(ws.size)
        return self.values["n_outputs"] or 2

    def output_ports(self):
        return {f"y{k + 1}": Out(width=1, doc=f"piece {k + 1} of u: w_{k + 1} consecutive elements")
                for k in range(self._n())}

    def configure(self, in_widths):
        w = in_widths.get("u")
        ws = self.values["widths"]
        names = list(self.output_ports())
        if ws.size:
            total = int(ws.sum())
            if w is not None and w != total:
                raise WidthError("u", f"input 'u' has width {w} but 'widths' {[int(v) for v in ws]} add up to {total}")
            return {name: int(v) for name, v in zip(names, ws)}
        n = len(names)
        if w is None:
            return {name: None for name in names}
        if w % n:
            raise WidthError("u", f"input 'u' has width {w}, which does not split into {n} equal outputs")
        return {name: w // n for name in names}

    output = staticmethod(copy_input)


@register
class Selector(Block):
    """Pick elements of the input by 1-based index (Simulink's Selector).

    Equations: y_k = u[indices_k] with 1-based indices, 1 <= indices_k <= n (an index may repeat).
    """

    type_name = "routing.Selector"
    params = {"indices": Param("vector", [1.0], structural=True, doc="1-based indices of the selected elements")}
    inputs = {"u": In(doc="input vector")}
    outputs = {"y": Out(width=1, doc="the selected elements, len(indices) of them")}

    def __init__(self, name, values):
        super().__init__(name, values)
        self._check(None)

    def _check(self, w):
        idx = self.values["indices"]
        if idx.size == 0:
            raise ParamError("parameter 'indices' must have at least one element")
        if np.any(idx != np.round(idx)) or np.any(idx < 1):
            raise ParamError(f"parameter 'indices' must hold integers >= 1 (1-based), got {idx.tolist()}")
        if w is not None and np.any(idx > w):
            bad = int(idx[idx > w][0])
            raise WidthError("u", f"index {bad} of 'indices' is out of range for input 'u' of width {w} "
                                  "(indices are 1-based)")

    def configure(self, in_widths):
        self._check(in_widths.get("u"))
        return {"y": int(self.values["indices"].size)}

    def pack(self):
        self._check(self.in_widths.get("u"))
        return np.asarray(self.values["indices"], dtype=float) - 1.0

    @staticmethod
    def output(t, x, z, u, p, y):
        for i in range(y.size):
            y[i] = u[int(p[i])]
