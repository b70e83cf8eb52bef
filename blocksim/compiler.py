"""Compilation: instantiate blocks, resolve connections, widths and rates, sort, lay out arrays.

The result, a :class:`~blocksim.layout.Layout`, says where every signal, state and parameter
lives in the flat float64 arrays; :mod:`blocksim.codegen` turns it into one numba schedule.
"""
from __future__ import annotations

import difflib
import math
from typing import Any

import networkx as nx
import numpy as np

from .block import CONSTANT, CONTINUOUS, INHERITED, ParamError, Rate, WidthError, pad_parameters, parameter_capacity
from .errors import DiagramError, Location
from .layout import Layout, LogSignal, Node, describe_ports, resolve_signal
from .params import ScopeEvaluator, evaluate_blocks, resolve
from .spec import Connection, Diagram, Endpoint


def build_layout(model: Diagram, overrides: dict[str, Any]) -> Layout:
    """Instantiate the blocks, connect them, infer widths and rates, sort them into execution order
    and lay out the arrays (``overrides`` on top of those the diagram was loaded with)."""
    values = evaluate_blocks(model, overrides)
    nodes = _instantiate(model, values)
    _connect(model, nodes)
    _widths(model, nodes)
    dt = model.solver["dt"]
    _rates(model, nodes, dt, overrides)
    order, graph = _sort(model, nodes)
    layout = _lay_out(model, order, graph, dt, values)
    return layout


def _instantiate(model: Diagram, values: dict[str, dict[str, Any]]) -> dict[str, Node]:
    nodes: dict[str, Node] = {}
    for path, spec in model.blocks.items():
        try:
            block = spec.cls(path, values[path])
            in_ports = block.input_ports()
            out_ports = list(block.output_ports())
        except (ParamError, WidthError) as exc:
            raise DiagramError(f"block '{path}' ({spec.cls.type_name}): {exc}", spec.loc) from None
        nodes[path] = Node(path, spec, block, in_ports, out_ports, index=spec.index)
    return nodes


def _connect(model: Diagram, nodes: dict[str, Node]) -> None:
    subs = model.subsystems
    drivers: dict[Endpoint, Connection] = {}

    def port_of(ep: Endpoint, side: str, loc: Location) -> Endpoint:
        """Validate an endpoint; return it with the port filled in."""
        if ep.block in subs and ep.block not in nodes:
            ports = subs[ep.block].inputs if side == "in" else subs[ep.block].outputs
            if ep.port is None:
                if len(ports) == 1:
                    return Endpoint(ep.block, next(iter(ports)))
                raise DiagramError(f"subsystem '{ep.block}' has {len(ports)} {side}put ports "
                                   f"({describe_ports(list(ports))}): name one", loc)
            if ep.port not in ports:
                other = subs[ep.block].outputs if side == "in" else subs[ep.block].inputs
                what = "an output" if ep.port in other else "no such port"
                raise DiagramError(f"subsystem '{ep.block}' has no {side}put port '{ep.port}' ({what}; its "
                                   f"{side}puts: {describe_ports(list(ports))})", loc)
            return ep
        node = nodes.get(ep.block)
        if node is None:
            candidates = list(nodes) + list(subs)
            close = difflib.get_close_matches(ep.block, candidates, n=3)
            hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
            raise DiagramError(f"unknown block '{ep.block}' in connection{hint}", loc)
        ports = list(node.in_ports) if side == "in" else node.out_ports
        if ep.port is None:
            if len(ports) == 1:
                return Endpoint(ep.block, ports[0])
            raise DiagramError(f"block '{ep.block}' ({node.cls.type_name}) has {len(ports)} {side}put ports "
                               f"({describe_ports(ports)}): name one as '{ep.block}.PORT'", loc)
        if ep.port not in ports:
            other = node.out_ports if side == "in" else list(node.in_ports)
            kind = f"'{ep.port}' is an {'output' if side == 'in' else 'input'} port" if ep.port in other else \
                f"no {side}put port '{ep.port}'"
            close = difflib.get_close_matches(ep.port, ports, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise DiagramError(f"block '{ep.block}' ({node.cls.type_name}): {kind} (its {side}puts: "
                               f"{describe_ports(ports)}){hint}", loc)
        return ep

    resolved: list[Connection] = []
    for c in model.connections:
        # A virtual endpoint (a subsystem's port) is a destination seen from outside and a source
        # seen from inside; which side applies follows from where it appears in the connection.
        src = port_of(c.src, "in" if c.src.inner else "out", c.src_loc or c.loc)
        dst = port_of(c.dst, "out" if c.dst.inner else "in", c.dst_loc or c.loc)
        if dst in drivers:
            first = drivers[dst]
            raise DiagramError(f"input '{dst}' is driven twice: by '{first.src}' (at {first.loc}) and by '{src}'",
                               c.loc)
        drivers[dst] = Connection(src, dst, c.loc)
        resolved.append(drivers[dst])

    def real_source(ep: Endpoint, loc: Location, seen: tuple = ()) -> Endpoint:
        while ep.block not in nodes:
            if ep in seen:
                raise DiagramError(f"subsystem ports connected in a loop at '{ep}'", loc)
            seen = seen + (ep,)
            if ep not in drivers:
                sub = subs[ep.block]
                is_out = ep.port in sub.outputs
                side = "output" if is_out else "input"
                where = sub.loc if is_out else loc
                raise DiagramError(f"{side} port '{ep.port}' of subsystem '{ep.block}' is not connected", where)
            ep = drivers[ep].src
        return ep

    for dst, c in drivers.items():
        if dst.block in nodes:
            src = real_source(c.src, c.loc)
            nodes[dst.block].drivers[dst.port] = (src.block, src.port)
            nodes[dst.block].spec.param_locs.setdefault(f"<in:{dst.port}>", c.loc)
    for path, node in nodes.items():
        for pname in node.in_ports:
            if pname not in node.drivers:
                raise DiagramError(f"input port '{pname}' of block '{path}' ({node.cls.type_name}) is not "
                                   f"connected: add a connection 'SOURCE.PORT -> {_local(path)}.{pname}'",
                                   node.spec.loc)
    # subsystem ports declared but never used from outside are also unconnected
    for sub_path, sub in subs.items():
        for pname in sub.inputs:
            if Endpoint(sub_path, pname) not in drivers:
                raise DiagramError(f"input port '{pname}' of subsystem '{sub_path}' is not connected",
                                   _subsystem_loc(model, sub_path))
        for pname in sub.outputs:
            if Endpoint(sub_path, pname) not in drivers:
                raise DiagramError(f"output port '{pname}' of subsystem '{sub_path}' is not driven inside it",
                                   sub.loc)
    model._virtual = {ep: real_source(c.src, c.loc) for ep, c in drivers.items() if ep.block in subs}  # type: ignore


def _local(path: str) -> str:
    """A block's name as written in its own file ('sub/pi' -> 'pi')."""
    return path.rsplit("/", 1)[-1]


def _subsystem_loc(model: Diagram, sub_path: str) -> Location:
    """Where the parent file declares subsystem ``sub_path``."""
    return model.subsystems[sub_path].block_loc or model.loc


def _param_loc(node: Node, exc: Exception) -> Location:
    """Where the parameter an error message names ('x0') is written, else the block."""
    for pname in node.spec.raw_params:
        if f"'{pname}'" in str(exc):
            return node.spec.param_locs.get(pname, node.spec.loc)
    return node.spec.loc


def _conn_loc(node: Node, port: str) -> Location:
    return node.spec.param_locs.get(f"<in:{port}>", node.spec.loc)


def _widths(model: Diagram, nodes: dict[str, Node]) -> None:
    out_w: dict[tuple[str, str], int | None] = {}
    order = sorted(nodes.values(), key=lambda n: n.index)

    def configure(node: Node, force: bool) -> bool:
        ins = {p: out_w.get(node.drivers[p]) for p in node.in_ports}
        if force:
            ins = {p: (1 if w is None else w) for p, w in ins.items()}
        try:
            res = node.block.configure(ins)
        except WidthError as exc:
            port = exc.port if exc.port in node.in_ports else None
            loc = _conn_loc(node, port) if port else node.spec.loc
            detail = ""
            if port:
                known = [(p, node.drivers[p]) for p in node.in_ports if out_w.get(node.drivers[p]) is not None]
                if port not in dict(known):
                    known.append((port, node.drivers[port]))
                detail = " (" + "; ".join(f"'{p}' is driven by '{s[0]}.{s[1]}', width {out_w.get(s)}"
                                          for p, s in known) + ")"
            raise DiagramError(f"width mismatch at block '{node.path}' ({node.cls.type_name}) port "
                               f"'{exc.port}': {exc}{detail}", loc) from None
        except ParamError as exc:
            raise DiagramError(f"block '{node.path}' ({node.cls.type_name}): {exc}", node.spec.loc) from None
        changed = False
        for oname in node.out_ports:
            w = res.get(oname)
            if w is not None and out_w.get((node.path, oname)) != w:
                if out_w.get((node.path, oname)) is not None:
                    raise DiagramError(f"block '{node.path}': width of output '{oname}' changes from "
                                       f"{out_w[(node.path, oname)]} to {w} (a loop of inherited widths)",
                                       node.spec.loc)
                out_w[(node.path, oname)] = int(w)
                changed = True
        return changed

    for _ in range(len(order) + 2):
        progress = False
        for node in order:
            progress |= configure(node, False)
        if all(out_w.get((n.path, o)) is not None for n in order for o in n.out_ports):
            break
        if not progress:
            stuck = next(n for n in order if any(out_w.get((n.path, o)) is None for o in n.out_ports))
            configure(stuck, True)      # a loop of inherited widths: its unknown inputs default to 1
    for node in order:   # final check with everything known
        configure(node, True)
        node.block.in_widths = {p: out_w[node.drivers[p]] for p in node.in_ports}
        node.block.out_widths = {o: out_w[(node.path, o)] for o in node.out_ports}
        for o, w in node.block.out_widths.items():
            if w < 1:
                raise DiagramError(f"block '{node.path}': output '{o}' has width {w}", node.spec.loc)


_MAX_TICKS = 1e15   # sample periods in base steps must stay exact in int64 and float64 arithmetic


def _parse_sample_time(node: Node, dt: float, evaluator=None) -> Rate | None:
    spec = node.spec
    raw = spec.sample_time
    loc = spec.sample_time_loc
    if raw is None:
        raw = node.block.default_sample_time()
    elif isinstance(raw, str) and raw in ("inherit", "inherited"):
        raw = INHERITED
    elif isinstance(raw, str) and raw == "continuous":
        raw = CONTINUOUS
    elif isinstance(raw, str) and raw == "constant":
        raw = CONSTANT
    else:
        names = (evaluator or ScopeEvaluator({})).values(spec.scope)
        raw = resolve(raw, names, loc, f"block '{node.path}' sample_time")
    if isinstance(raw, (list, tuple)) and len(raw) != 2:
        raise DiagramError(f"block '{node.path}': sample_time must be a period or [period, offset], got "
                           f"{list(raw)!r}", loc)
    period, offset = (raw if isinstance(raw, (list, tuple)) else (raw, 0.0)) if raw is not None else (INHERITED, 0.0)
    for v in (period, offset):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise DiagramError(f"block '{node.path}': sample_time must be a number, 'inherit' or 'continuous'", loc)
    if math.isnan(period) or math.isnan(offset) or math.isinf(offset):
        raise DiagramError(f"block '{node.path}': sample_time must be a number, 'inherit' or 'continuous', got "
                           f"{raw!r}", loc)
    if period == INHERITED:
        return None
    if period == CONTINUOUS:
        if node.cls.discrete_states:
            raise DiagramError(f"block '{node.path}' ({node.cls.type_name}) is discrete: it cannot be continuous",
                               loc)
        return Rate("continuous")
    if math.isinf(period):
        return Rate("constant")
    if period < 0:
        raise DiagramError(f"block '{node.path}': sample_time {period:g} must be > 0, 0 (continuous) or "
                           "-1 (inherited)", loc)
    ticks = period / dt
    if ticks > _MAX_TICKS:
        raise DiagramError(f"block '{node.path}': sample time {period:g} s is too long for dt = {dt:g} s "
                           f"({ticks:.3g} steps; at most {_MAX_TICKS:.0e})", loc)
    if abs(ticks - round(ticks)) > 1e-9 * max(1.0, ticks) or round(ticks) < 1:
        raise DiagramError(f"block '{node.path}': sample time {period:g} s is not a multiple of the base step "
                           f"dt = {dt:g} s ({ticks:.6g} steps)", loc)
    off = offset / dt
    if abs(off - round(off)) > 1e-9 * max(1.0, off) or not 0 <= round(off) < round(ticks):
        raise DiagramError(f"block '{node.path}': sample-time offset {offset:g} s must be a multiple of dt in "
                           f"[0, period)", loc)
    if node.block.n_x:
        raise DiagramError(f"block '{node.path}' has continuous states; it cannot have a discrete sample time",
                           loc)
    return Rate("discrete", int(round(ticks)), int(round(off)))


def _rates(model: Diagram, nodes: dict[str, Node], dt: float, overrides: dict[str, Any] | None = None) -> None:
    evaluator = ScopeEvaluator(overrides or {})     # a sample time may name an overridden parameter
    explicit = {p: _parse_sample_time(n, dt, evaluator) for p, n in nodes.items()}
    for p, n in nodes.items():
        if n.block.n_x and explicit[p] is None:
            explicit[p] = Rate("continuous")
    rates: dict[str, Rate | None] = dict(explicit)
    order = sorted(nodes.values(), key=lambda n: n.index)
    for _ in range(len(order) + 1):
        changed = False
        for node in order:
            if explicit[node.path] is not None:
                continue
            ins = [rates[node.drivers[p][0]] for p in node.in_ports]
            new = _inherit(ins, node)
            if new is not None and rates[node.path] != new:
                rates[node.path] = new
                changed = True
        if not changed:
            break
    for node in order:
        r = rates[node.path] or Rate("discrete", 1, 0)    # nothing to inherit from: the base rate
        if r.kind in ("continuous", "constant") and node.cls.discrete_states:
            r = Rate("discrete", 1, 0)     # a block with discrete states runs at least at the base rate
        node.rate = r
        node.block.period_s = r.period_ticks * dt if r.kind == "discrete" else 0.0


def _inherit(ins: list[Rate | None], node: Node) -> Rate | None:
    """Simulink's rule for inherited rates: continuous if any input is; constant if every input
    is constant; else the fastest rate that has a hit at every discrete input's hit: the period
    is the greatest common divisor of the input periods and of the differences of their offsets,
    the offset the inputs' offset modulo that period. So [4, 1] and [8, 5] give [4, 1], while
    [4, 0] and [4, 2] give [2, 0]: a block never reads an input that changed after its last hit
    (with offset 0 for both, it would see the second input two steps late)."""
    known = [r for r in ins if r is not None]
    if not known:
        return None
    if any(r.kind == "continuous" for r in known):
        return Rate("continuous")
    disc = [r for r in known if r.kind == "discrete"]
    if not disc:
        return Rate("constant") if len(known) == len(ins) else None
    period = disc[0].period_ticks
    for r in disc[1:]:
        period = math.gcd(period, r.period_ticks, abs(r.offset_ticks - disc[0].offset_ticks))
    return Rate("discrete", period, disc[0].offset_ticks % period)


def _sort(model: Diagram, nodes: dict[str, Node]) -> tuple[list[Node], nx.DiGraph]:
    full = nx.MultiDiGraph()
    ft = nx.DiGraph()
    for n in nodes.values():
        full.add_node(n.path)
        ft.add_node(n.path)
    for n in nodes.values():
        for pname, (src, sport) in n.drivers.items():
            full.add_edge(src, n.path, src_port=sport, dst_port=pname, feedthrough=n.in_ports[pname].feedthrough)
            if n.in_ports[pname].feedthrough and not nodes[src].external:
                prev = ft.get_edge_data(src, n.path)
                ports = (prev["ports"] if prev else []) + [(sport, pname)]
                ft.add_edge(src, n.path, ports=ports)
    try:
        order = list(nx.lexicographical_topological_sort(ft, key=lambda p: nodes[p].index))
    except nx.NetworkXUnfeasible:
        cycle = nx.find_cycle(ft)
        parts = []
        for a, b in cycle:
            sport, dport = ft.edges[a, b]["ports"][0]
            parts.append(f"{a}.{sport} -> {b}.{dport}")
        first = nodes[cycle[0][0]]
        blocks = ", ".join(f"'{a}'" for a, _ in cycle)
        raise DiagramError(f"algebraic loop through blocks {blocks}: {'; '.join(parts)}; every path around a loop "
                           "needs a block without direct feedthrough: insert a unit delay (discrete.UnitDelay) or a "
                           "memory/integrator block", first.spec.loc) from None
    return [nodes[p] for p in order], full


def _lay_out(model: Diagram, order: list[Node], graph: nx.DiGraph, dt: float,
             values: dict[str, dict[str, Any]]) -> Layout:
    sig = x = z = p = ub = 0
    for i, node in enumerate(order):
        node.index = i
        start = sig
        for o in node.out_ports:
            w = node.block.out_widths[o]
            node.out_slices[o] = (sig, sig + w)
            sig += w
        node.y_slice = (start, sig)
        node.x_slice = (x, x + node.block.n_x)
        x += node.block.n_x
        node.z_slice = (z, z + node.block.n_z)
        z += node.block.n_z
    for node in order:
        try:
            packed = np.asarray(node.block.pack(), dtype=float).ravel()
            # initial states are computed again at every reset; a value that does not fit (an
            # initial condition of the wrong length) is reported here, where the diagram is known
            node.block.initial_x(0)
            node.block.initial_z(0)
        except (ParamError, WidthError) as exc:
            raise DiagramError(f"block '{node.path}' ({node.cls.type_name}): {exc}", _param_loc(node, exc)) from None
        capacity = parameter_capacity(node.cls, packed.size)
        node.p_slice = (p, p + capacity)
        node._packed = pad_parameters(packed, capacity)  # type: ignore[attr-defined]
        p += capacity
    by_path = {n.path: n for n in order}
    for node in order:
        node.u_sources = [by_path[node.drivers[pn][0]].out_slices[node.drivers[pn][1]] for pn in node.in_ports]
        contiguous = all(a[1] == b[0] for a, b in zip(node.u_sources, node.u_sources[1:]))
        if node.u_sources and contiguous:
            node.u_slice = (node.u_sources[0][0], node.u_sources[-1][1])
        elif node.u_sources:
            w = sum(b - a for a, b in node.u_sources)
            node.ub_slice = (ub, ub + w)
            ub += w
    logs = _log_signals(model, by_path)
    return Layout(model=model, nodes=order, dt=dt, method=model.solver["method"], n_sig=sig, n_x=x, n_z=z, n_p=p,
                  n_ub=ub, log_signals=logs, graph=graph, values=values)


def _log_signals(model: Diagram, by_path: dict[str, Node]) -> list[LogSignal]:
    """The logged signals: every output (no ``log.signals``) or those listed, each with its unit
    (the log entry's when it declares one, else the port's) and label (the entry's, else none)."""
    out: list[LogSignal] = []
    dt = model.solver["dt"]
    if model.log["signals"] is None:
        for node in by_path.values():
            for o in node.out_ports:
                unit = node.block.output_ports()[o].unit
                out.append(LogSignal(name=f"{node.path}/{o}", signal=f"{node.path}.{o}", sig=node.out_slices[o],
                                     unit=unit, rate=node.rate.describe(dt)))
        return out
    seen = set()
    metas = model.log.get("signal_meta") or [{}] * len(model.log["signals"])
    for text, loc, meta in zip(model.log["signals"], model.log["signal_locs"], metas):
        try:
            path, port = resolve_signal(model, by_path, text)
        except KeyError as exc:
            raise DiagramError(f"log: {exc.args[0]}", loc) from None
        name = text.replace(".", "/") if "." in text else (text if "/" in text else f"{path}/{port}")
        if name in seen:
            raise DiagramError(f"log: signal '{text}' listed twice", loc)
        seen.add(name)
        node = by_path[path]
        unit = meta.get("unit")
        out.append(LogSignal(name=name, signal=text.strip(), sig=node.out_slices[port],
                             unit=node.block.output_ports()[port].unit if unit is None else unit,
                             rate=node.rate.describe(dt), label=meta.get("label") or ""))
    return out
