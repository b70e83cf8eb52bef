"""The pipeline put together: load a diagram into a :class:`Model` (load, scenarios, flatten,
parameters) and compile it into a :class:`~blocksim.simulation.Simulation` (layout, code
generation). This is the last stage: it imports every other one, and none imports it.
"""
from __future__ import annotations

import os
import time
from typing import Any, Callable, Iterable

from . import metrics_spec
from .codegen import build_schedule
from .compiler import build_layout
from .errors import Location
from .flatten import Flattener
from .load import check_header, check_step_count, import_block_modules, parse_log, parse_solver
from .params import ScopeEvaluator, evaluate_blocks
from .registry import allowed_imports
from .scenarios import parse_metrics_section, apply_scenario, diagram_seed, scenario_stop_time
from .simulation import Simulation
from .spec import Diagram, Scope
from .yamlio import as_mapping, load_yaml_file, load_yaml_text, value_loc


#: Called as ``(diagram name, reason)`` before numba compiles a schedule that no cache holds,
#: when the compile call passes no ``on_compile`` of its own: the command line prints it on
#: stderr for every verb; None (the default in Python) says nothing.
default_on_compile: Callable[[str, str], None] | None = None


class Model(Diagram):
    """A loaded, flattened diagram (the fields of :class:`~blocksim.spec.Diagram`) with the
    operations that need the later stages: evaluating its parameters and compiling it."""

    def evaluate(self, overrides: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
        """Evaluate every block's parameters (with ``overrides``: ``NAME`` for a diagram parameter,
        ``path.param`` for a block or subsystem parameter; on top of those given to ``load()``, as
        ``compile`` does). Returns path -> coerced values."""
        return evaluate_blocks(self, overrides)

    def compile(self, overrides: dict[str, Any] | None = None, cache_dir: str | None = None,
                on_compile: Callable[[str], None] | None = None) -> Simulation:
        """Compile into a :class:`~blocksim.simulation.Simulation` (numba schedule, cached on disk;
        one schedule per diagram structure, whatever the parameter values and scenario).

        Args:
            overrides: parameter values on top of those given to ``load()``; unlike
                :meth:`~blocksim.simulation.Simulation.set_param`, they may change structural
                parameters.
            cache_dir: where compiled schedules are kept (default: ``$BLOCKSIM_CACHE_DIR``, else
                ``~/.cache/blocksim``).
            on_compile: called as ``on_compile(reason)`` before a schedule no cache holds is
                compiled.

        Returns:
            The :class:`~blocksim.simulation.Simulation`, reset to t = 0.
        """
        return compile_model(self, overrides or {}, cache_dir=cache_dir, on_compile=on_compile)


def compile_model(model: Diagram, overrides: dict[str, Any], cache_dir: str | None = None,
                  on_compile: Callable[[str], None] | None = None) -> Simulation:
    """Build the layout, generate and compile the schedule, return a Simulation (``overrides`` on
    top of those given to ``load()``; ``cache_dir``: where compiled schedules are kept;
    ``on_compile(reason)``: called before numba compiles a schedule no cache holds, with why,
    :func:`blocksim.structure.reason`). The Simulation's ``compile_info``
    (:class:`~blocksim.codegen.CompileInfo`) says whether it was compiled and how long each stage took."""
    overrides = {**model.overrides, **overrides}      # those given to load() first
    t0 = time.perf_counter()
    layout = build_layout(model, overrides)
    t1 = time.perf_counter()
    if on_compile is None and default_on_compile is not None:
        announce = default_on_compile
        on_compile = lambda reason: announce(model.name, reason)   # noqa: E731
    module, source, digest, info = build_schedule(layout, cache_dir, on_compile)
    t2 = time.perf_counter()
    sim = Simulation(layout, module, source, digest, overrides)
    info.seconds["layout"] = t1 - t0
    # numba compiles the step loop (or loads it from its cache) at the Simulation's first call
    stage = "compile" if info.status == "compiled" else "import"
    info.seconds[stage] = info.seconds.get(stage, 0.0) + time.perf_counter() - t2
    sim.compile_info = info
    return sim


def load_model(path: str, overrides: dict[str, Any] | None = None, scenario: str | None = None,
               seed: int | None = None, allow_imports: Iterable[str] | None = None) -> Model:
    """Read, check and flatten the diagram file ``path`` (see :func:`blocksim.load`).
    ``allow_imports``: modules (with their submodules) the diagram's ``imports:`` and
    ``type: module:Class`` may name beyond the installed block libraries
    (:func:`blocksim.registry.import_refusal`); their code runs when the diagram is loaded."""
    with allowed_imports(allow_imports):
        data, text = load_yaml_file(path)
        return _assemble(data, text, path, overrides, scenario=scenario, seed=seed)


def load_model_text(text: str, name: str = "<string>", base_dir: str = ".",
                    overrides: dict[str, Any] | None = None, scenario: str | None = None,
                    seed: int | None = None, allow_imports: Iterable[str] | None = None) -> Model:
    """Like :func:`load_model` for YAML ``text`` named ``name`` (subsystem files and scenarios
    resolve against ``base_dir``)."""
    with allowed_imports(allow_imports):
        data = load_yaml_text(text, name)
        return _assemble(data, text, name, overrides, base_dir=base_dir, scenario=scenario, seed=seed)


def _assemble(data: Any, text: str, file: str, overrides: dict[str, Any] | None, base_dir: str | None = None,
              scenario: str | None = None, seed: int | None = None) -> Model:
    top = Location(file, 1, 1)
    root = check_header(data, file)
    import_block_modules(root, top)
    texts = {os.path.abspath(file) if os.path.exists(file) else file: text}
    scen, merged_defs = apply_scenario(root, file, base_dir or os.path.dirname(os.path.abspath(file)), scenario,
                                       top, texts, seed)
    defs = merged_defs if merged_defs is not None else as_mapping(root.get("parameters", {}), root, "parameters", top)
    scope = Scope(file=file, definitions=defs)
    builder = Flattener(file)
    builder.texts = texts
    builder.flatten(root, file, base_dir or os.path.dirname(os.path.abspath(file)), "", scope, [os.path.abspath(file)])
    top_ports = builder.ports.pop("", None)

    values_scope = ScopeEvaluator(overrides or {})   # solver, log and metrics may name overridden parameters
    top_values = values_scope.values(scope)
    solver = parse_solver(root, top_values, top)
    stop_time = scenario_stop_time(scen, top_values)
    if stop_time is not None:
        check_step_count(stop_time, solver["dt"], value_loc(scen["data"], "stop_time", scen["loc"]))
        solver["stop_time"] = stop_time
    log = parse_log(root, top_values, top)
    metrics = parse_metrics_section(root, scen, top_values, top)
    model = Model(name=str(root.get("name") or os.path.splitext(os.path.basename(file))[0]), file=file, text=text,
                  texts=texts, solver=solver, log=log, seed=diagram_seed(root, scen, seed, top), scope=scope,
                  blocks=builder.blocks, connections=builder.connections, subsystems=builder.ports,
                  top_ports=top_ports, loc=top, metrics=metrics,
                  plots=metrics_spec.parse_plots(as_mapping(root.get("plots", {}), root, "plots", top), top_values),
                  scenario=None if scen is None else {k: scen[k] for k in ("name", "file", "description", "seed",
                                                                           "random")},
                  overrides=dict(overrides or {}))
    evaluate_blocks(model)   # every parameter error is reported at load time
    model.sections = {key: root[key] for key in ("training", "environment") if key in root}
    return model
