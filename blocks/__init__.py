"""blocksim's block library. Importing this package registers every built-in block type.

One module per family: sources, math, logic, routing, discrete, continuous, lookup, sinks, ports.
"""
from . import sources, math, logic, routing, discrete, continuous, lookup, sinks, ports  # noqa: F401
