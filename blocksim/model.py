"""The diagram model: parse and validate YAML files, evaluate parameters, flatten subsystems.

A :class:`Model` is everything a diagram says, with subsystems flattened to blocks named
``sub/block``; :meth:`Model.compile` turns it into a :class:`~blocksim.simulation.Simulation`.
"""
from __future__ import annotations

import difflib
import hashlib
import importlib
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any

from . import metrics_spec, registry
from .block import Block, ParamError, coerce_values
from .errors import DiagramError, Location
from .expr import ExpressionError, evaluate
from .yamlio import MarkedDict, key_loc, load_yaml_file, load_yaml_text, loc_of, value_loc

FORMAT_VERSIONS = (1,)
TOP_KEYS = ("blocksim", "name", "description", "solver", "parameters", "blocks", "connections", "log",
            "ports", "imports", "seed", "scenario", "metrics", "plots", "training", "environment")
SCENARIO_KEYS = ("blocksim_scenario", "name", "description", "stop_time", "parameters", "segments", "metrics",
                 "seed", "random")
RANDOM_KINDS = ("uniform", "choice")
SEGMENT_KEYS = ("name", "start", "end", "disturbance")
BLOCK_KEYS = ("type", "params", "sample_time", "file", "description")
SOLVER_KEYS = ("method", "dt", "stop_time")
LOG_KEYS = ("file", "signals", "decimation")
SOLVERS = ("ode1", "ode2", "ode4")
MAX_STRUCTURAL = 1_000_000   # largest structural integer (port count, signal width) a block may be given
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_ARROW = "->"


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
    src: Endpoint
    dst: Endpoint
    loc: Location                        # the connection as written
    src_loc: Location | None = None      # where the source endpoint is written in it
    dst_loc: Location | None = None      # ... and the destination endpoint


@dataclass
class SubsystemPorts:
    inputs: dict[str, int | None]
    outputs: dict[str, int | None]
    loc: Location                       # the child file's 'ports' section
    block_loc: Location | None = None   # where the parent declares the subsystem block


@dataclass
class Model:
    """A loaded, flattened diagram; :meth:`compile` builds the simulation."""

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

    # -- parameters ------------------------------------------------------------------------
    def parameter_names(self) -> list[str]:
        return list(self.scope.definitions.keys()) if isinstance(self.scope.definitions, dict) else []

    def evaluate(self, overrides: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
        """Evaluate every block's parameters (with ``overrides``: ``NAME`` for a diagram parameter,
        ``path.param`` for a block or subsystem parameter; on top of those given to ``load()``, as
        ``compile`` does). Returns path -> coerced values."""
        return _evaluate_blocks(self, {**self.overrides, **(overrides or {})})

    def structure_hash(self) -> str:
        """SHA-256 of all diagram texts (the top file and every included file)."""
        h = hashlib.sha256()
        for name in sorted(self.texts):
            h.update(name.encode() + b"\0" + self.texts[name].encode() + b"\0")
        return h.hexdigest()

    def compile(self, overrides: dict[str, Any] | None = None, cache_dir: str | None = None):
        """Compile into a :class:`~blocksim.simulation.Simulation` (numba schedule, cached on disk)."""
        from .compiler import compile_model
        return compile_model(self, overrides or {}, cache_dir=cache_dir)


# ---------------------------------------------------------------------------------------------
def load_model(path: str, overrides: dict[str, Any] | None = None, scenario: str | None = None,
               seed: int | None = None) -> Model:
    data, text = load_yaml_file(path)
    return _build(data, text, path, overrides, scenario=scenario, seed=seed)


def load_model_text(text: str, name: str = "<string>", base_dir: str = ".",
                    overrides: dict[str, Any] | None = None, scenario: str | None = None,
                    seed: int | None = None) -> Model:
    data = load_yaml_text(text, name)
    return _build(data, text, name, overrides, base_dir=base_dir, scenario=scenario, seed=seed)


def find_scenario(name: str, diagram_dir: str) -> str:
    """A scenario given as a path, or by name: ``scenarios/<name>.yaml`` next to the diagram (or
    one level up, so that ``diagrams/lib`` subsystems and ``diagrams/`` share one folder)."""
    candidates = [name] if os.path.isabs(name) else [os.path.join(diagram_dir, name), name]
    if not name.endswith((".yaml", ".yml")):
        for folder in (diagram_dir, os.path.dirname(diagram_dir)):
            candidates.append(os.path.join(folder, "scenarios", name + ".yaml"))
    for c in candidates:
        if os.path.isfile(c):
            return c
    folder = os.path.join(diagram_dir, "scenarios")
    known = sorted(f[:-5] for f in os.listdir(folder) if f.endswith(".yaml")) if os.path.isdir(folder) else []
    hint = f" (known: {', '.join(known)})" if known else ""
    raise DiagramError(f"no scenario '{name}'{hint}", Location(name))


def draw_scenario(path: str, seed: int) -> dict[str, float]:
    """The values a scenario file's ``random`` section draws for ``seed``: what ``load(...,
    scenario=path, seed=seed)`` merges into the parameters, without loading the diagram again
    (a trainer or an environment redraws them at every episode)."""
    data, _text = load_yaml_file(path)
    return _draw_random(data, seed, Location(path, 1, 1))


def _draw_random(data: MarkedDict, seed: int, stop: Location) -> dict[str, float]:
    """The scenario's ``random`` section: ``name: {uniform: [lo, hi]}`` or ``name: {choice: [a, b, ...]}``,
    drawn in order with numpy's default_rng(seed), so that a seed fixes the scenario."""
    import numpy as np
    section = _mapping(data.get("random", {}), data, "random", stop)
    rng = np.random.default_rng(seed)
    out: dict[str, float] = {}
    for pname, spec in section.items():
        sloc = value_loc(section, pname, stop)
        if not isinstance(pname, str) or not _NAME_RE.match(pname):
            raise DiagramError(f"random parameter name {pname!r} is not a valid name", key_loc(section, pname, stop))
        if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in RANDOM_KINDS:
            raise DiagramError(f"random parameter '{pname}' must be {{uniform: [low, high]}} or "
                               f"{{choice: [a, b, ...]}}", sloc)
        kind, args = next(iter(spec.items()))
        if not isinstance(args, list) or not args or not all(isinstance(a, (int, float)) and not isinstance(a, bool)
                                                             for a in args) or (kind == "uniform" and len(args) != 2):
            raise DiagramError(f"random parameter '{pname}': {kind} needs a list of numbers"
                               f"{' [low, high]' if kind == 'uniform' else ''}", sloc)
        out[pname] = float(rng.uniform(args[0], args[1]) if kind == "uniform" else args[int(rng.integers(len(args)))])
    return out


def _apply_scenario(root: MarkedDict, file: str, base_dir: str, name: str | None, top: Location,
                    texts: dict[str, str], seed: int | None = None) -> tuple[dict[str, Any] | None, MarkedDict | None]:
    """Load the scenario (``name`` or the diagram's ``scenario`` key) and merge its parameters into
    the diagram's parameter definitions (values keep their location in the scenario file)."""
    if name is None and "scenario" not in root:
        return None, None
    if name is None:
        name = root["scenario"]
        if not isinstance(name, str):
            raise DiagramError("'scenario' must be the path or name of a scenario file", value_loc(root, "scenario", top))
        path = find_scenario(name, base_dir)
    else:
        path = find_scenario(name, base_dir)
    data, text = load_yaml_file(path)
    stop = Location(path, 1, 1)
    if not isinstance(data, dict) or data.get("blocksim_scenario") != 1:
        raise DiagramError("a scenario file is a mapping that starts with 'blocksim_scenario: 1'", loc_of(data, stop))
    _check_keys(data, SCENARIO_KEYS, "scenario key", stop)
    texts[os.path.abspath(path)] = text
    defs = _mapping(root.get("parameters", {}), root, "parameters", top)
    if seed is None:
        seed = data.get("seed", root.get("seed", 0))
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise DiagramError(f"'seed' must be a non-negative integer, got {seed!r}", stop)
    drawn = _draw_random(data, seed, stop)
    for pname in drawn:
        if pname in defs:
            raise DiagramError(f"random parameter '{pname}' has the name of a diagram parameter",
                               key_loc(data["random"], pname, stop))
    merged = MarkedDict({**drawn, **defs})   # drawn values first: the diagram's expressions may use them
    merged.loc = getattr(defs, "loc", top)
    merged.key_locs = dict(getattr(defs, "key_locs", {}))
    merged.value_locs = dict(getattr(defs, "value_locs", {}))
    for pname in drawn:
        merged.key_locs[pname] = merged.value_locs[pname] = key_loc(data["random"], pname, stop)
    params = _mapping(data.get("parameters", {}), data, "parameters", stop)
    for pname, raw in params.items():
        if pname not in defs:
            close = difflib.get_close_matches(str(pname), list(defs), n=3)
            hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
            raise DiagramError(f"scenario parameter '{pname}' is not a parameter of diagram "
                               f"'{root.get('name', file)}'{hint}", key_loc(params, pname, stop))
        merged[pname] = raw
        merged.value_locs[pname] = value_loc(params, pname, stop)
    info: dict[str, Any] = {"name": str(data.get("name") or os.path.splitext(os.path.basename(path))[0]),
                            "file": path, "description": str(data.get("description", "")), "data": data,
                            "loc": stop, "seed": int(seed), "random": drawn}
    return info, merged


def _parse_segments(raw: Any, parent: Any, key: str, names: dict[str, Any], top: Location) -> list[dict[str, Any]]:
    items = _as_list(raw, parent, key, top)
    out = []
    for i, item in enumerate(items):
        iloc = value_loc(raw, i, top) if isinstance(raw, list) else top
        seg = _mapping(item, raw, i, iloc)
        _check_keys(seg, SEGMENT_KEYS, "segment key", iloc)
        if "name" not in seg or "start" not in seg or "end" not in seg:
            raise DiagramError("a segment needs 'name', 'start' and 'end' (and optionally 'disturbance')", iloc)
        entry: dict[str, Any] = {"name": str(seg["name"])}
        for k in ("start", "end", "disturbance"):
            if k in seg:
                v = _resolve(seg[k], names, value_loc(seg, k, iloc), f"segment '{k}'")
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise DiagramError(f"segment '{k}' must be a number", value_loc(seg, k, iloc))
                entry[k] = float(v)
        if entry["end"] <= entry["start"]:
            raise DiagramError(f"segment '{entry['name']}' must end after it starts", iloc)
        out.append(entry)
    return out


def _parse_metrics(root: MarkedDict, scenario: dict[str, Any] | None, names: dict[str, Any],
                   top: Location) -> dict[str, Any]:
    """The diagram's ``metrics`` section (blocksim.metrics_spec), with the scenario's ``metrics``
    entries and ``segments`` on top. Numbers may be expressions."""
    sections = [_mapping(root.get("metrics", {}), root, "metrics", top)]
    segments = segments_loc = None
    if scenario is not None:
        data = scenario["data"]
        sections.append(_mapping(data.get("metrics", {}), data, "metrics", scenario["loc"]))
        if "segments" in data:
            segments_loc = value_loc(data, "segments", scenario["loc"])
            segments = _parse_segments(data["segments"], data, "segments", names, segments_loc)
    return metrics_spec.parse_metrics(sections, names, segments, segments_loc)


def _build(data: Any, text: str, file: str, overrides: dict[str, Any] | None, base_dir: str | None = None,
           scenario: str | None = None, seed: int | None = None) -> Model:
    top = Location(file, 1, 1)
    root = _check_header(data, file)
    for mod in _as_list(root.get("imports", []), root, "imports", top):
        try:
            importlib.import_module(str(mod))
        except Exception as exc:   # ImportError, ValueError('Empty module name'), errors inside the module
            raise DiagramError(f"cannot import block module '{mod}': {exc}",
                               value_loc(root, "imports", top)) from None
    texts = {os.path.abspath(file) if os.path.exists(file) else file: text}
    scen, merged_defs = _apply_scenario(root, file, base_dir or os.path.dirname(os.path.abspath(file)), scenario,
                                        top, texts, seed)
    defs = merged_defs if merged_defs is not None else _mapping(root.get("parameters", {}), root, "parameters", top)
    scope = Scope(file=file, definitions=defs)
    builder = _Flattener(file)
    builder.texts = texts
    builder.flatten(root, file, base_dir or os.path.dirname(os.path.abspath(file)), "", scope, [os.path.abspath(file)])
    top_ports = builder.ports.pop("", None)

    values_scope = _ScopeEvaluator(overrides or {})   # solver, log and metrics may name overridden parameters
    top_values = values_scope.values(scope)
    solver = _parse_solver(root, top_values, top)
    if scen is not None and "stop_time" in scen["data"]:
        sd = scen["data"]
        st = _resolve(sd["stop_time"], top_values, value_loc(sd, "stop_time", scen["loc"]), "scenario 'stop_time'")
        if isinstance(st, bool) or not isinstance(st, (int, float)) or not 0 <= st < math.inf:
            raise DiagramError(f"scenario 'stop_time' must be a finite number >= 0, got {st!r}",
                               value_loc(sd, "stop_time", scen["loc"]))
        solver["stop_time"] = float(st)
    log = _parse_log(root, top_values, top)
    metrics = _parse_metrics(root, scen, top_values, top)
    seed_arg = seed
    seed = root.get("seed", 0)
    if scen is not None and "seed" in scen["data"]:
        seed = scen["data"]["seed"]
    if scen is not None:
        seed = scen["seed"]
    elif seed_arg is not None:
        seed = seed_arg
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise DiagramError(f"'seed' must be a non-negative integer, got {seed!r}", value_loc(root, "seed", top))
    model = Model(name=str(root.get("name") or os.path.splitext(os.path.basename(file))[0]), file=file, text=text,
                  texts=texts, solver=solver, log=log, seed=int(seed), scope=scope, blocks=builder.blocks,
                  connections=builder.connections, subsystems=builder.ports, top_ports=top_ports,
                  loc=top, metrics=metrics,
                  plots=metrics_spec.parse_plots(_mapping(root.get("plots", {}), root, "plots", top), top_values),
                  scenario=None if scen is None else {k: scen[k] for k in ("name", "file", "description", "seed",
                                                                           "random")})
    _evaluate_blocks(model, overrides or {})   # every parameter error is reported at load time
    model.overrides = dict(overrides or {})
    model.sections = {key: root[key] for key in ("training", "environment") if key in root}
    return model


def _check_header(data: Any, file: str) -> MarkedDict:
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
    _check_keys(data, TOP_KEYS, "top-level key", top)
    return data


def _check_keys(mapping: Any, allowed: tuple, what: str, default: Location) -> None:
    for key in mapping:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else f" (allowed: {', '.join(allowed)})"
            raise DiagramError(f"unknown {what} '{key}'{hint}", key_loc(mapping, key, default))


def _mapping(value: Any, parent: Any, key: str, default: Location) -> MarkedDict:
    if value is None:
        value = MarkedDict()
        value.loc, value.key_locs, value.value_locs = value_loc(parent, key, default), {}, {}
    if not isinstance(value, dict):
        raise DiagramError(f"'{key}' must be a mapping", value_loc(parent, key, default))
    if not isinstance(value, MarkedDict):
        marked = MarkedDict(value)
        marked.loc, marked.key_locs, marked.value_locs = default, {}, {}
        value = marked
    return value


def _as_list(value: Any, parent: Any, key: str, default: Location) -> list:
    if value is None:
        return []
    if isinstance(value, (str, int, float)):
        return [value]
    if not isinstance(value, list):
        raise DiagramError(f"'{key}' must be a list", value_loc(parent, key, default))
    return value


class _Flattener:
    """Walks a diagram and its subsystem files, collecting leaf blocks and connections."""

    def __init__(self, top_file: str):
        self.blocks: dict[str, BlockSpec] = {}
        self.connections: list[Connection] = []
        self.ports: dict[str, SubsystemPorts] = {}
        self.texts: dict[str, str] = {}
        self._count = 0

    def flatten(self, root: MarkedDict, file: str, base_dir: str, prefix: str, scope: Scope,
                stack: list[str]) -> None:
        top = Location(file, 1, 1)
        self.ports[prefix] = _parse_ports(root, top, is_top=not prefix)
        blocks = _mapping(root.get("blocks", {}), root, "blocks", top)
        if not blocks and not prefix:
            raise DiagramError("the diagram has no blocks", key_loc(root, "blocks", top))
        for name, spec in blocks.items():
            bloc = key_loc(blocks, name, top)
            if not isinstance(name, str) or not _NAME_RE.match(name):
                raise DiagramError(f"block name {name!r} must be an identifier (letters, digits, '_')", bloc)
            if name in ("in", "out"):
                raise DiagramError(f"'{name}' is reserved for a subsystem's ports; choose another block name", bloc)
            if not isinstance(spec, dict):
                raise DiagramError(f"block '{name}' must be a mapping with at least 'type'", bloc)
            _check_keys(spec, BLOCK_KEYS, f"key of block '{name}'", bloc)
            path = f"{prefix}/{name}" if prefix else name
            type_name = spec.get("type")
            if not isinstance(type_name, str):
                raise DiagramError(f"block '{name}' needs a 'type' (a block type name or 'subsystem')",
                                   value_loc(spec, "type", bloc))
            params = _mapping(spec.get("params", {}), spec, "params", bloc)
            if type_name == "subsystem":
                self._subsystem(name, path, spec, params, file, base_dir, scope, stack, bloc)
                continue
            if "file" in spec:
                raise DiagramError("'file' is only for blocks of type 'subsystem'", key_loc(spec, "file", bloc))
            if ":" in type_name and not all(part.strip() for part in type_name.split(":", 1)):
                raise DiagramError(f"block '{path}': bad block type '{type_name}': write a registered name such as "
                                   "'math.Gain', or 'module.path:ClassName'", value_loc(spec, "type", bloc))
            try:
                cls = registry.lookup(type_name)
            except KeyError as exc:
                raise DiagramError(f"block '{path}': {exc.args[0]}", value_loc(spec, "type", bloc)) from None
            except Exception as exc:   # importing 'module:Class' failed in another way
                raise DiagramError(f"block '{path}': cannot load block type '{type_name}': {exc}",
                                   value_loc(spec, "type", bloc)) from None
            self.blocks[path] = BlockSpec(
                path=path, cls=cls, raw_params=dict(params),
                param_locs={k: value_loc(params, k, bloc) for k in params}, scope=scope,
                sample_time=spec.get("sample_time"), sample_time_loc=value_loc(spec, "sample_time", bloc),
                loc=bloc, index=self._count, param_key_locs={k: key_loc(params, k, bloc) for k in params})
            self._count += 1
        text = self.texts.get(os.path.abspath(file), self.texts.get(file, ""))
        lines = text.splitlines()
        for i, item in enumerate(_as_list(root.get("connections", []), root, "connections", top)):
            cloc = value_loc(root["connections"], i, top)
            self.connections.extend(_parse_connection(item, cloc, prefix, lines))

    def _subsystem(self, name, path, spec, params, file, base_dir, scope, stack, bloc) -> None:
        child_file = spec.get("file")
        if not isinstance(child_file, str):
            raise DiagramError(f"subsystem '{name}' needs 'file: PATH.yaml'", value_loc(spec, "file", bloc))
        resolved = os.path.normpath(os.path.join(base_dir, child_file))
        floc = value_loc(spec, "file", bloc)
        if not os.path.exists(resolved):
            raise DiagramError(f"subsystem file not found: {child_file} (looked for {resolved})", floc)
        if os.path.abspath(resolved) in stack:
            chain = " -> ".join(os.path.basename(s) for s in stack + [os.path.abspath(resolved)])
            raise DiagramError(f"subsystem include cycle: {chain}", floc)
        data, text = load_yaml_file(resolved)
        self.texts[os.path.abspath(resolved)] = text
        child = _check_header(data, resolved)
        child_scope = Scope(file=resolved,
                            definitions=_mapping(child.get("parameters", {}), child, "parameters",
                                                 Location(resolved, 1, 1)),
                            parent=scope, path=path)
        for pname, raw in params.items():
            if pname not in child_scope.definitions:
                known = ", ".join(child_scope.definitions) or "none"
                raise DiagramError(f"subsystem '{name}' ({child_file}) has no parameter '{pname}' (its parameters: "
                                   f"{known})", key_loc(params, pname, bloc))
            child_scope.overrides[pname] = (raw, scope, value_loc(params, pname, bloc))
        if "sample_time" in spec:
            raise DiagramError("a subsystem has no sample time of its own; set it on its blocks",
                               key_loc(spec, "sample_time", bloc))
        self.flatten(child, resolved, os.path.dirname(resolved), path, child_scope,
                     stack + [os.path.abspath(resolved)])
        self.ports[path].block_loc = bloc


def _parse_ports(root: MarkedDict, top: Location, is_top: bool) -> SubsystemPorts:
    raw = root.get("ports")
    if raw is None:
        return SubsystemPorts({}, {}, top)
    ploc = value_loc(root, "ports", top)
    if is_top:
        raise DiagramError("'ports' declares a subsystem's ports; a top-level diagram takes external inputs "
                           "through blocks of type 'ports.Inport'", key_loc(root, "ports", top))
    if not isinstance(raw, dict):
        raise DiagramError("'ports' must be a mapping with 'inputs' and 'outputs'", ploc)
    _check_keys(raw, ("inputs", "outputs"), "key of 'ports'", ploc)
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
            if not _NAME_RE.match(n):
                raise DiagramError(f"port name {n!r} must be an identifier", value_loc(raw, side, ploc))
        out[side] = ports
    return SubsystemPorts(out["inputs"], out["outputs"], ploc)


def _parse_endpoint(text: str, loc: Location, prefix: str) -> Endpoint:
    text = text.strip()
    block, dot, port = text.partition(".")
    if not _NAME_RE.match(block) or (dot and not _NAME_RE.match(port)):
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


def _parse_connection(item: Any, loc: Location, prefix: str, lines: list[str] | None = None) -> list[Connection]:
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


# -- parameter evaluation ------------------------------------------------------------------------
class _ScopeEvaluator:
    """Evaluates scopes once per pass, applying ``--set``-style overrides."""

    def __init__(self, overrides: dict[str, Any]):
        self.overrides = overrides
        self._cache: dict[int, dict[str, Any]] = {}

    def values(self, scope: Scope) -> dict[str, Any]:
        key = id(scope)
        if key in self._cache:
            return self._cache[key]
        names: dict[str, Any] = {}
        defs = scope.definitions
        for pname, raw in defs.items():
            loc = value_loc(defs, pname, Location(scope.file))
            full = f"{scope.path}.{pname}" if scope.path else pname
            if full in self.overrides:
                raw, src_scope, loc = self.overrides[full], None, Location("--set")
                names[pname] = _resolve(raw, names, loc, f"parameter '{full}'")
                continue
            if pname in scope.overrides:
                raw, src_scope, loc = scope.overrides[pname]
                names[pname] = _resolve(raw, self.values(src_scope), loc, f"parameter '{pname}' of subsystem "
                                                                          f"'{scope.path}'")
                continue
            names[pname] = _resolve(raw, names, loc, f"parameter '{pname}'")
        self._cache[key] = names
        return names


_FLOAT_MAX = 1.7976931348623157e308


def _check_size(value: Any, loc: Location, what: str) -> Any:
    """Refuse integers too large for a float64 (every numeric parameter becomes one)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > _FLOAT_MAX:
        digits = len(str(abs(value)))
        raise DiagramError(f"{what}: the number ({digits} digits) is too large for a float64", loc)
    if isinstance(value, list):
        for v in value:
            _check_size(v, loc, what)
    return value


def _resolve(raw: Any, names: dict[str, Any], loc: Location, what: str, kind: str = "float") -> Any:
    """Turn a raw YAML value into a number, list or string, evaluating expressions."""
    if kind in ("str", "choice", "path"):
        return raw
    if isinstance(raw, str):
        try:
            return _check_size(evaluate(raw, names), loc, what)
        except ExpressionError as exc:
            raise DiagramError(f"{what}: {exc}", loc) from None
    if isinstance(raw, list):
        return [_resolve(r, names, loc, what, kind) for r in raw]
    if raw is None or isinstance(raw, (int, float, bool)):
        return _check_size(raw, loc, what)
    raise DiagramError(f"{what}: expected a number, a list or an expression, got {type(raw).__name__}", loc)


def _evaluate_blocks(model: Model, overrides: dict[str, Any]) -> dict[str, dict[str, Any]]:
    known_params = set(model.parameter_names())
    for name in overrides:
        if "." not in name and name not in known_params:
            close = difflib.get_close_matches(name, list(known_params), n=3)
            hint = f"; did you mean {', '.join(map(repr, close))}?" if close else \
                f" (diagram parameters: {', '.join(sorted(known_params)) or 'none'})"
            raise DiagramError(f"--set {name}: no diagram parameter '{name}'{hint}", Location(model.file))
        if "." in name:
            path, _, pname = name.rpartition(".")
            if path not in model.blocks and path not in model.subsystems:
                close = difflib.get_close_matches(path, list(model.blocks) + list(model.subsystems), n=3)
                hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
                raise DiagramError(f"--set {name}: no block '{path}'{hint}", Location(model.file))
            if path not in model.blocks:   # a subsystem: the name must be one of its parameters
                defined = _subsystem_parameters(model, path)
                if pname not in defined:
                    raise DiagramError(f"--set {name}: subsystem '{path}' has no parameter '{pname}' (its "
                                       f"parameters: {', '.join(map(str, defined)) or 'none'})",
                                       Location(model.file))
            if path in model.blocks and pname not in model.blocks[path].cls.params:
                raise DiagramError(f"--set {name}: block '{path}' ({model.blocks[path].cls.type_name}) has no "
                                   f"parameter '{pname}' (its parameters: "
                                   f"{', '.join(model.blocks[path].cls.params) or 'none'})", Location(model.file))
    ev = _ScopeEvaluator(overrides)
    out: dict[str, dict[str, Any]] = {}
    for path, spec in model.blocks.items():
        names = ev.values(spec.scope)
        given: dict[str, Any] = {}
        for pname, raw in spec.raw_params.items():
            kind = spec.cls.params[pname].kind if pname in spec.cls.params else "float"
            loc = spec.param_locs.get(pname, spec.loc)
            full = f"{path}.{pname}"
            if full in overrides:
                raw, loc = overrides[full], Location("--set")
            given[pname] = _resolve(raw, names, loc, f"block '{path}' ({spec.cls.type_name}): parameter '{pname}'",
                                    kind)
        for full, raw in overrides.items():
            bpath, _, pname = full.rpartition(".")
            if bpath == path and pname not in given:
                kind = spec.cls.params[pname].kind
                given[pname] = _resolve(raw, names, Location("--set"),
                                        f"block '{path}' ({spec.cls.type_name}): parameter '{pname}'", kind)
        for pname, pspec in spec.cls.params.items():
            # a 'path' parameter names a file relative to the diagram file that sets it
            if pspec.kind == "path" and isinstance(given.get(pname), str) and not os.path.isabs(given[pname]):
                given[pname] = os.path.join(os.path.dirname(os.path.abspath(spec.scope.file)), given[pname])
        try:
            try:
                out[path] = coerce_values(spec.cls, given)
            except (ArithmeticError, TypeError, ValueError) as exc:
                if isinstance(exc, ParamError):
                    raise
                raise _uncoercible(spec.cls, given) from None
        except ParamError as exc:
            bad = next((p for p in spec.raw_params if f"'{p}'" in str(exc)), None)
            loc = spec.param_locs.get(bad, spec.loc) if bad else spec.loc
            if bad is not None and bad not in spec.cls.params:     # a misspelt name: point at the name
                loc = spec.param_key_locs.get(bad, loc)
            if bad and f"{path}.{bad}" in overrides:
                loc = Location("--set")
            raise DiagramError(f"block '{path}' ({spec.cls.type_name}): {exc}", loc) from None
        for pname, pspec in spec.cls.params.items():
            value = out[path][pname]
            if pspec.structural and pspec.kind == "int" and abs(value) > MAX_STRUCTURAL:
                loc = Location("--set") if f"{path}.{pname}" in overrides else spec.param_locs.get(pname, spec.loc)
                raise DiagramError(f"block '{path}' ({spec.cls.type_name}): parameter '{pname}' = {value} is too "
                                   f"large: it sets a port count or a signal width (at most {MAX_STRUCTURAL})", loc)
    return out


def _subsystem_parameters(model: Model, path: str) -> list:
    """The parameter names a subsystem's file defines (found through the scopes of its blocks)."""
    for spec in model.blocks.values():
        scope: Scope | None = spec.scope
        while scope is not None:
            if scope.path == path:
                return list(scope.definitions) if isinstance(scope.definitions, dict) else []
            scope = scope.parent
    return []


def _uncoercible(cls: type[Block], given: dict[str, Any]) -> ParamError:
    """The parameter whose value made the type check itself fail (e.g. ``int(inf)``), as a ParamError."""
    for pname, value in given.items():
        spec = cls.params.get(pname)
        if spec is None:
            continue
        try:
            spec.coerce(pname, value)
        except ParamError:
            continue
        except (ArithmeticError, TypeError, ValueError):
            text = repr(value)
            return ParamError(f"parameter '{pname}' has a bad value {text if len(text) < 60 else text[:57] + '...'}")
    return ParamError("a parameter has a value that cannot be converted")


def _parse_solver(root: MarkedDict, names: dict[str, Any], top: Location) -> dict[str, Any]:
    raw = _mapping(root.get("solver", {}), root, "solver", top)
    _check_keys(raw, SOLVER_KEYS, "solver key", loc_of(raw, top))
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
        val = _resolve(raw[key], names, value_loc(raw, key, top), f"solver '{key}'")
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise DiagramError(f"solver '{key}' must be a number", value_loc(raw, key, top))
        if key == "dt" and not 0 < val < math.inf:
            raise DiagramError(f"solver 'dt' must be a finite number > 0, got {val}", value_loc(raw, key, top))
        if key == "stop_time" and not 0 <= val < math.inf:
            raise DiagramError(f"solver 'stop_time' must be a finite number >= 0, got {val}",
                               value_loc(raw, key, top))
        out[key] = float(val)
    return out


def _parse_log(root: MarkedDict, names: dict[str, Any], top: Location) -> dict[str, Any]:
    raw = _mapping(root.get("log", {}), root, "log", top)
    lloc = loc_of(raw, top)
    _check_keys(raw, LOG_KEYS, "log key", lloc)
    out: dict[str, Any] = {"file": raw.get("file"), "decimation": 1, "signals": None, "signal_locs": []}
    if out["file"] is not None and not isinstance(out["file"], str):
        raise DiagramError("log 'file' must be a path", value_loc(raw, "file", lloc))
    if "decimation" in raw:
        dec = _resolve(raw["decimation"], names, value_loc(raw, "decimation", lloc), "log 'decimation'")
        if isinstance(dec, bool) or not isinstance(dec, (int, float)) or dec < 1 or int(dec) != dec:
            raise DiagramError(f"log 'decimation' must be a positive integer, got {dec!r}",
                               value_loc(raw, "decimation", lloc))
        out["decimation"] = int(dec)
    if "signals" in raw and raw["signals"] != "all":
        sigs = _as_list(raw["signals"], raw, "signals", lloc)
        out["signals"] = []
        for i, s in enumerate(sigs):
            sloc = value_loc(raw["signals"], i, lloc) if isinstance(raw["signals"], list) else \
                value_loc(raw, "signals", lloc)
            if not isinstance(s, str):
                raise DiagramError(f"a logged signal must be 'block.port', got {s!r}", sloc)
            out["signals"].append(s)
            out["signal_locs"].append(sloc)
    return out
