"""The ``blocksim`` command: run, train, compare, check, blocks, plot, graph, golden and metrics.

A mistake in a diagram prints ``FILE:LINE:COL: error: ...`` and exits 2 (no traceback), and so
does a bad flag value, checked before any work; a run stopped by Ctrl-C or SIGTERM keeps every
flushed chunk in its HDF5 file and exits 130; a pipe closed by its reader ends the command
silently with 141.

Each verb is a pair of functions: ``add_VERB`` declares its parser, ``cmd_VERB`` runs it. A command
reports a user's mistake by raising it (a DiagramError, a :class:`CommandError`, or inside
:func:`errors_at` an error type it names); :func:`run_guarded`, which runs every command, turns
each into its one line on stderr and its exit status.

The commands import the engine modules they use when they run, not at the top: numba (loaded by
any ``blocksim`` import, since the package imports every pipeline stage) and matplotlib take
seconds to import, which ``blocksim --help`` or a mistyped option should not wait for; the trainer
needs the optional torch.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import time
import warnings
from typing import Callable, Iterator, Sequence

EXIT_MISMATCH = 1
EXIT_DIAGRAM = 2
EXIT_INTERRUPTED = 130


class CommandError(Exception):
    """A command's refusal: one line on stderr and an exit status, no traceback (printed by
    :func:`run_guarded`). With ``where`` the line is ``WHERE: error: MESSAGE``, else ``MESSAGE``."""

    def __init__(self, message: str, where: str | None = None, exit_code: int = EXIT_DIAGRAM) -> None:
        super().__init__(f"{where}: error: {message}" if where is not None else message)
        self.exit_code = exit_code


@contextlib.contextmanager
def errors_at(where: str, *kinds: type[Exception] | tuple[type[Exception], str],
              exit_code: int = EXIT_DIAGRAM) -> Iterator[None]:
    """Inside the block an exception of one of ``kinds`` is a user's mistake: it becomes a
    :class:`CommandError` ``WHERE: error: MESSAGE`` with ``exit_code``. A kind given as
    (type, template) words the message as ``template.format(message)``; a KeyError's message is
    its argument (not its quoted repr)."""
    templates = {k[0] if isinstance(k, tuple) else k: k[1] if isinstance(k, tuple) else "{}" for k in kinds}
    try:
        yield
    except tuple(templates) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        template = next(t for kind, t in templates.items() if isinstance(exc, kind))
        raise CommandError(template.format(message), where, exit_code) from None


def set_overrides(items: Sequence[str] | None) -> dict[str, str]:
    """``--set NAME=VALUE`` pairs as ``blocksim.load`` and ``compile`` take them: the values stay
    text, the diagram's own expressions (a bad pair is a DiagramError naming ``--set``)."""
    from blocksim.errors import DiagramError, Location
    out: dict[str, str] = {}
    for item in items or []:
        name, eq, value = item.partition("=")
        if not eq or not name.strip():
            raise DiagramError(f"--set expects NAME=VALUE, got {_quote(item)}", Location("--set"))
        out[name.strip()] = value.strip()
    return out


def _load(path: str, sets: Sequence[str] | None, scenario: str | None = None, seed: int | None = None,
          allow_imports: Sequence[str] | None = None):
    import blocksim
    overrides = set_overrides(sets)
    model = blocksim.load(path, overrides, scenario=scenario, seed=seed, allow_imports=_allow_list(allow_imports))
    return model, overrides


def _allow_list(modules: Sequence[str] | None) -> tuple[str, ...]:
    """The ``--allow-import`` modules, checked (a bad name is a ``--allow-import`` error)."""
    from blocksim.registry import check_module_names
    with errors_at("--allow-import", ValueError):
        return check_module_names(modules)


def _allowing(modules: Sequence[str] | None):
    """The ``--allow-import`` modules allowed inside a ``with`` block, for the verbs whose loads
    happen deeper down (train, compare)."""
    from blocksim.registry import allowed_imports
    return allowed_imports(_allow_list(modules))


def _log_path(model, out: str | None) -> str:
    """``--out``, else the diagram's ``log.file`` template (only ``{name}`` and ``{scenario}``,
    checked by blocksim.outputs), else runs/{name}.h5; a template whose result is no file name is a
    DiagramError at the ``log.file`` value."""
    from blocksim.errors import DiagramError
    from blocksim.outputs import format_template
    if out:
        return out
    template = model.log.get("file") or "runs/{name}.h5"
    scenario = model.scenario["name"] if model.scenario else "default"
    try:
        return format_template(template, name=model.name, scenario=scenario)
    except ValueError as exc:
        raise DiagramError(f"log 'file': {exc}", model.log.get("file_loc") if model.log.get("file") else model.loc) \
            from None


def _check_log_target(model, path: str, stop_time: float | None) -> None:
    """Before the compile: the log may be written at ``path`` (blocksim.outputs: a new file, or an
    earlier blocksim log that is none of the diagram's files) and a ``--stop-time`` is within
    blocksim.limits (its CommandError). The diagram's own stop time and dt were bounded when it
    was loaded (load.check_step_count)."""
    from blocksim import outputs
    from blocksim.simulation import input_files
    check_stop_time(model, stop_time)
    outputs.check_target(path, outputs.LOG, input_files(model))
    _warn_other_diagram(model, path)


def _warn_other_diagram(model, path: str) -> None:
    """One warning line (stderr) before a run replaces the log of another diagram (another file,
    or the same file now naming another diagram): two diagrams' results should not share a name
    by accident, but the run goes on, as a rerun of the same diagram goes on silently."""
    from blocksim.errors import PathError
    from blocksim.h5log import open_log
    from blocksim.limits import quote
    if not os.path.isfile(path):
        return
    try:
        with open_log(path) as log:
            name, file = str(log.attrs.get("diagram_name", "")), str(log.attrs.get("diagram_file", ""))
    except PathError:
        return            # outputs.check_target accepted it as a log: an unreadable one is simply replaced
    same_file = bool(file) and os.path.abspath(file) == os.path.abspath(model.file)
    if same_file and name == model.name:
        return
    print(f"{quote(path)}: warning: replacing the log of diagram {quote(name)} ({quote(file)}) with a run of "
          f"{quote(model.name)} ({quote(model.file)}); name another --out to keep both", file=sys.stderr)


# -- command-line values -------------------------------------------------------------------------
# Every flag's value is checked by its argparse ``type`` (argparse prints ``blocksim VERB: error:
# argument --FLAG: MESSAGE`` and exits 2) and the rules between flags by the verb's ``check_values``
# (a CommandError ``--FLAG: error: ...``), all before a diagram is loaded or compiled, with the
# rules of the diagram's own fields.

def _quote(text: str) -> str:
    """User input quoted in a message, cut to ``limits.MAX_QUOTE_CHARS`` characters."""
    from blocksim.limits import MAX_QUOTE_CHARS as limit
    return repr(text) if len(text) <= limit else repr(text[:limit]) + "..."


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expects a number, got {_quote(text)}") from None


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expects an integer, got {_quote(text)}") from None


def stop_time_value(text: str) -> float:
    """``--stop-time``: a finite number >= 0, as the solver's ``stop_time`` (the step count is
    checked against ``limits.MAX_STEPS`` once the diagram's dt is known: :func:`check_stop_time`)."""
    value = _float(text)
    if not 0 <= value < float("inf"):
        raise argparse.ArgumentTypeError(f"the stop time must be a finite number >= 0 (seconds), got {_quote(text)}")
    return value


def seed_value(text: str) -> int:
    """``--seed``: an integer from 0 to 2**64 - 1, as the diagram's ``seed:`` (``limits.check_seed``)."""
    value = _int(text)
    from blocksim.limits import check_seed
    try:
        return check_seed(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).replace("'seed'", "the seed")) from None


def tolerance_value(text: str) -> float:
    """``--rtol``, ``--atol``: a finite number >= 0."""
    value = _float(text)
    if not 0 <= value < float("inf"):
        raise argparse.ArgumentTypeError(f"a tolerance must be a finite number >= 0, got {_quote(text)}")
    return value


def count_value(text: str) -> int:
    """``--episodes``: an integer >= 1."""
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expects an integer >= 1, got {_quote(text)}")
    return value


def time_value(text: str) -> float:
    """``--start``, ``--end``: a finite time in seconds."""
    value = _float(text)
    if not abs(value) < float("inf"):
        raise argparse.ArgumentTypeError(f"expects a finite time in seconds, got {_quote(text)}")
    return value


def pair_value(text: str) -> str:
    """``--td3``: the form KEY=VALUE (the value is checked by the verb's ``check_values``). ``--set`` is
    checked by :func:`set_overrides`, before the diagram is loaded."""
    name, eq, _ = text.partition("=")
    if not eq or not name.strip():
        raise argparse.ArgumentTypeError(f"expects NAME=VALUE, got {_quote(text)}")
    return text


def name_value(text: str) -> str:
    """``--scenario``: a name or a path, not empty."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expects a scenario name or file, got {_quote(text)}")
    return text


def check_stop_time(model, stop_time: float | None, flag: str = "--stop-time") -> None:
    """A ``--stop-time`` against the loaded diagram's dt: at most ``limits.MAX_STEPS`` steps."""
    if stop_time is not None:
        try:
            from blocksim.limits import step_count
            step_count(stop_time, model.solver["dt"])
        except ValueError as exc:
            raise CommandError(str(exc), flag) from None


def add_set(p: argparse.ArgumentParser, set_action: type[argparse.Action] | str = "append") -> None:
    """The options of every verb that loads a diagram: ``--set``, ``--scenario`` and ``--allow-import``
    (``set_action``: how ``--set`` is kept; compare's keeps its order among the ``--variant`` flags)."""
    p.add_argument("--set", action=set_action, metavar="NAME=VALUE",
                   help="override a diagram parameter (NAME) or a block parameter (block.param); repeatable")
    p.add_argument("--scenario", metavar="NAME", type=name_value,
                   help="scenario file, or its name under the diagram's scenarios/ folder (default: the "
                        "diagram's 'scenario' key)")
    p.add_argument("--allow-import", action="append", metavar="MODULE",
                   help="let the diagram import MODULE and its submodules (imports:, type: MODULE:Class) beyond "
                        "the installed block libraries: its code runs; repeatable")


def add_run(sub: argparse._SubParsersAction) -> None:
    """``blocksim run``."""
    p = sub.add_parser("run", help="simulate a diagram and log to HDF5")
    p.add_argument("diagram")
    p.add_argument("--out", help="HDF5 log path (default: the diagram's log.file, else runs/{name}.h5)")
    p.add_argument("--stop-time", type=stop_time_value, help="simulated seconds (default: the solver's stop_time)")
    p.add_argument("--seed", type=seed_value, help="random seed (default: the diagram's seed, else 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--compile-profile", action="store_true",
                   help="print where the time to the first step went (load, layout, code generation, numba)")
    add_set(p)
    p.set_defaults(func=cmd_run)


def announce_compile(name: str, reason: str) -> None:
    """What every verb prints (stderr) before numba compiles a new schedule of diagram ``name``:
    why (blocksim.api.default_on_compile)."""
    print(f"{name}: compiling ({reason})", file=sys.stderr, flush=True)


def _process_age_s() -> float | None:
    """Seconds since this process started (Linux: /proc; None elsewhere), so that a profile can
    count the interpreter's start and the imports too."""
    try:
        with open("/proc/self/stat", encoding="ascii") as fh:
            start_ticks = int(fh.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime", encoding="ascii") as fh:
            uptime_s = float(fh.read().split()[0])
        return uptime_s - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def cmd_run(args: argparse.Namespace) -> int:
    t_load = time.perf_counter()
    model, overrides = _load(args.diagram, args.set, args.scenario, args.seed, args.allow_import)
    path = _log_path(model, args.out)
    _check_log_target(model, path, args.stop_time)
    t0 = time.perf_counter()
    sim = model.compile(overrides)
    compile_s = time.perf_counter() - t0
    if args.compile_profile:
        info = sim.compile_info
        stages = {"load": t0 - t_load, **info.seconds}
        age = _process_age_s()
        since = f" ({age:.2f} s since the command started)" if age is not None else ""
        print(f"{model.name}: compile profile ({info.status}"
              f"{': ' + info.reason if info.reason else ''}): " +
              ", ".join(f"{k} {stages[k]:.2f} s" for k in ("load", "layout", "generate", "import", "compile")
                        if k in stages) + f"; total {t0 - t_load + compile_s:.2f} s{since}", file=sys.stderr)
    stop = args.stop_time if args.stop_time is not None else sim.stop_time
    from blocksim.errors import SimulationError
    try:
        result = sim.run(stop_time=stop, log=path, seed=args.seed, progress=None if not args.no_progress else False)
    except SimulationError as exc:
        if getattr(exc, "result", None) is not None and exc.result.path:
            exc.args = (f"{exc}; the log {path} keeps every sample before it",)
        raise
    rtf = stop / result.wall_s if result.wall_s > 0 else float("inf")
    print(f"{model.name}: {result.steps} steps of {sim.dt:g} s to t = {stop:g} s ({model.solver['method']}) in "
          f"{result.wall_s:.3f} s ({result.steps / max(result.wall_s, 1e-12):.3g} steps/s, {rtf:.3g}x real time; "
          f"compile {compile_s:.2f} s)")
    print(f"log: {path}  ({len(sim.layout.log_signals)} signals, seed {sim.seed})")
    report_metrics(path)
    return 0


def report_metrics(path: str) -> None:
    """After a run: print the metrics table (per segment and the whole run) when the log has a
    ``metrics`` attribute. A metric that cannot be computed prints one warning line on stderr; the
    log and the run's exit status are unaffected."""
    from blocksim.errors import PathError
    from blocksim.metrics import MetricsError, compute, format_table, has_metrics
    try:
        if not has_metrics(path):
            return
        print(format_table(compute(path, segments=True)))
    except MetricsError as exc:
        print(f"{path}: warning: no metrics: {exc}", file=sys.stderr)
    except BrokenPipeError:
        raise                  # the reader of the table went away: main() ends silently
    except PathError as exc:
        print(f"{path}: warning: no metrics: {exc.message}", file=sys.stderr)
    except Exception as exc:   # noqa: BLE001 - a metrics bug must not turn a finished run into a failure
        print(f"{path}: warning: metrics failed: {type(exc).__name__}: {exc}", file=sys.stderr)


def _matrix(text: str, flag: str) -> list[list[float]]:
    """A YAML flow matrix such as ``[[1, 0], [0, 2.5]]`` (rows of equal length, finite numbers);
    ValueError naming ``flag`` otherwise."""
    import math

    import yaml
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"{flag} expects a matrix like [[1, 0], [0, 2.5]], got {_quote(text)} "
                         f"({getattr(exc, 'problem', exc)})") from None
    ok = (isinstance(value, list) and value and all(isinstance(r, list) and r for r in value)
          and len({len(r) for r in value}) == 1
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                  for r in value for v in r))
    if not ok:
        raise ValueError(f"{flag} expects a matrix like [[1, 0], [0, 2.5]] (rows of equal length, finite numbers), "
                         f"got {_quote(text)}")
    return [[float(v) for v in r] for r in value]


def _matrix_value(text: str) -> list[list[float]]:
    """argparse type of ``--init-linear``."""
    try:
        return _matrix(text, "--init-linear")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).replace("--init-linear expects", "expects", 1)) from None


def _check_train(args: argparse.Namespace) -> None:
    """``--td3 KEY=VALUE``: a TD3Config field, a value of its type, within TD3Config's own ranges
    (the checks a diagram's ``training: config:`` passes through), ``seed`` as ``--seed``."""
    if not args.td3:
        return
    try:
        import dataclasses

        from controllers.learning.td3 import TD3Config, value_problem
        from controllers.learning.train import parse_config_overrides
    except ImportError:
        return                     # cmd_train says that the learn extra is missing
    with errors_at("--td3", ValueError):
        overrides = parse_config_overrides(args.td3)
        texts = {key.strip(): text.strip() for key, _, text in (pair.partition("=") for pair in args.td3)}
        fields = {f.name: f for f in dataclasses.fields(TD3Config)}
        for key, value in overrides.items():
            if key in fields:
                problem = value_problem(str(fields[key].type), value)
                if problem:
                    raise ValueError(f"{key} expects {problem}, got {_quote(texts[key])}")
            if key == "seed":
                from blocksim.limits import check_seed
                check_seed(value)
        try:
            TD3Config().with_overrides(overrides)
        except TypeError as exc:
            raise ValueError(str(exc)) from None


def add_train(sub: argparse._SubParsersAction) -> None:
    """``blocksim train``."""
    p = sub.add_parser("train", help="train the diagram's DRL agent block with TD3 (its 'training' section)")
    p.add_argument("diagram")
    p.add_argument("--episodes", type=count_value, help="episodes (default: the training section's)")
    p.add_argument("--seed", type=seed_value, help="seed of the networks, the noise and the scenario draws (default 0)")
    p.add_argument("--out", help="output folder (default runs/train-DIAGRAM)")
    p.add_argument("--resume", metavar="CHECKPOINT", help="continue from a checkpoint.pt of the same run")
    p.add_argument("--td3", action="append", metavar="KEY=VALUE", type=pair_value,
                   help="override a TD3Config field; repeatable")
    p.add_argument("--per", choices=["on", "off"], help="prioritized replay on or off (default: the diagram's)")
    p.add_argument("--reward", choices=["shaped", "unified"], help="reward (default: the diagram's)")
    start = p.add_mutually_exclusive_group()
    start.add_argument("--from-scratch", action="store_true",
                       help="from random weights: ignore the training section's init_linear, its TD3 overrides and "
                            "(with the scratch preset, the default here) its training settings; the preset's "
                            "values hold (--preset study: the study's method)")
    start.add_argument("--init-linear", metavar="MATRIX", type=_matrix_value,
                       help="warm-start gains in place of the training section's init_linear, one row per action, "
                            "as a YAML matrix: \"[[2.16, 0, 34], [0, -4, 0]]\"")
    p.add_argument("--preset", choices=["study", "authors", "scratch"],
                   help="the TD3 preset in place of the training section's (default: the section's; scratch with "
                        "--from-scratch)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_set(p)
    p.set_defaults(func=cmd_train, check_values=_check_train)


def cmd_train(args: argparse.Namespace) -> int:
    try:
        from controllers.learning.train import Trainer, parse_config_overrides
    except ImportError as exc:
        raise CommandError("blocksim train needs the learn extra (torch): pip install -c constraints.txt "
                           f"-e \".[learn]\" ({exc})") from None
    with errors_at("blocksim train", ValueError):
        td3 = parse_config_overrides(args.td3 or [])
        init_linear = args.init_linear
    out = args.out or os.path.join("runs", "train-" + os.path.splitext(os.path.basename(args.diagram))[0])
    with errors_at(args.diagram, ValueError), _allowing(args.allow_import):
        trainer = Trainer(args.diagram, out, seed=args.seed, episodes=args.episodes, scenario=args.scenario,
                          td3_overrides=td3, overrides=set_overrides(args.set),
                          prioritized=None if args.per is None else args.per == "on", reward_kind=args.reward,
                          from_scratch=args.from_scratch, init_linear=init_linear, preset=args.preset)
        if args.resume:
            trainer.load_checkpoint(args.resume)
    print(f"training {trainer.spec.agent} of {args.diagram}: {trainer.spec.episodes} episodes of "
          f"{trainer.stop_time:g} s ({trainer.agent_steps_per_episode} agent steps), seed {trainer.seed}, "
          f"preset {trainer.spec.preset}, a decision every {trainer.action_repeat} agent steps, "
          f"{'prioritized' if trainer.spec.prioritized else 'uniform'} replay; output in {out}")
    try:
        with _allowing(args.allow_import):
            curves = trainer.train(progress=not args.no_progress, log=print)
    except KeyboardInterrupt:
        raise CommandError(f"blocksim: training interrupted after {trainer.episode_index} episodes; continue with "
                           f"--resume {os.path.join(out, 'checkpoint.pt')}", exit_code=EXIT_INTERRUPTED) from None
    last = curves[-1] if curves else None
    if last:
        print(f"done: {len(curves)} episodes, last reward {last['reward']:.2f}; policy {os.path.join(out, 'policy.npz')}, "
              f"curves {os.path.join(out, 'training.csv')} / training.h5 / training.png")
    return 0


def _band(text: str) -> float:
    """argparse type of ``--band``: a fraction of U*, 0 < band < 1."""
    from blocksim.metrics import MetricsError, check_band
    try:
        return check_band(text)
    except MetricsError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_band(p: argparse.ArgumentParser) -> None:
    p.add_argument("--band", type=_band, metavar="FRACTION",
                   help="settling band as a fraction of the reference (0.01: +-1 %%) in place of the diagram's metrics "
                        "band (default 0.02)")


class _InOrder(argparse.Action):
    """``blocksim compare``'s ``--variant NAME`` and ``--set NAME=VALUE``, kept in the order given
    (``args.plan``: ("variant", NAME) and ("set", PAIR) items; ``--set`` also goes to ``args.set``):
    a ``--set`` belongs to the ``--variant`` before it, or to every run before the first. A variant
    named twice is argparse's error."""

    def __call__(self, parser, namespace, values, option_string=None):
        plan = list(getattr(namespace, "plan", None) or [])
        if self.dest == "variant" and ("variant", values) in plan:
            parser.error(f"argument --variant: variant {_quote(values)} is given twice: each variant needs a name "
                         "of its own")
        plan.append((self.dest, values))
        namespace.plan = plan
        setattr(namespace, self.dest, [*(getattr(namespace, self.dest, None) or []), values])


def variant_value(text: str) -> str:
    """``--variant``: a name (:func:`blocksim.compare.variant_problem`: it names a row, a trace and a log)."""
    from blocksim.compare import variant_problem
    problem = variant_problem(text)
    if problem:
        raise argparse.ArgumentTypeError(problem.replace("a variant name is", "expects a name of", 1))
    return text


def variants_of(plan: Sequence[tuple[str, str]]) -> tuple[list[str], list[tuple[str, dict[str, str]]] | None]:
    """``blocksim compare``'s flags in order (:class:`_InOrder`) as (the ``--set`` pairs of every
    run, [(variant, its own overrides)] or None without ``--variant``)."""
    common: list[str] = []
    variants: list[tuple[str, list[str]]] = []
    for kind, value in plan:
        if kind == "variant":
            variants.append((value, []))
        elif variants:
            variants[-1][1].append(value)
        else:
            common.append(value)
    if not variants:
        return common, None
    return common, [(name, set_overrides(sets)) for name, sets in variants]


def add_compare(sub: argparse._SubParsersAction) -> None:
    """``blocksim compare``."""
    p = sub.add_parser("compare", help="run several diagrams, or variants of one, on one scenario: one metrics "
                                       "table, one overlay figure")
    p.add_argument("diagrams", nargs="+", metavar="DIAGRAM")
    p.add_argument("--variant", action=_InOrder, metavar="NAME", type=variant_value,
                   help="a variant of the one DIAGRAM: the --set flags after it are its own (those before the "
                        "first --variant apply to every variant); repeatable, each name once")
    p.add_argument("--out", default=os.path.join("runs", "compare"), help="folder of the logs (default runs/compare)")
    p.add_argument("-o", "--output", help="PNG path (default OUT/compare-SCENARIO.png)")
    p.add_argument("--seed", type=seed_value, help="seed of the scenario's random draws (default: its own)")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    add_band(p)
    add_set(p, set_action=_InOrder)
    p.set_defaults(func=cmd_compare, check_values=_check_compare)


def _check_compare(args: argparse.Namespace) -> None:
    """Variants are of one diagram."""
    if args.variant and len(args.diagrams) != 1:
        raise CommandError(f"variants are of one diagram: give one DIAGRAM with --variant, not {len(args.diagrams)}",
                           "--variant")


def compare_title(rows: Sequence[dict], scenario: str, common: dict[str, str], seed: int | None) -> str:
    """The comparison figure's title: the diagram (with variants) or diagrams, the scenario, the seed
    and the ``--set`` values every run shares (each variant's own are in its legend entry)."""
    names = list(dict.fromkeys(r.get("name", r["diagram"]) for r in rows))
    parts = [", ".join(names), f"scenario {scenario}"]
    if seed is not None:
        parts.append(f"seed {seed}")
    if common:
        parts.append(", ".join(f"{k}={v}" for k, v in common.items()))
    return " · ".join(parts)


def cmd_compare(args: argparse.Namespace) -> int:
    from blocksim.compare import format_table, run_compare
    from blocksim.metrics import MetricsError
    from blocksim.plotting import plot_compare
    common_sets, variants = variants_of(getattr(args, "plan", None) or [])
    common = set_overrides(common_sets)
    with errors_at("blocksim compare", MetricsError, exit_code=EXIT_MISMATCH), _allowing(args.allow_import):
        rows = run_compare(args.diagrams, args.scenario, args.out, seed=args.seed, overrides=common,
                           band=args.band, figure=args.output or os.path.join(args.out, "compare-{scenario}.png"),
                           variants=variants)
    scen = rows[0]["scenario"] if rows else ""
    print(f"scenario: {scen}" + (f", seed {args.seed}" if args.seed is not None else "")
          + (f", settling band +-{args.band * 100:g} %" if args.band is not None else ""))
    print(format_table(rows, markdown=args.markdown))
    png = rows[0]["figure"] if rows else args.output
    plot_compare(rows, png, title=compare_title(rows, scen, common, args.seed),
                 inputs=[(d, "a compared diagram") for d in args.diagrams])
    print(f"figure: {png}; logs: " + ", ".join(r["h5"] for r in rows))
    return 0


def add_metrics(sub: argparse._SubParsersAction) -> None:
    """``blocksim metrics``."""
    p = sub.add_parser("metrics", help="overshoot, settling time and ripple of the controlled signal, THD and "
                                       "power factor of a log with a metrics attribute")
    p.add_argument("h5")
    p.add_argument("--segments", action="store_true",
                   help="one column per segment of the scenario, then the whole run (default: the whole run)")
    p.add_argument("--json", action="store_true", help="print the rows as JSON instead of a table")
    add_band(p)
    p.set_defaults(func=cmd_metrics)


def cmd_metrics(args: argparse.Namespace) -> int:
    import json
    from blocksim.metrics import MetricsError, compute, format_table, to_jsonable
    with errors_at(args.h5, MetricsError, (OSError, "cannot read the log: {}")):
        rows = compute(args.h5, segments=args.segments, band=args.band)
    print(json.dumps(to_jsonable(rows), indent=1) if args.json else format_table(rows))
    return 0


def add_check(sub: argparse._SubParsersAction) -> None:
    """``blocksim check``."""
    p = sub.add_parser("check", help="validate a diagram and print its sorted schedule")
    p.add_argument("diagram")
    add_set(p)
    p.set_defaults(func=cmd_check)


def cmd_check(args: argparse.Namespace) -> int:
    from blocksim.compiler import build_layout
    model, overrides = _load(args.diagram, args.set, args.scenario, allow_imports=args.allow_import)
    layout = build_layout(model, overrides)
    print(f"{model.file}: diagram '{model.name}' is valid: {len(layout.nodes)} blocks, solver "
          f"{layout.method}, dt = {layout.dt:g} s, stop_time = {model.solver['stop_time']:g} s")
    print(f"{layout.n_sig} signals, {layout.n_x} continuous states, {layout.n_z} discrete states, "
          f"{layout.n_p} parameters")
    print("execution order:")
    width = max(len(n.path) for n in layout.nodes)
    twidth = max(len(n.cls.type_name) for n in layout.nodes)
    for i, n in enumerate(layout.nodes):
        ft = [p for p, spec in n.in_ports.items() if spec.feedthrough]
        print(f"  {i:3d}  {n.path:<{width}}  {n.cls.type_name:<{twidth}}  {n.rate.describe(layout.dt):<28}"
              f"  feedthrough: {', '.join(ft) or '-'}")
    return 0


def add_blocks(sub: argparse._SubParsersAction) -> None:
    """``blocksim blocks``."""
    p = sub.add_parser("blocks", help="list block types with their ports and parameters")
    p.add_argument("--markdown", nargs="?", const="", metavar="PATH",
                   help="write the block reference as Markdown (default docs/blocks.md)")
    p.set_defaults(func=cmd_blocks)


def cmd_blocks(args: argparse.Namespace) -> int:
    from blocksim import outputs
    from blocksim.docs import block_reference_markdown, block_listing
    if args.markdown is not None:
        path = args.markdown or os.path.join("docs", "blocks.md")
        outputs.check_target(path, outputs.BLOCK_REFERENCE)
        outputs.write_file(path, outputs.BLOCK_REFERENCE, block_reference_markdown())
        print(f"wrote {path}")
        return 0
    print(block_listing())
    return 0


def add_plot(sub: argparse._SubParsersAction) -> None:
    """``blocksim plot``."""
    p = sub.add_parser("plot", help="plot logged signals (or a preset figure) of one log, or of several overlaid, "
                                    "to PNG")
    p.add_argument("h5", metavar="H5")
    p.add_argument("signals", nargs="*", metavar="SIGNAL",
                   help="more logs to overlay (each an existing HDF5 file, or a name ending in .h5 or .hdf5), then "
                        "the signals: block.port or sub/block.port")
    p.add_argument("-o", "--output", required=True, help="PNG path")
    p.add_argument("--preset", metavar="NAME",
                   help="a plot view that the log's diagram declares in its plots: section (docs/metrics.md)")
    p.add_argument("--start", type=time_value, help="first time to plot [s]")
    p.add_argument("--end", type=time_value, help="last time to plot [s]")
    p.set_defaults(func=cmd_plot, check_values=_check_plot)


def _check_plot(args: argparse.Namespace) -> None:
    if args.start is not None and args.end is not None and not args.start < args.end:
        raise CommandError(f"the first time to plot must be before --end ({args.end:g} s), got {args.start:g} s",
                           "--start")


def _is_log_argument(text: str) -> bool:
    """Whether a positional argument of ``blocksim plot`` after the first names a log: an existing
    HDF5 file, or a name ending in .h5 or .hdf5 (then the log reader says what is wrong with it)."""
    from blocksim.outputs import is_hdf5
    if text.lower().endswith((".h5", ".hdf5")):
        return True
    try:
        return os.path.isfile(text) and is_hdf5(text)
    except OSError:
        return False


def plot_arguments(first: str, rest: Sequence[str]) -> tuple[list[str], list[str]]:
    """``blocksim plot``'s positional arguments as (the logs, the signals): the first argument and
    every one after it that names a log (:func:`_is_log_argument`), then the signals."""
    logs, rest = [first], list(rest)
    while rest and _is_log_argument(rest[0]):
        logs.append(rest.pop(0))
    return logs, rest


def cmd_plot(args: argparse.Namespace) -> int:
    from blocksim.h5log import open_log
    from blocksim.metrics import MetricsError
    from blocksim.plotting import check_figure, plot_preset, plot_signals
    logs, signals = plot_arguments(args.h5, args.signals)
    for log in logs:
        open_log(log).close()                  # a file that is not a log: its one line, before any work
    twice = [log for i, log in enumerate(logs) if any(os.path.samefile(log, other) for other in logs[:i])]
    if twice:
        raise CommandError("is given twice: each log is overlaid once", twice[0])
    if bool(signals) == bool(args.preset):
        raise CommandError("give either signals or --preset" + (" (the other arguments are all logs)" if
                                                                 len(logs) > 1 and not signals else ""), args.h5)
    inputs = [(log, "the log being plotted") for log in logs]
    check_figure(args.output, inputs)
    with errors_at(args.h5, KeyError, MetricsError):
        if args.preset:
            plot_preset(logs if len(logs) > 1 else args.h5, args.preset, args.output, start=args.start, end=args.end)
        else:
            plot_signals(logs if len(logs) > 1 else args.h5, signals, args.output, start=args.start, end=args.end)
    print(f"wrote {args.output}")
    return 0


def add_graph(sub: argparse._SubParsersAction) -> None:
    """``blocksim graph``."""
    p = sub.add_parser("graph", help="draw the diagram (rates coloured) to SVG, PNG or DOT")
    p.add_argument("diagram")
    p.add_argument("-o", "--output", required=True)
    add_set(p)
    p.set_defaults(func=cmd_graph)


def cmd_graph(args: argparse.Namespace) -> int:
    from blocksim.compiler import build_layout
    from blocksim.plotting import check_graph, draw_graph
    from blocksim.simulation import input_files
    if not args.output.endswith((".svg", ".png", ".dot")):
        raise CommandError("the output must end in .svg, .png or .dot", args.output)
    model, overrides = _load(args.diagram, args.set, args.scenario, allow_imports=args.allow_import)
    inputs = input_files(model)
    check_graph(args.output, inputs)
    draw_graph(build_layout(model, overrides), args.output, inputs)
    print(f"wrote {args.output}")
    return 0


def add_golden(sub: argparse._SubParsersAction) -> None:
    """``blocksim golden``."""
    p = sub.add_parser("golden", help="record or compare a golden-waveform reference")
    p.add_argument("action", choices=["record", "compare"])
    p.add_argument("diagram")
    p.add_argument("golden")
    p.add_argument("--rtol", type=tolerance_value, help="record: relative tolerance (of max |signal|; default 1e-6)")
    p.add_argument("--atol", type=tolerance_value, help="record: absolute tolerance (default 1e-9)")
    p.add_argument("--stop-time", type=stop_time_value, help="record: simulated seconds")
    add_set(p)
    p.set_defaults(func=cmd_golden, check_values=_check_golden)


def _check_golden(args: argparse.Namespace) -> None:
    """``--rtol``, ``--atol``, ``--stop-time`` are for ``record`` (``compare`` uses the golden's)."""
    if args.action == "compare":
        for flag in ("rtol", "atol", "stop_time"):
            if getattr(args, flag) is not None:
                raise CommandError("only for 'golden record': 'golden compare' uses the tolerances, stop time "
                                   "and seed recorded in the golden file", "--" + flag.replace("_", "-"))
    args.rtol = 1e-6 if args.rtol is None else args.rtol
    args.atol = 1e-9 if args.atol is None else args.atol


def cmd_golden(args: argparse.Namespace) -> int:
    from blocksim import golden
    from blocksim.h5log import open_log
    model, overrides = _load(args.diagram, args.set, args.scenario, allow_imports=args.allow_import)
    if args.action == "record":
        _check_log_target(model, args.golden, args.stop_time)
    else:
        open_log(args.golden).close()          # a file that is not a log: its one line, before the compile
    sim = model.compile(overrides)
    if args.action == "record":
        golden.record(sim, args.golden, rtol=args.rtol, atol=args.atol, stop_time=args.stop_time)
        print(f"recorded {args.golden} from {args.diagram} (rtol {args.rtol:g}, atol {args.atol:g})")
        return 0
    rows = golden.compare(sim, args.golden)
    print(golden.format_report(rows))
    bad = [r for r in rows if not r.ok]
    print(f"{len(rows) - len(bad)} of {len(rows)} signals within tolerance of {args.golden}")
    return EXIT_MISMATCH if bad else 0


#: The verbs in the order ``blocksim --help`` lists them.
VERBS = (add_run, add_train, add_compare, add_check, add_blocks, add_plot, add_metrics, add_graph, add_golden)


class _Parser(argparse.ArgumentParser):
    """argparse's parser, whose one-line errors cut any long word of user input (an unknown
    option, an invalid choice) to ``limits.MAX_QUOTE_CHARS`` characters."""

    def error(self, message: str):
        import re

        from blocksim.limits import MAX_QUOTE_CHARS as limit
        # longer than a quote that _quote has cut already (its quotes and '...' around it)
        super().error(re.sub(r"\S{%d,}" % (limit + 8), lambda m: m.group(0)[:limit] + "...", message))


def build_parser() -> argparse.ArgumentParser:
    """The ``blocksim`` argument parser: one subparser per verb (:data:`VERBS`)."""
    from blocksim import __version__
    parser = _Parser(prog="blocksim", description="Block-diagram simulator: YAML diagrams compiled "
                     "into one numba schedule.")
    parser.add_argument("--version", action="version", version=f"blocksim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for add_verb in VERBS:
        add_verb(sub)
    return parser


def _on_signal(signum, frame):
    """SIGTERM and Ctrl-C end a run after its current chunk (the log keeps every flushed chunk
    and the command exits 130); outside a run they interrupt at once."""
    from blocksim.simulation import request_stop
    if not request_stop():
        raise KeyboardInterrupt


def run_guarded(func: Callable[[], int], label: str = "blocksim") -> int:
    """``func()`` with the command line's handling of a user's mistakes and interruptions, the
    one place that prints them: a DiagramError prints its file:line:col message (exit 2), a
    PathError its ``PATH: error: CAUSE`` line (its exit status), a CommandError its line (its exit status), a SimulationError ``label: error: ...`` (exit 1), an
    interruption a line (exit 130); no traceback. The scripts in ``scripts/`` run their ``main``
    through it too."""
    from blocksim.errors import DiagramError, PathError, SimulationError
    from blocksim.simulation import Interrupted
    try:
        return func()
    except DiagramError as exc:
        print(exc.format(), file=sys.stderr)
        return EXIT_DIAGRAM
    except PathError as exc:
        print(exc.format(), file=sys.stderr)
        return exc.exit_code
    except CommandError as exc:
        print(exc, file=sys.stderr)
        return exc.exit_code
    except SimulationError as exc:
        print(f"{label}: error: {exc}", file=sys.stderr)
        return EXIT_MISMATCH
    except Interrupted as exc:
        where = f"; {exc.path} holds {exc.rows} samples up to the interruption" if exc.path else ""
        print(f"blocksim: interrupted at t = {exc.t:.6g} s{where}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        print("blocksim: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


#: The exit status when stdout or stderr is a pipe closed by its reader (``blocksim blocks | head``):
#: 128 + SIGPIPE, what a shell reports for ``cat`` in the same place.
EXIT_BROKEN_PIPE = 128 + 13


def _open_standard_streams() -> None:
    """A closed stdin, stdout or stderr (``blocksim ... >&-``) becomes /dev/null: what the command
    prints there is dropped (its exit status still says how it went), and no file the command
    opens (a log) takes descriptor 1 or 2, where prints and C libraries' messages would land."""
    for fd, name in ((0, "stdin"), (1, "stdout"), (2, "stderr")):
        try:
            os.fstat(fd)
            continue
        except OSError:
            pass
        null = os.open(os.devnull, os.O_RDWR)
        if null != fd:
            os.dup2(null, fd)
            os.close(null)
        if getattr(sys, name) is None:
            setattr(sys, name, open(fd, "r" if fd == 0 else "w", encoding="utf-8", closefd=False))


def _one_line_cache_warnings(show: Callable) -> Callable:
    """A warnings.showwarning for the CLI: a compile-cache warning is its own one line on stderr
    (``PATH: warning: CAUSE: what was done``); every other warning goes to ``show``."""
    def show_warning(message, category, filename, lineno, file=None, line=None):
        nbutil = sys.modules.get("blocksim.nbutil")
        if nbutil is not None and issubclass(category, nbutil.CacheWarning):
            print(message, file=sys.stderr if file is None else file)
        else:
            show(message, category, filename, lineno, file, line)
    return show_warning


def _silence_broken_pipe() -> int:
    """After a BrokenPipeError: /dev/null over stdout and stderr, so that the interpreter's last
    flush at exit does not fail again and print (the Python docs' recipe); the exit status."""
    null = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.stdout, sys.stderr):
        try:
            os.dup2(null, stream.fileno())
        except (OSError, AttributeError, ValueError):
            pass
    return EXIT_BROKEN_PIPE


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``blocksim`` console script. Every command's values are checked before
    it starts (argparse's types, then the verb's ``check_values``); a pipe closed by its reader ends the
    command silently with :data:`EXIT_BROKEN_PIPE`."""
    _open_standard_streams()
    try:
        try:
            args = build_parser().parse_args(argv)
        except SystemExit:
            sys.stdout.flush()       # --help into a closed pipe: the BrokenPipeError is here
            raise
        previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
        import blocksim.api
        announce, blocksim.api.default_on_compile = blocksim.api.default_on_compile, announce_compile
        show = warnings.showwarning
        warnings.showwarning = _one_line_cache_warnings(show)
        try:
            def command() -> int:
                if getattr(args, "check_values", None) is not None:
                    args.check_values(args)
                return args.func(args)
            status = run_guarded(command, getattr(args, "diagram", "") or "blocksim")
            sys.stdout.flush()
            return status
        finally:
            warnings.showwarning = show
            blocksim.api.default_on_compile = announce
            for signum, handler in previous.items():
                signal.signal(signum, handler)
    except BrokenPipeError:
        return _silence_broken_pipe()


if __name__ == "__main__":
    sys.exit(main())
