"""Many copies of one compiled simulation advanced together: :class:`Batch` holds one memory per
member (signals, states, parameters), each member at its own step, and advances all of them in
one call of the schedule's ``advance_batch`` (numba ``prange``, one member per thread).

This is the engine's part of parallel episodes: a trainer resets members with their own seeds
and scenario draws, writes each member's inputs into its own memory (an agent's weights and
noise table are parameters), advances them all, and reads what each recorded. A member computes
exactly what the same steps of :meth:`Simulation.advance` compute, bit for bit: the same
compiled step loop runs on its memory.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .errors import DiagramError, SimulationError
from .layout import Node
from .simulation import Simulation, _seed

REGIONS = ("sig", "x", "z", "p")


class Batch:
    """``size`` members of the compiled ``sim``, each a copy of its memory as it is now (state,
    step and parameters); ``sim`` itself is not changed by the batch.

    Args:
        sim: the compiled simulation whose schedule the members run.
        size: the number of members (at least 1).
    """

    def __init__(self, sim: Simulation, size: int) -> None:
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"a batch needs at least one member, got {size!r}")
        self.sim = sim
        self.size = size
        self.mem = np.repeat(sim.mem[None, :], size, axis=0)
        #: each member's current step (its time is ``k * dt``)
        self.k = np.full(size, sim.k, dtype=np.int64)
        self.seeds = [sim.seed] * size
        self._no_log = np.zeros((1, 1))

    def _member(self, member: int) -> int:
        if isinstance(member, bool) or not isinstance(member, (int, np.integer)) or not 0 <= member < self.size:
            raise IndexError(f"no batch member {member!r} (members 0 to {self.size - 1})")
        return int(member)

    def _node(self, path: str) -> Node:
        node = self.sim._by_path.get(path)
        if node is None:
            raise KeyError(f"no block '{path}'")
        return node

    def reset(self, member: int, seed: int | None = None, params: dict[str, Any] | None = None) -> None:
        """Member ``member`` back to t = 0 with ``params`` (as :meth:`Simulation.set_params` takes
        them, on top of the simulation's overrides; initial conditions included) and ``seed``
        (default: the diagram's), exactly as ``sim.set_params(params); sim.reset(seed)`` would
        start ``sim``."""
        b = self._member(member)
        sim, m = self.sim, self.sim.module
        seed = sim.model.seed if seed is None else _seed(seed)
        try:
            p, changed = sim._packed_for({**sim.overrides, **(params or {})})
        except DiagramError as exc:
            raise SimulationError(f"batch member {b}: {exc.message}") from None
        except SimulationError as exc:
            raise SimulationError(f"batch member {b}: {exc}") from None
        sig, x, z = sim._initial_states(seed, {node.path: new for node, new in changed})
        mem = self.mem[b]
        mem[m.O_P:m.O_P + m.N_P] = p
        mem[m.O_SIG:m.O_SIG + m.N_SIG], mem[m.O_X:m.O_X + m.N_X], mem[m.O_Z:m.O_Z + m.N_Z] = sig, x, z
        self.k[b] = 0
        self.seeds[b] = seed
        m.chunk(0, 0, sim.dt, mem, self._no_log, False, 1)      # the outputs at t = 0

    def advance(self, n_steps: int) -> None:
        """Advance every member by ``n_steps`` base steps from its own step, in one parallel call;
        signals then hold each member's outputs at its new time."""
        if n_steps <= 0:
            return
        self.sim.module.advance_batch(self.k, int(n_steps), self.sim.dt, self.mem, self._no_log)
        self.k += int(n_steps)

    def view(self, member: int, path: str, region: str) -> np.ndarray:
        """A live view of block ``path``'s ``region`` in member ``member``'s memory: ``"sig"`` its
        outputs, ``"x"`` / ``"z"`` its continuous / discrete states, ``"p"`` its packed parameters
        (write an agent's weights or noise there; the next :meth:`advance` reads them)."""
        b = self._member(member)
        if region not in REGIONS:
            raise ValueError(f"region must be one of {', '.join(REGIONS)}, got {region!r}")
        node, m = self._node(path), self.sim.module
        base = {"sig": m.O_SIG, "x": m.O_X, "z": m.O_Z, "p": m.O_P}[region]
        a, e = {"sig": node.y_slice, "x": node.x_slice, "z": node.z_slice, "p": node.p_slice}[region]
        return self.mem[b, base + a:base + e]

    def signal(self, member: int, name: str) -> np.ndarray:
        """The current value of output ``name`` (``block.port``) of member ``member``; a copy."""
        b = self._member(member)
        sl = self.sim._signal_slice(name)
        m = self.sim.module
        return self.mem[b, m.O_SIG + sl.start:m.O_SIG + sl.stop].copy()
