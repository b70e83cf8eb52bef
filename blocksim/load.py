"""Reading one diagram file: the checks of its header and keys, and the parsing of its blocks'
entries, connections, subsystem ports, solver and log sections into :mod:`blocksim.spec` types.

This stage looks at one file at a time; :mod:`blocksim.flatten` walks the subsystem files and
:mod:`blocksim.api` assembles the whole diagram.
"""
from __future__ import annotations

import difflib
import math
import re
from typing import Any

from . import registry
from .block import Block
from .errors import DiagramError, Location
from .limits import quote, step_count
from .outputs import template_error
from .params import resolve
from .spec import Connection, Endpoint, SubsystemPorts
from .yamlio import MarkedDict, as_list, as_mapping, check_keys, key_loc, loc_of, value_loc

FORMAT_VERSIONS = (1,)
TOP_KEYS = ("blocksim", "name", "description", "solver", "parameters", "blocks", "connections", "log",
            "ports", "imports", "seed", "scenario", "metrics", "plots", "training", "environment")
BLOCK_KEYS = ("type", "params", "sample_time", "file", "description")
SOLVER_KEYS = ("method", "dt", "stop_time")
LOG_KEYS = ("file", "signals", "decimation")
SOLVERS = ("ode1", "ode2", "ode4")
NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")   # a block, port or parameter name
_ARROW = "->"


def check_header(data: Any, file: str) -> MarkedDict:
    """The file's top-level mapping, once its format version and its keys are checked."""
    top = Location(file, 1, 1)
    if not isinstance(data, dict):
        raise DiagramError("a diagram must be a YAML mapping with keys 'blocksim', 'blocks', 'connections', ...",
                           loc_of(data, top))
    if "blocksim" not in data:
        raise DiagramError(f"missing format version key 'blocksim' (supported: {', '.join(map(str, FORMAT_VERSIONS))})",
                           loc_of(data, top))
    version = data["blocksim"]
    if version not in FORMAT_VERSIONS or isinstance(version, bool):
        raise DiagramError(f"unknown format version {version!r} (this blocksim reads version "
                           f"{', '.join(map(str, FORMAT_VERSIONS))})", value_loc(data, "blocksim", top))
    check_keys(data, TOP_KEYS, "top-level key", top)
    check_text_fields(data, ("name", "description"), top)
    return data


def check_text_fields(data: MarkedDict, keys: tuple[str, ...], top: Location) -> None:
    """Refuse a ``name`` or ``description`` (``keys``) that is not text (a number, a list, empty)."""
    for key in keys:
        if key in data and not isinstance(data[key], str):
            raise DiagramError(f"'{key}' must be text, got {quote(data[key])}", value_loc(data, key, top))


def import_block_modules(root: MarkedDict, top: Location) -> None:
    """Import the modules the file's ``imports`` key names (each registers its block types), each
    only if :func:`blocksim.registry.import_refusal` allows it: a refused name is a DiagramError
    at its place in the list, and nothing is imported."""
    raw = root.get("imports", [])
    for i, mod in enumerate(as_list(raw, root, "imports", top)):
        loc = value_loc(raw, i, top) if isinstance(raw, list) else value_loc(root, "imports", top)
        if not isinstance(mod, str):
            raise DiagramError(f"an entry of 'imports' must be a module name, got {quote(mod)}", loc)
        refusal = registry.import_refusal(mod)
        if refusal is not None:
            raise DiagramError(f"imports: {refusal}", loc)
        try:
            registry.import_for_diagram(mod)
        except Exception as exc:   # ImportError, errors inside the (allowed) module
            raise DiagramError(f"cannot import block module {quote(mod)}: {registry.import_failure(mod, exc)}",
                               loc) from None


def check_block_entry(name: Any, spec: Any, bloc: Location, prefix: str) -> tuple[str, str, MarkedDict]:
    """Check one entry ``name: spec`` of a file's ``blocks`` section (declared at ``bloc``, in the
    subsystem ``prefix``); returns (full path, type name, its ``params`` mapping)."""
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise DiagramError(f"block name {name!r} must be an identifier (letters, digits, '_')", bloc)
    if name in ("in", "out"):
        raise DiagramError(f"'{name}' is reserved for a subsystem's ports; choose another block name", bloc)
    if not isinstance(spec, dict):
        raise DiagramError(f"block '{name}' must be a mapping with at least 'type'", bloc)
    check_keys(spec, BLOCK_KEYS, f"key of block '{name}'", bloc)
    path = f"{prefix}/{name}" if prefix else name
    type_name = spec.get("type")
    if not isinstance(type_name, str):
        raise DiagramError(f"block '{name}' needs a 'type' (a block type name or 'subsystem')",
                           value_loc(spec, "type", bloc))
    params = as_mapping(spec.get("params", {}), spec, "params", bloc)
    return path, type_name, params


def leaf_block_class(path: str, type_name: str, spec: MarkedDict, bloc: Location) -> type[Block]:
    """The registered class of a leaf block's ``type`` (``spec`` is its entry, declared at ``bloc``)."""
    if "file" in spec:
        raise DiagramError("'file' is only for blocks of type 'subsystem'", key_loc(spec, "file", bloc))
    if ":" in type_name and not all(part.strip() for part in type_name.split(":", 1)):
        raise DiagramError(f"block '{path}': bad block type '{type_name}': write a registered name such as "
                           "'math.Gain', or 'module.path:ClassName'", value_loc(spec, "type", bloc))
    try:
        return registry.lookup(type_name)
    except KeyError as exc:
        raise DiagramError(f"block '{path}': {exc.args[0]}", value_loc(spec, "type", bloc)) from None
    except Exception as exc:   # importing 'module:Class' failed in another way
        raise DiagramError(f"block '{path}': cannot load block type '{type_name}': {exc}",
                           value_loc(spec, "type", bloc)) from None


def parse_connections(root: MarkedDict, prefix: str, text: str, top: Location) -> list[Connection]:
    """The file's ``connections`` section (``text`` is the file's text, for column numbers)."""
    lines = text.splitlines()
    out: list[Connection] = []
    for i, item in enumerate(as_list(root.get("connections", []), root, "connections", top)):
        cloc = value_loc(root["connections"], i, top)
        out.extend(parse_connection(item, cloc, prefix, lines))
    return out


def parse_ports(root: MarkedDict, top: Location, is_top: bool) -> SubsystemPorts:
    """A subsystem file's ``ports`` section (refused in the top-level file)."""
    raw = root.get("ports")
    if raw is None:
        return SubsystemPorts({}, {}, top)
    ploc = value_loc(root, "ports", top)
    if is_top:
        raise DiagramError("'ports' declares a subsystem's ports; a top-level diagram takes external inputs "
                           "through blocks of type 'ports.Inport'", key_loc(root, "ports", top))
    if not isinstance(raw, dict):
        raise DiagramError("'ports' must be a mapping with 'inputs' and 'outputs'", ploc)
    check_keys(raw, ("inputs", "outputs"), "key of 'ports'", ploc)
    out = {}
    for side in ("inputs", "outputs"):
        items = raw.get(side) or []
        ports: dict[str, int | None] = {}
        if isinstance(items, list):
            for i, n in enumerate(items):
                ports[str(n)] = None
        elif isinstance(items, dict):
            for n, w in items.items():
                if isinstance(w, dict):
                    w = w.get("width")
                if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
                    raise DiagramError(f"width of port '{n}' must be a positive integer",
                                       value_loc(items, n, ploc))
                ports[str(n)] = w
        else:
            raise DiagramError(f"'ports.{side}' must be a list of names or a mapping name -> width",
                               value_loc(raw, side, ploc))
        for n in ports:
            if not NAME_RE.match(n):
                raise DiagramError(f"port name {n!r} must be an identifier", value_loc(raw, side, ploc))
        out[side] = ports
    return SubsystemPorts(out["inputs"], out["outputs"], ploc)


def _parse_endpoint(text: str, loc: Location, prefix: str) -> Endpoint:
    text = text.strip()
    block, dot, port = text.partition(".")
    if not NAME_RE.match(block) or (dot and not NAME_RE.match(port)):
        raise DiagramError(f"bad signal name '{text}': expected 'block.port'", loc)
    if block in ("in", "out"):
        if not prefix:
            raise DiagramError(f"'{text}': '{block}.' names a subsystem port; this file is not used as a subsystem",
                               loc)
        if not dot:
            raise DiagramError(f"'{text}': name the port, as '{block}.NAME'", loc)
        return Endpoint(prefix, port, inner=True)   # the subsystem's own port (a virtual endpoint)
    return Endpoint(f"{prefix}/{block}" if prefix else block, port or None)


def _part_loc(lines: list[str], loc: Location, item: str, offset: int) -> Location:
    """The location of ``item[offset:]`` when ``item`` is written on one line at ``loc`` (plain or
    quoted); else ``loc`` itself."""
    if not lines or not 1 <= loc.line <= len(lines) or loc.col < 1:
        return loc
    line, start = lines[loc.line - 1], loc.col - 1
    if line.startswith(item, start):
        return Location(loc.file, loc.line, start + offset + 1)
    if line[start:start + 1] in ("'", '"') and line.startswith(item, start + 1):
        return Location(loc.file, loc.line, start + offset + 2)
    return loc


def parse_connection(item: Any, loc: Location, prefix: str, lines: list[str] | None = None) -> list[Connection]:
    """One connection ``'src.port -> dst.port'`` or ``'src.port -> [a.u, b.u]'`` written at ``loc``."""
    if not isinstance(item, str) or _ARROW not in item:
        raise DiagramError(f"a connection must be a string 'src.port -> dst.port' or 'src.port -> [a.u, b.u]', "
                           f"got {item!r}", loc)
    lines = lines or []
    left, _, right_raw = item.partition(_ARROW)
    right = right_raw.strip()
    if _ARROW in right:
        raise DiagramError("one arrow per connection: write a chain as separate connections", loc)
    src_loc = _part_loc(lines, loc, item, len(left) - len(left.lstrip()))
    src = _parse_endpoint(left, src_loc, prefix)
    if src.block == prefix and prefix and left.strip().startswith("out."):
        raise DiagramError(f"'{left.strip()}' is an output of this subsystem: it can only be driven", src_loc)
    right_at = len(left) + len(_ARROW) + len(right_raw) - len(right_raw.lstrip())   # offset of 'right' in item
    if right.startswith("[") and right.endswith("]"):
        targets = []
        cursor = right_at + 1
        for t in right[1:-1].split(","):
            if t.strip():
                targets.append((t, cursor + len(t) - len(t.lstrip())))
            cursor += len(t) + 1
        if not targets:
            raise DiagramError("empty target list", loc)
    else:
        targets = [(right, right_at)]
    out = []
    for t, at in targets:
        dst_loc = _part_loc(lines, loc, item, at)
        if t.strip().startswith("in.") and prefix:
            raise DiagramError(f"'{t.strip()}' is an input of this subsystem: it can only be read", dst_loc)
        out.append(Connection(src, _parse_endpoint(t, dst_loc, prefix), loc, src_loc, dst_loc))
    return out


def parse_solver(root: MarkedDict, names: dict[str, Any], top: Location) -> dict[str, Any]:
    """The ``solver`` section (``names``: the top-level parameter values): method, dt, stop_time."""
    raw = as_mapping(root.get("solver", {}), root, "solver", top)
    check_keys(raw, SOLVER_KEYS, "solver key", loc_of(raw, top))
    method = raw.get("method", "ode4")
    if method not in SOLVERS:
        close = difflib.get_close_matches(str(method), SOLVERS, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise DiagramError(f"unknown solver method {method!r} (choose {', '.join(SOLVERS)}){hint}",
                           value_loc(raw, "method", top))
    out: dict[str, Any] = {"method": method}
    for key, default in (("dt", None), ("stop_time", 1.0)):
        if key not in raw:
            if default is None:
                raise DiagramError("the solver section needs 'dt' (the base step in seconds)",
                                   loc_of(raw, top) if "solver" in root else top)
            out[key] = default
            continue
        val = resolve(raw[key], names, value_loc(raw, key, top), f"solver '{key}'")
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise DiagramError(f"solver '{key}' must be a number", value_loc(raw, key, top))
        if key == "dt" and not 0 < val < math.inf:
            raise DiagramError(f"solver 'dt' must be a finite number > 0, got {val}", value_loc(raw, key, top))
        if key == "stop_time" and not 0 <= val < math.inf:
            raise DiagramError(f"solver 'stop_time' must be a finite number >= 0, got {val}",
                               value_loc(raw, key, top))
        out[key] = float(val)
    check_step_count(out["stop_time"], out["dt"], value_loc(raw, "dt", loc_of(raw, top)))
    return out


def check_step_count(stop_time: float, dt: float, loc: Location) -> int:
    """The base steps of a run to ``stop_time`` (:func:`blocksim.limits.step_count`); a DiagramError
    at ``loc`` (the place of the value that makes it too many) when it is over the limit."""
    try:
        return step_count(stop_time, dt)
    except ValueError as exc:
        raise DiagramError(f"solver: {exc}", loc) from None


def parse_log(root: MarkedDict, names: dict[str, Any], top: Location) -> dict[str, Any]:
    """The ``log`` section: file, decimation, signals (None: all) and where each signal is written.

    An entry of ``signals`` is a name (``block.port``) or a mapping ``{signal: NAME, unit: TEXT,
    label: TEXT}`` (:data:`LOG_SIGNAL_KEYS`); ``signals`` holds the names, ``signal_meta`` one
    ``{"unit": str | None, "label": str | None}`` per name (None: not declared, the port's unit and
    the name itself are used), ``signal_locs`` where each is written."""
    raw = as_mapping(root.get("log", {}), root, "log", top)
    lloc = loc_of(raw, top)
    check_keys(raw, LOG_KEYS, "log key", lloc)
    out: dict[str, Any] = {"file": raw.get("file"), "decimation": 1, "signals": None, "signal_locs": [],
                           "signal_meta": [], "file_loc": value_loc(raw, "file", lloc)}
    if out["file"] is not None and not isinstance(out["file"], str):
        raise DiagramError("log 'file' must be a path", value_loc(raw, "file", lloc))
    if out["file"] is not None:      # a template: only the documented fields (blocksim.outputs)
        problem = template_error(out["file"])
        if problem:
            raise DiagramError(f"log 'file': {problem}", value_loc(raw, "file", lloc))
    if "decimation" in raw:
        dec = resolve(raw["decimation"], names, value_loc(raw, "decimation", lloc), "log 'decimation'")
        if isinstance(dec, bool) or not isinstance(dec, (int, float)) or dec < 1 or int(dec) != dec:
            raise DiagramError(f"log 'decimation' must be a positive integer, got {dec!r}",
                               value_loc(raw, "decimation", lloc))
        out["decimation"] = int(dec)
    if "signals" in raw and raw["signals"] != "all":
        sigs = as_list(raw["signals"], raw, "signals", lloc)
        out["signals"] = []
        for i, s in enumerate(sigs):
            sloc = value_loc(raw["signals"], i, lloc) if isinstance(raw["signals"], list) else \
                value_loc(raw, "signals", lloc)
            name, meta, nloc = _log_entry(s, sloc)
            out["signals"].append(name)
            out["signal_meta"].append(meta)
            out["signal_locs"].append(nloc)
    return out


#: The keys of a mapping entry of ``log.signals``.
LOG_SIGNAL_KEYS = ("signal", "unit", "label")


def _log_entry(entry: Any, loc: Location) -> tuple[str, dict[str, str | None], Location]:
    """One entry of ``log.signals`` written at ``loc``: (the signal name, its declared unit and
    label, where the name is written)."""
    if isinstance(entry, str):
        return entry, {"unit": None, "label": None}, loc
    if not isinstance(entry, dict):
        raise DiagramError(f"a logged signal must be 'block.port' or {{signal: block.port, unit: TEXT, label: TEXT}}, "
                           f"got {quote(entry)}", loc)
    check_keys(entry, LOG_SIGNAL_KEYS, "key of a logged signal", loc)
    if "signal" not in entry:
        raise DiagramError("a logged signal written as a mapping needs 'signal' (the name, 'block.port')", loc)
    name = entry["signal"]
    nloc = value_loc(entry, "signal", loc)
    if not isinstance(name, str):
        raise DiagramError(f"a logged signal must be 'block.port', got {quote(name)}", nloc)
    meta: dict[str, str | None] = {}
    for key in ("unit", "label"):
        value = entry.get(key)
        if value is not None and not isinstance(value, str):
            hint = " (quote it: unit: '1')" if key == "unit" and isinstance(value, (int, float)) else ""
            raise DiagramError(f"the {key} of logged signal {quote(name)} must be text, got {quote(value)}{hint}",
                               value_loc(entry, key, loc))
        if value is not None and (not value.isprintable() or len(value) > MAX_LOG_TEXT_CHARS):
            raise DiagramError(f"the {key} of logged signal {quote(name)} must be one line of at most "
                               f"{MAX_LOG_TEXT_CHARS} characters, got {quote(value)}", value_loc(entry, key, loc))
        meta[key] = None if value is None else value.strip()
    return name, meta, nloc


#: The longest unit or label a logged signal may declare (it goes on axis labels and legends).
MAX_LOG_TEXT_CHARS = 200
