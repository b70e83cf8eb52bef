"""Sink blocks: terminator."""
from __future__ import annotations

from blocksim.block import Block, In
from blocksim.registry import register


@register
class Terminator(Block):
    """Absorb a signal that is not used elsewhere (no outputs, no computation).

    Equations: none.
    """

    type_name = "sinks.Terminator"
    inputs = {"u": In(feedthrough=False, doc="the ignored signal")}
    outputs = {}
