"""The layout of a compiled diagram: each leaf block placed in the schedule (:class:`Node`), the
logged signals and the array sizes (:class:`Layout`), as :mod:`blocksim.compiler` builds them
and :mod:`blocksim.codegen` and :mod:`blocksim.simulation` read them."""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Any

import networkx as nx

from .block import Block, In, Rate
from .spec import BlockSpec, Diagram, Endpoint


@dataclass
class Node:
    """One leaf block placed in the schedule."""

    path: str
    spec: BlockSpec
    block: Block
    in_ports: dict[str, In]
    out_ports: list[str]
    rate: Rate | None = None
    drivers: dict[str, tuple[str, str]] = field(default_factory=dict)   # in port -> (src path, src port)
    out_slices: dict[str, tuple[int, int]] = field(default_factory=dict)
    u_sources: list[tuple[int, int]] = field(default_factory=list)       # per input port: sig slice
    u_slice: tuple[int, int] | None = None   # contiguous sig slice when no gather is needed
    ub_slice: tuple[int, int] = (0, 0)        # gather buffer slice otherwise
    x_slice: tuple[int, int] = (0, 0)
    z_slice: tuple[int, int] = (0, 0)
    p_slice: tuple[int, int] = (0, 0)
    y_slice: tuple[int, int] = (0, 0)
    index: int = 0

    @property
    def cls(self) -> type[Block]:
        return type(self.block)

    @property
    def external(self) -> bool:
        return bool(getattr(self.block, "external", False))


@dataclass
class LogSignal:
    """One logged signal: where it lives in the signal array and how it is written to the log."""

    name: str        # e.g. 'sub/pi/y' (HDF5 path under /signals)
    signal: str      # the name as written in the log section, 'sub/pi.y'
    sig: tuple[int, int]
    unit: str        # the log entry's unit when it declares one, else the output port's ('' for none)
    rate: str
    label: str = ""  # the log entry's label ('DC-link voltage'); '' when it declares none


@dataclass
class Layout:
    """Where every block's signals, states, parameters and gather buffers live in the flat float64
    arrays of a compiled diagram, with the blocks in execution order."""

    model: Diagram
    nodes: list[Node]               # in execution order
    dt: float
    method: str
    n_sig: int
    n_x: int
    n_z: int
    n_p: int
    n_ub: int
    log_signals: list[LogSignal]
    graph: nx.DiGraph
    values: dict[str, dict[str, Any]]

    def node(self, path: str) -> Node:
        """The placed block at ``path``."""
        for n in self.nodes:
            if n.path == path:
                return n
        raise KeyError(path)

def describe_ports(names: list[str]) -> str:
    """Port names for a message: 'a, b', or 'none'."""
    return ", ".join(names) if names else "none"


def resolve_signal(model: Diagram, by_path: dict[str, Node], text: str) -> tuple[str, str]:
    """A signal name ``a/b.port`` (or ``a/b/port``, or ``a/b`` for a single-output block) to
    (block path, port); subsystem ports resolve to their driver."""
    text = text.strip()
    if "." in text:
        path, _, port = text.rpartition(".")
    elif text in by_path:
        path, port = text, ""
    else:
        path, _, port = text.rpartition("/")
    if path in by_path:
        node = by_path[path]
        if not port:
            if len(node.out_ports) != 1:
                raise KeyError(f"block '{path}' has outputs {describe_ports(node.out_ports)}: name one")
            port = node.out_ports[0]
        if port not in node.out_ports:
            raise KeyError(f"block '{path}' ({node.cls.type_name}) has no output '{port}' (its outputs: "
                           f"{describe_ports(node.out_ports)})")
        return path, port
    virtual = getattr(model, "_virtual", {})
    ep = Endpoint(path, port)
    if ep in virtual:
        return virtual[ep].block, virtual[ep].port
    close = difflib.get_close_matches(path, list(by_path), n=3)
    hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
    raise KeyError(f"no signal '{text}': no block '{path}'{hint}")
