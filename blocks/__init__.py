"""blocksim's block library. Importing this package registers every built-in block type.

One module per family: sources, math, logic, routing, discrete, continuous, lookup, sinks, ports
(the general library), and for power electronics and traction: power (transformer, H-bridge,
PWM, DC link), supply (catenary, neutral-section sequencer), grid (SOGI, PLL, Park),
traction (train model, loads). ``helpers`` holds what the block modules share (parameter
checks, coefficient packing, the copy kernels); ``linear`` the common base of the continuous
and discrete transfer-function and state-space blocks.
"""
from . import sources, math, logic, routing, discrete, continuous, lookup, sinks, ports  # noqa: F401
from . import power, supply, grid, traction  # noqa: F401
