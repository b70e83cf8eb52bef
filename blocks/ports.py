"""Ports of a top-level diagram that Python writes from outside (for environments and co-simulation)."""
from __future__ import annotations

import numpy as np

from blocksim.block import CONSTANT, Block, Out, Param, WidthError
from blocksim.registry import register


@register
class Inport(Block):
    """External input: a value written from Python with ``Simulation.set_input``; held between writes.

    Equations: y = value written from outside.
    """

    type_name = "ports.Inport"
    params = {"width": Param("int", 1, min=1, structural=True, doc="signal width"),
              "value": Param("vector", 0.0, doc="value after reset (scalar or one per element)")}
    outputs = {"y": Out(width=1, doc="``width`` elements: the value last written (``value`` after reset)")}
    sample_time = CONSTANT
    external = True

    def configure(self, in_widths):
        w = self.values["width"]
        if self.values["value"].size not in (1, w):
            raise WidthError("value", f"'value' has {self.values['value'].size} elements, width is {w}")
        return {"y": w}

    def initial_output(self) -> np.ndarray:
        """The output after reset."""
        return np.broadcast_to(self.values["value"], (self.values["width"],)).astype(float)
