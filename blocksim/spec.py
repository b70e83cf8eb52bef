"""The data a loaded diagram is made of: parameter scopes, leaf blocks, connections, subsystem
ports and the :class:`Diagram` that holds them, with subsystems flattened to blocks named
``sub/block``.

These types carry no behaviour beyond what their fields give: the load stages
(:mod:`blocksim.load`, :mod:`blocksim.flatten`, :mod:`blocksim.scenarios`) fill them in,
:mod:`blocksim.params` evaluates them and :mod:`blocksim.compiler` lays them out.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

from .block import Block
from .errors import Location


@dataclass
class Scope:
    """The parameters of one diagram file as included: its own definitions plus the overrides
    its parent passes (evaluated in the parent's scope)."""

    file: str
    definitions: Any                 # MarkedDict name -> raw value (or empty)
    overrides: dict[str, tuple[Any, "Scope | None", Location]] = field(default_factory=dict)
    parent: "Scope | None" = None
    path: str = ""                   # subsystem path ('' at top level)


@dataclass
class BlockSpec:
    """One leaf block after flattening."""

    path: str
    cls: type[Block]
    raw_params: dict[str, Any]
    param_locs: dict[str, Location]
    scope: Scope
    sample_time: Any
    sample_time_loc: Location
    loc: Location
    index: int                       # declaration order, for stable sorting
    param_key_locs: dict[str, Location] = field(default_factory=dict)   # where each parameter's name is


@dataclass(frozen=True)
class Endpoint:
    """``block.port``; ``block`` is a full path (a leaf block or a subsystem)."""

    block: str
    port: str | None
    inner: bool = field(default=False, compare=False)   # written as 'in.x'/'out.x' inside the subsystem

    def __str__(self) -> str:
        return f"{self.block}.{self.port}" if self.port else self.block


@dataclass
class Connection:
    """One source port driving one destination port, as written in a diagram file."""

    src: Endpoint
    dst: Endpoint
    loc: Location                        # the connection as written
    src_loc: Location | None = None      # where the source endpoint is written in it
    dst_loc: Location | None = None      # ... and the destination endpoint


@dataclass
class SubsystemPorts:
    """The ports a subsystem file declares (name -> width, None: inherited)."""

    inputs: dict[str, int | None]
    outputs: dict[str, int | None]
    loc: Location                       # the child file's 'ports' section
    block_loc: Location | None = None   # where the parent declares the subsystem block


@dataclass
class Diagram:
    """A loaded, checked and flattened diagram: everything its files say, before compilation."""

    name: str
    file: str
    text: str
    texts: dict[str, str]
    solver: dict[str, Any]
    log: dict[str, Any]
    seed: int
    scope: Scope
    blocks: dict[str, BlockSpec]
    connections: list[Connection]
    subsystems: dict[str, SubsystemPorts]
    top_ports: SubsystemPorts | None
    loc: Location
    metrics: dict[str, Any] = field(default_factory=dict)     # the 'metrics' section, scenario merged
    plots: dict[str, Any] = field(default_factory=dict)       # the 'plots' section (blocksim.metrics_spec)
    scenario: dict[str, Any] | None = None                    # name, file, description of the scenario
    overrides: dict[str, Any] = field(default_factory=dict)   # the overrides given to load(), used by compile()
    sections: dict[str, Any] = field(default_factory=dict)    # 'training' and 'environment', as parsed (with locations)

    def parameter_names(self) -> list[str]:
        """The names of the top-level diagram parameters (the scenario's drawn ones first)."""
        return list(self.scope.definitions.keys()) if isinstance(self.scope.definitions, dict) else []

    def structure_hash(self) -> str:
        """SHA-256 of all diagram texts (the top file and every included file)."""
        h = hashlib.sha256()
        for name in sorted(self.texts):
            h.update(name.encode() + b"\0" + self.texts[name].encode() + b"\0")
        return h.hexdigest()
