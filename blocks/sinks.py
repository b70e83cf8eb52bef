"""Sink blocks: terminator."""
from __future__ import annotations

from blocksim.block import Block, In
from blocksim.registry import register


@register
class Terminator(Block):
    """Absorb a signal that is not used elsewhere (no outputs, no computation).

    | port | direction | width | feedthrough | description |
    |---|---|---|---|---|
    | u | in | any | no | the ignored signal |

    Equations: none.
    """

    type_name = "sinks.Terminator"
    inputs = {"u": In(feedthrough=False)}
    outputs = {}
