"""The parts of the linear blocks that the continuous and the discrete flavour share.

``continuous.TransferFunction`` and ``discrete.TransferFunction`` (likewise the two
``StateSpace`` blocks) take the same parameters, check them the same way and have the same
ports; they differ in the variable (s or z), the kind of their states (continuous ``x`` or
discrete ``z``), the packed layout their kernels read and the kernels themselves, which each
subclass defines.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from blocksim.block import Block, In, Out, Param, WidthError

from .helpers import ss_matrices, ss_pack, tf_coefficients


class LinearBlock(Block):
    """A block whose state count follows from its parameters and input width; the states are
    continuous unless the class has ``discrete_states``."""

    def _set_states(self, count: int) -> None:
        if self.discrete_states:
            self.n_z = count
        else:
            self.n_x = count


class TransferFunctionBase(LinearBlock):
    """Shared by the transfer-function blocks: ``num``/``den`` in descending powers of
    ``variable``, one system of order len(den) − 1 per element of ``u``."""

    variable: ClassVar[str] = "s"
    outputs = {"y": Out(width="u", doc="output")}

    def __init__(self, name, values):
        super().__init__(name, values)
        tf_coefficients(values["num"], values["den"], self.variable)

    def coefficients(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """``(b, a, feedthrough)`` of :func:`blocks.helpers.tf_coefficients`."""
        return tf_coefficients(self.values["num"], self.values["den"], self.variable)

    def input_ports(self):
        _, _, feedthrough = self.coefficients()
        return {"u": In(feedthrough=feedthrough, doc="input")}

    def configure(self, in_widths):
        w = in_widths.get("u")
        if w is not None:
            self._set_states(w * (np.atleast_1d(self.values["den"]).size - 1))
        return {"y": w}


class StateSpaceBase(LinearBlock):
    """Shared by the state-space blocks: A, B, C, D and x0, packed as :func:`blocks.helpers.ss_pack`.
    ``scratch_per_state`` extra states per state (a discrete update's buffer)."""

    scratch_per_state: ClassVar[int] = 0
    params = {
        "A": Param("matrix", required=True, doc="state matrix, n x n"),
        "B": Param("matrix", required=True, doc="input matrix, n x m"),
        "C": Param("matrix", required=True, doc="output matrix, q x n"),
        "D": Param("matrix", 0.0, doc="feedthrough matrix, q x m (scalar 0: zeros)"),
        "x0": Param("vector", 0.0, doc="initial state, scalar or one per state"),
    }
    inputs = {"u": In(doc="input, width m (the columns of B)")}
    outputs = {"y": Out(width=1, doc="output, width q (the rows of C)")}

    def __init__(self, name, values):
        super().__init__(name, values)
        A, _, _, _ = ss_matrices(values)
        self._set_states((1 + self.scratch_per_state) * A.shape[0])

    def input_ports(self):
        _, _, _, D = ss_matrices(self.values)
        return {"u": In(width=int(np.asarray(self.values["B"]).shape[1]), feedthrough=bool(np.any(D != 0.0)),
                        doc=self.inputs["u"].doc)}

    def output_ports(self):
        return {"y": Out(width=int(np.asarray(self.values["C"]).shape[0]), doc=self.outputs["y"].doc)}

    def configure(self, in_widths):
        A, B, C, _ = ss_matrices(self.values)
        w = in_widths.get("u")
        if w is not None and w != B.shape[1]:
            raise WidthError("u", f"input 'u' must have width {B.shape[1]} (columns of B), got {w}")
        self._set_states((1 + self.scratch_per_state) * A.shape[0])
        return {"y": C.shape[0]}

    def pack(self):
        return ss_pack(*ss_matrices(self.values))
