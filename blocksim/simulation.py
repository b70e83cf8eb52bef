"""A compiled diagram: reset, advance, read and write signals, change parameters, snapshot,
and run in chunks with HDF5 logging, progress and NaN/Inf detection."""
from __future__ import annotations

import hashlib
import os
import sys
import threading
import time as _time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .block import has_tables, pad_parameters
from .errors import DiagramError, SimulationError
from .h5log import H5Log
from .layout import Layout, Node, resolve_signal
from .limits import check_seed, max_memory_log_bytes, step_count
from .params import evaluate_blocks

CHUNK_SECONDS = 0.1          # simulated time between flushes, progress and Ctrl-C checks
MIN_CHUNK_STEPS = 100_000    # ... but never fewer base steps than this (keeps Python overhead negligible)


_STOP = threading.Event()
_ACTIVE_RUNS = 0


def request_stop() -> bool:
    """Ask the run in progress to stop after its current chunk (from a signal handler).

    Returns False when no run is in progress (the caller then interrupts as usual). Stopping
    between chunks, never inside a log write, keeps the HDF5 file consistent."""
    if _ACTIVE_RUNS:
        _STOP.set()
        return True
    return False


class Interrupted(Exception):
    """A run stopped by Ctrl-C or SIGTERM; the log holds every flushed chunk."""

    def __init__(self, t: float, path: str | None, rows: int):
        super().__init__(f"interrupted at t = {t:.6g} s")
        self.t, self.path, self.rows = t, path, rows


@dataclass
class Snapshot:
    """The whole state of a simulation at one step, taken by :meth:`Simulation.snapshot`:
    :meth:`Simulation.restore` of it gives a bit-identical continuation.

    Attributes:
        k: the step it was taken at (the time is ``k * dt``).
        mem: a copy of the simulation's one float64 array: signals, states, parameters and scratch.
        seed: the run seed in force.
        overrides: the parameter overrides in force (``set_param`` and those given to ``compile``).
        values: each block's parameter values, by block path.
    """

    k: int
    mem: np.ndarray      # signals, states, parameters and scratch
    seed: int
    overrides: dict = field(default_factory=dict)
    values: dict = field(default_factory=dict)   # block path -> parameter values


@dataclass
class RunResult:
    """What a run produced: the log path (or the log in memory), the steps and the wall time.

    ``result["block.port"]`` is a logged signal of a log kept in memory (a KeyError names the
    logged ones otherwise).

    Attributes:
        steps: base steps the run computed.
        t_end: the simulated time it stopped at [s].
        wall_s: wall-clock time of the run, compilation excluded [s].
        path: the HDF5 log it wrote, or None (a log in memory, or none).
        time: the time of each logged sample [s], for a log kept in memory; else None.
        signals: each logged signal of a log kept in memory, by name with ``/`` for ``.``
            (``"plant/y"``): one row per sample, one column per element of a wider signal.
    """

    steps: int
    t_end: float
    wall_s: float
    path: str | None = None
    time: np.ndarray | None = None
    signals: dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        key = name.replace(".", "/")
        if key in self.signals:
            return self.signals[key]
        raise KeyError(f"signal '{name}' was not logged (logged: {', '.join(self.signals)})")


def input_files(model, values: dict[str, dict[str, Any]] | None = None) -> list[tuple[str, str]]:
    """The files a diagram is made from, as (path, what) pairs: the diagram, its included subsystem
    and scenario files, and every file a block parameter of kind ``path`` names (a policy), with
    the parameter values ``values`` (block path -> values; default: the model's, evaluated). No
    output may replace one of them (:mod:`blocksim.outputs`)."""
    top = os.path.abspath(model.file)
    out = [(path, "the diagram" if path == top else "a file the diagram includes")
           for path in model.texts if os.path.isfile(path)]
    if values is None:
        values = evaluate_blocks(model, getattr(model, "overrides", {}) or {})
    for path, spec in model.blocks.items():
        for pname, pspec in spec.cls.params.items():
            value = values.get(path, {}).get(pname)
            if pspec.kind == "path" and isinstance(value, str) and os.path.isfile(value):
                out.append((value, f"the file of parameter '{path}.{pname}'"))
    return out


def _seed(value: Any) -> int:
    """A run seed given to the API: what the diagram's ``seed:`` accepts (limits.check_seed), or a
    SimulationError saying so (numpy integers are taken as the integers they are)."""
    if isinstance(value, np.integer):
        value = int(value)
    try:
        return check_seed(value)
    except ValueError as exc:
        raise SimulationError(str(exc)) from None


def _seed_for(seed: int, path: str) -> int:
    """A per-block seed from the run seed and the block's path (stable across runs and machines)."""
    digest = hashlib.sha256(f"{seed}:{path}".encode()).digest()
    return int.from_bytes(digest[:6], "little")


class Simulation:
    """A diagram compiled to one numba schedule. Create with ``blocksim.load(...).compile()``."""

    def __init__(self, layout: Layout, module, source: str, digest: str, overrides: dict[str, Any]):
        self.layout = layout
        self.model = layout.model
        self.module = module
        self.source = source
        self.digest = digest
        self.overrides: dict[str, Any] = dict(overrides)
        #: how the schedule came to be (blocksim.codegen.CompileInfo), set by the compiler
        self.compile_info: Any = None
        self.dt = layout.dt
        self.stop_time = float(self.model.solver["stop_time"])
        self._by_path = {n.path: n for n in layout.nodes}
        self._log_cols = np.array([j for s in layout.log_signals for j in range(*s.sig)], dtype=np.int64)
        m = module
        self.mem = np.zeros(m.N_MEM)     # signals, states, parameters and scratch, one array
        self.sig = self.mem[m.O_SIG:m.O_SIG + m.N_SIG]
        self.x = self.mem[m.O_X:m.O_X + m.N_X]
        self.z = self.mem[m.O_Z:m.O_Z + m.N_Z]
        self.p = self.mem[m.O_P:m.O_P + m.N_P]
        self.ub = self.mem[m.O_UB:m.O_UB + m.N_UB]
        for node in layout.nodes:
            self.p[slice(*node.p_slice)] = node._packed
        self.k = 0
        self.seed = self.model.seed
        self._no_log = np.zeros((1, 1))
        # Compile (or load from numba's cache) now, so that no run's timing includes it.
        self.module.chunk(0, 0, self.dt, self.mem, self._no_log, False, 1)
        self.reset(self.model.seed)

    def input_files(self) -> list[tuple[str, str]]:
        """The files this simulation was made from (:func:`input_files`)."""
        return input_files(self.model, {n.path: n.block.values for n in self.layout.nodes})

    # -- state -----------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """The current time (the next step to compute)."""
        return self.k * self.dt

    def _initial_states(self, seed: int, values: dict[str, dict] | None = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Initial signals and states for ``seed``; ``values`` replaces some blocks' parameter values."""
        sig = np.zeros(self.layout.n_sig)
        x = np.zeros(self.layout.n_x)
        z = np.zeros(self.layout.n_z)
        for node in self.layout.nodes:
            bseed = _seed_for(seed, node.path)
            saved = node.block.values
            if values and node.path in values:
                node.block.values = values[node.path]
            try:
                x0 = np.asarray(node.block.initial_x(bseed), dtype=float).ravel()
                z0 = np.asarray(node.block.initial_z(bseed), dtype=float).ravel()
            except ValueError as exc:      # ParamError, WidthError: an initial condition that does not fit
                raise SimulationError(f"block '{node.path}' ({node.cls.type_name}): {exc}") from None
            finally:
                node.block.values = saved
            if x0.size != node.block.n_x or z0.size != node.block.n_z:
                raise DiagramError(f"block '{node.path}': initial state has {x0.size}+{z0.size} values, expected "
                                   f"{node.block.n_x}+{node.block.n_z} (check the initial-condition parameter's "
                                   "length)", node.spec.loc)
            x[slice(*node.x_slice)] = x0
            z[slice(*node.z_slice)] = z0
            if node.external:
                sig[slice(*node.y_slice)] = node.block.initial_output()
        return sig, x, z

    def reset(self, seed: int | None = None) -> None:
        """Back to t = 0 with initial states (from the current parameter values) and ``seed``."""
        self.seed = self.model.seed if seed is None else _seed(seed)
        self.sig[:], self.x[:], self.z[:] = self._initial_states(self.seed)
        self.k = 0
        self._outputs_at(0)

    def _outputs_at(self, k: int) -> None:
        """Recompute every output at step k from the current state (no state changes)."""
        self.module.chunk(k, 0, self.dt, self.mem, self._no_log, False, 1)

    def snapshot(self) -> Snapshot:
        """Copy the whole state: step, signals, states, parameters, seed and overrides.

        Returns:
            A :class:`Snapshot` (a copy: running on does not change it) that :meth:`restore`
            returns to.
        """
        return Snapshot(self.k, self.mem.copy(), self.seed, dict(self.overrides),
                        {n.path: n.block.values for n in self.layout.nodes})

    def restore(self, snap: Snapshot) -> None:
        """Return to a snapshot's state exactly: running on from it repeats, bit for bit, what
        ran on from the moment it was taken.

        Args:
            snap: a :class:`Snapshot` taken by :meth:`snapshot`; its parameter values and
                overrides come back with it.
        """
        self.k = snap.k
        self.mem[:] = snap.mem
        self.seed = snap.seed
        self.overrides = dict(snap.overrides)
        for node in self.layout.nodes:
            node.block.values = snap.values.get(node.path, node.block.values)

    # -- signals and inputs ----------------------------------------------------------------
    def _signal_slice(self, name: str) -> slice:
        try:
            path, port = resolve_signal(self.model, self._by_path, name)
        except KeyError as exc:
            raise KeyError(exc.args[0]) from None
        return slice(*self._by_path[path].out_slices[port])

    def signal(self, name: str) -> np.ndarray:
        """The current value of an output, by ``block.port`` (``sub/block.port``); a copy."""
        return self.sig[self._signal_slice(name)].copy()

    def signal_view(self, name: str) -> np.ndarray:
        """A live view of an output's slot in the signal array (no copy; for tight Python loops)."""
        return self.sig[self._signal_slice(name)]

    def set_input(self, name: str, value: Any) -> None:
        """Write an external input (a ``ports.Inport`` block, by its path); held until the next write.
        Outputs that depend on it are recomputed at the start of the next step."""
        node = self._by_path.get(name.split(".")[0])
        if node is None or not node.external:
            known = [n.path for n in self.layout.nodes if n.external]
            raise KeyError(f"no external input '{name}' (inputs: {', '.join(known) or 'none'})")
        sl = slice(*node.y_slice)
        self.sig[sl] = np.broadcast_to(np.asarray(value, dtype=float), (sl.stop - sl.start,))

    # -- parameters ------------------------------------------------------------------------
    def get_param(self, name: str) -> Any:
        """A block parameter's current value, ``path.param``."""
        path, _, pname = name.rpartition(".")
        node = self._by_path.get(path)
        if node is None or pname not in node.block.values:
            raise KeyError(f"no block parameter '{name}'")
        return node.block.values[pname]

    def _packed_for(self, overrides: dict[str, Any]) -> tuple[np.ndarray, list[tuple[Node, dict]]]:
        values = evaluate_blocks(self.model, overrides)
        p = self.p.copy()
        changed = []
        for node in self.layout.nodes:
            new = values[node.path]
            old = node.block.values
            for pname, spec in node.cls.params.items():
                if spec.structural and not _equal(old[pname], new[pname]):
                    raise SimulationError(f"parameter '{node.path}.{pname}' is structural (it shapes the compiled "
                                          "schedule): recompile with model.compile(overrides) to change it")
            if any(not _equal(old[k], new[k]) for k in new):
                saved = node.block.values
                saved_n = (node.block.n_x, node.block.n_z)
                node.block.values = new
                try:
                    ports = node.block.input_ports()
                    node.block.configure(dict(node.block.in_widths))
                    same_shape = (node.block.n_x, node.block.n_z) == saved_n and all(
                        ports[q].feedthrough == node.in_ports[q].feedthrough for q in node.in_ports)
                    packed = np.asarray(node.block.pack(), dtype=float).ravel()
                except (ValueError, TypeError) as exc:
                    raise SimulationError(f"block '{node.path}': {exc}") from None
                finally:
                    node.block.values = saved
                    node.block.n_x, node.block.n_z = saved_n
                if not same_shape:
                    raise SimulationError(f"block '{node.path}': the new value changes its states or direct "
                                          "feedthrough, which shape the compiled schedule; recompile to change it")
                room = node.p_slice[1] - node.p_slice[0]
                if packed.size > room or (packed.size != room and not has_tables(node.cls)):
                    what = (f"its tables need {packed.size} numbers, more than the {room} compiled for them"
                            if has_tables(node.cls) else
                            f"the new value changes the parameter layout ({packed.size} numbers instead of {room})")
                    raise SimulationError(f"block '{node.path}': {what}; recompile to change it")
                p[slice(*node.p_slice)] = pad_parameters(packed, room)
                changed.append((node, new))
        return p, changed

    def set_param(self, name: str, value: Any) -> None:
        """Change a diagram parameter (``NAME``) or a block parameter (``path.param``) without
        recompiling. Initial conditions take effect at the next :meth:`reset`.

        Args:
            name: a diagram parameter (``Udc_ref``), a block parameter (``pi.kp``) or one inside
                a subsystem (``ctrl/pi.kp``).
            value: its new value: a number, a list, or an expression string as a diagram takes it.

        Raises:
            SimulationError: no parameter has that name, the value is refused (out of range,
                wrong type, an unknown name in an expression), or the parameter is structural or
                would change the schedule's shape: recompile with ``model.compile(overrides)``
                to change it.
        """
        self.set_params({name: value})

    def set_params(self, values: dict[str, Any]) -> None:
        """Change several parameters at once (see :meth:`set_param`)."""
        merged = {**self.overrides, **values}
        try:
            p, changed = self._packed_for(merged)
        except DiagramError as exc:
            raise SimulationError(exc.message) from None
        self.p[:] = p
        for node, new in changed:
            node.block.values = new
        self.overrides = merged

    # -- stepping --------------------------------------------------------------------------
    def advance(self, n_steps: int) -> None:
        """Advance by ``n_steps`` base steps without logging; signals then hold the outputs at the new time."""
        if n_steps <= 0:
            return
        self.module.chunk(self.k, int(n_steps), self.dt, self.mem, self._no_log, False, 1)
        self.k += int(n_steps)

    def _chunk_steps(self) -> int:
        return max(MIN_CHUNK_STEPS, int(round(CHUNK_SECONDS / self.dt)))

    def _check_finite(self, snap: Snapshot, n: int) -> None:
        """After a chunk: if anything went NaN/Inf, replay it step by step from its snapshot to
        name the first block and port, and the time. The SimulationError raised carries ``step``:
        the first step whose outputs or states are not finite (the log keeps the rows before it)."""
        if np.isfinite(self.sig).all() and np.isfinite(self.x).all() and np.isfinite(self.z).all():
            return
        self.restore(snap)
        for i in range(n + 1):
            k = self.k
            if i > 0:
                bad = self._first_bad(outputs=False)
                if bad:
                    raise _fault(f"{bad} became non-finite during the step from t = "
                                 f"{(k - 1) * self.dt:.9g} s (step {k - 1}){self._bad_inputs(bad)}", k)
            bad = self._first_bad(states=False)
            if bad:
                raise _fault(f"{bad} became non-finite at t = {k * self.dt:.9g} s (step {k})", k)
            if i == n:
                break
            self.module.chunk(k, 1, self.dt, self.mem, self._no_log, False, 1)
            self.k += 1
        raise _fault("a value became non-finite and could not be traced to a block", snap.k)

    def _bad_inputs(self, description: str) -> str:
        """For a block whose state went bad: which of its inputs are non-finite now, and from where."""
        path = description.split("'")[1]
        node = self._by_path[path]
        parts = []
        for pname, (src, sport) in node.drivers.items():
            a, b = self._by_path[src].out_slices[sport]
            if not np.isfinite(self.sig[a:b]).all():
                parts.append(f"input '{pname}' is fed by output '{sport}' of block '{src}' "
                             f"({self._by_path[src].cls.type_name}), non-finite at t = {self.t:.9g} s")
        return "; " + "; ".join(parts) if parts else ""

    def _first_bad(self, outputs: bool = True, states: bool = True) -> str:
        """The first block (in execution order) with a non-finite output or state, described."""
        for node in self.layout.nodes:
            if outputs:
                for o, (a, b) in node.out_slices.items():
                    if not np.isfinite(self.sig[a:b]).all():
                        return f"output '{o}' of block '{node.path}' ({node.cls.type_name})"
            if states and node.block.n_x and not np.isfinite(self.x[slice(*node.x_slice)]).all():
                return f"a continuous state of block '{node.path}' ({node.cls.type_name})"
            if states and node.block.n_z and not np.isfinite(self.z[slice(*node.z_slice)]).all():
                return f"a discrete state of block '{node.path}' ({node.cls.type_name})"
        return ""

    def run(self, stop_time: float | None = None, log: str | os.PathLike | None | bool = None,
            seed: int | None = None, progress: bool | None = None, decimation: int | None = None,
            reset: bool = True, log_attrs: dict[str, Any] | None = None) -> RunResult:
        """Run from t = 0 (``reset=True``) or from now, to ``stop_time``.

        The log holds the samples k = 0, d, 2d, ... (d the decimation) up to and including the
        step at ``stop_time``. A log file may replace only an earlier blocksim log that is none of
        the run's :meth:`input_files` (:mod:`blocksim.outputs`). An in-memory log larger than
        :func:`blocksim.limits.max_memory_log_bytes` is refused before the run; so is a run of
        more than :data:`blocksim.limits.MAX_STEPS` steps.

        Args:
            stop_time: the simulated time to stop at [s] (default: the diagram's ``solver.stop_time``).
            log: an HDF5 path to log to; ``None`` keeps the log in memory (``RunResult.signals``);
                ``False`` logs nothing.
            seed: the run seed when ``reset`` (default: the diagram's ``seed``); each block draws
                its random values from it and its own path.
            progress: show a progress bar on stderr (default: when stderr is a terminal).
            decimation: log every ``decimation``-th base step (default: the diagram's ``log.decimation``).
            reset: start from t = 0 with initial states (:meth:`reset`); ``False`` goes on from the
                current state and time.
            log_attrs: extra root attributes of the HDF5 log file.

        Returns:
            The :class:`RunResult`: steps, end time, wall time, and the log's path or its samples.

        Raises:
            Interrupted: on Ctrl-C/SIGTERM (the file holds every flushed chunk).
            SimulationError: on NaN/Inf, naming the block, the port and the time (the log, in its
                file or as the error's ``result``, keeps every row before the faulty step); on a
                stop time or seed out of range, or an in-memory log over the bound.
            PathError: when the log cannot be written (the file keeps its last flushed chunk
                where it can).
        """
        stop = self.stop_time if stop_time is None else float(stop_time)
        k_stop = self._steps(stop)        # the last logged step; no integration past it
        dec = int(decimation or self.model.log["decimation"])
        if reset:
            self.reset(seed)
        total = max(k_stop - self.k, 0)
        path = os.fspath(log) if isinstance(log, (str, os.PathLike)) else None
        keep = log is None
        chunk = self._chunk_steps()
        ncols = self.module.N_LOG
        k_first = self.k
        if keep:   # the whole log in one array, filled in place chunk by chunk
            data = _memory_log(_hits(k_first, k_stop + 1, dec) + 1, ncols)
        writer = H5Log(path, self.layout, self.seed, stop, dec, self.overrides, inputs=self.input_files(),
                       attrs=log_attrs) if path else None
        if not keep:
            buf = self._log_buffer(chunk // dec + 2, ncols)
        bar = _progress(progress, total, self.dt)
        start = _time.perf_counter()
        done = 0
        rows_total = 0
        global _ACTIVE_RUNS
        _ACTIVE_RUNS += 1
        _STOP.clear()
        try:
            while done < total:
                if _STOP.is_set():
                    _STOP.clear()
                    raise KeyboardInterrupt
                n = min(chunk, total - done)
                snap = self.snapshot()
                k0 = self.k
                target = data[rows_total:] if keep else buf
                rows = self.module.chunk(self.k, n, self.dt, self.mem, target, log is not False, dec)
                self.k += n
                done += n
                try:
                    self._check_finite(snap, n)
                except SimulationError as exc:
                    # keep every row before the faulty step: k0, ..., step - 1 (the multiples of dec)
                    good = min(_hits(k0, getattr(exc, "step", k0), dec), rows) if log is not False else 0
                    if writer is not None:
                        writer.append(buf[:good])
                    rows_total += good
                    exc.result = RunResult(steps=self.k - k_first, t_end=self.t, wall_s=_time.perf_counter() - start,
                                           path=writer.path if writer is not None else None)
                    if keep:
                        kept = data[:rows_total]
                        exc.result.time, exc.result.signals = kept[:, 0], _split(self.layout, kept)
                    raise
                if writer is not None:
                    writer.append(buf[:rows])
                rows_total += rows
                if bar is not None:
                    bar.update(n)
            if total == 0:
                self._outputs_at(self.k)
            if log is not False and self.k % dec == 0 and self.k >= k_first:
                row = self._log_row()
                if writer is not None:
                    writer.append(row[None, :])
                elif keep:
                    data[rows_total] = row
                rows_total += 1
        except KeyboardInterrupt:
            if writer is not None:
                writer.close(False, self.t)
            raise Interrupted(self.t, writer.path if writer and not writer.kept_old else None,
                              writer.rows if writer else rows_total) from None
        except BaseException:
            if writer is not None:
                writer.close(False, self.t)
            raise
        finally:
            _ACTIVE_RUNS -= 1
            if bar is not None:
                bar.close()
        wall = _time.perf_counter() - start
        result = RunResult(steps=total, t_end=self.t, wall_s=wall)
        if writer is not None:
            writer.close(True, self.t)
            result.path = writer.path
        elif keep:
            data = data[:rows_total]
            result.time, result.signals = data[:, 0], _split(self.layout, data)
        return result

    def _steps(self, stop: float) -> int:
        """The step of ``stop`` (limits.step_count: finite, >= 0, at most MAX_STEPS); SimulationError otherwise."""
        try:
            return step_count(stop, self.dt)
        except ValueError as exc:
            raise SimulationError(str(exc)) from None

    def _log_row(self, sig: np.ndarray | None = None, k: int | None = None) -> np.ndarray:
        """The log row of the current outputs: time, then every logged signal's elements."""
        sig = self.sig if sig is None else sig
        k = self.k if k is None else k
        return np.concatenate([[k * self.dt], sig[self._log_cols]])

    def _log_buffer(self, rows: int, cols: int) -> np.ndarray:
        buf = getattr(self, "_buf", None)
        if buf is None or buf.shape != (rows, cols):
            buf = self._buf = np.zeros((rows, cols))
        return buf

    # -- batches ---------------------------------------------------------------------------
    def run_batch(self, param_sets: Sequence[dict[str, Any]], stop_time: float | None = None,
                  logs: Sequence[str | os.PathLike | None] | None = None,
                  seeds: Sequence[int] | None = None) -> list[RunResult]:
        """Run one member per parameter set in one call (numba ``prange`` over the members), each
        from t = 0 with its own parameters (initial conditions included), seed and log. The
        simulation's own state is left as it was. Logs follow the rules of :meth:`run` (file
        targets, the memory bound, the step bound); every member logs with the diagram's
        ``log.decimation``.

        Args:
            param_sets: one dict of parameter values per member, as :meth:`set_param` takes them
                (``{"pi.kp": 2.0, "tau_s": 0.05}``), on top of the simulation's overrides.
            stop_time: the simulated time every member stops at [s] (default: the diagram's).
            logs: one HDF5 path per member, or None to keep that member's log in memory
                (default: all in memory); two members may not share a file.
            seeds: one run seed per member (default: the diagram's seed for all).

        Returns:
            One :class:`RunResult` per member, in the order of ``param_sets``.

        Raises:
            SimulationError: on NaN/Inf, naming the member and the first faulty step (its log
                keeps every row before it; the error's ``results`` hold the members' logs kept in
                memory), or a parameter set refused as :meth:`set_param` refuses it.
            ValueError: ``seeds`` or ``logs`` of another length than ``param_sets``, or two
                members logging to one file.
        """
        B = len(param_sets)
        if B == 0:
            return []
        stop = self.stop_time if stop_time is None else float(stop_time)
        k_stop = self._steps(stop)
        seeds = [_seed(s) for s in seeds] if seeds is not None else [self.model.seed] * B
        logs = [os.fspath(lg) if lg is not None else None for lg in logs] if logs is not None else [None] * B
        if len(seeds) != B or len(logs) != B:
            raise ValueError("seeds and logs need one entry per parameter set")
        named = [os.path.abspath(lg) for lg in logs if lg]
        if len(set(named)) != len(named):
            dup = next(lg for lg in logs if lg and named.count(os.path.abspath(lg)) > 1)
            raise ValueError(f"two batch members log to '{dup}': give each its own file")
        L = self.layout
        m = self.module
        dec = int(self.model.log["decimation"])
        chunk = self._chunk_steps()
        ncols = m.N_LOG
        in_memory = sum(lg is None for lg in logs)
        if in_memory:
            _memory_log(_hits(0, k_stop + 1, dec) + 1, ncols, in_memory)   # the check; the pieces come later
        MEM = np.zeros((B, m.N_MEM))
        for b, ps in enumerate(param_sets):
            try:
                MEM[b, m.O_P:m.O_P + m.N_P], changed = self._packed_for({**self.overrides, **ps})
            except DiagramError as exc:
                raise SimulationError(f"batch member {b}: {exc.message}") from None
            sig, x, z = self._initial_states(seeds[b], {node.path: new for node, new in changed})
            MEM[b, m.O_SIG:m.O_SIG + m.N_SIG], MEM[b, m.O_X:m.O_X + m.N_X], MEM[b, m.O_Z:m.O_Z + m.N_Z] = sig, x, z
            m.chunk(0, 0, self.dt, MEM[b], self._no_log, False, 1)
        LOG = np.zeros((B, chunk // dec + 2, ncols))
        ROWS = np.zeros(B, dtype=np.int64)
        writers: list[H5Log | None] = []
        try:
            for b, lg in enumerate(logs):
                writers.append(H5Log(lg, L, seeds[b], stop, dec, {**self.overrides, **param_sets[b]},
                                     inputs=self.input_files()) if lg else None)
        except BaseException:
            for w in writers:
                if w is not None:
                    w.abandon()
            raise
        pieces: list[list[np.ndarray]] = [[] for _ in range(B)]
        state = slice(0, m.O_P)          # signals and states (parameters may be +-inf limits)
        start = _time.perf_counter()
        done = 0
        try:
            while done < k_stop:
                n = min(chunk, k_stop - done)
                before = MEM.copy()
                m.chunk_batch(done, n, self.dt, MEM, LOG, True, dec, ROWS)
                bad = [b for b in range(B) if not np.isfinite(MEM[b, state]).all()]
                faults = {b: self._batch_fault(before[b], done, n, state) for b in bad}
                for b in range(B):
                    rows = int(ROWS[b]) if b not in faults else min(_hits(done, faults[b], dec), int(ROWS[b]))
                    if writers[b] is not None:
                        writers[b].append(LOG[b, :rows])
                    else:
                        pieces[b].append(LOG[b, :rows].copy())
                if bad:
                    b = bad[0]
                    exc = SimulationError(f"batch member {b} became non-finite at t = {faults[b] * self.dt:.9g} s "
                                          f"(step {faults[b]}); run it alone to name the block")
                    exc.step = faults[b]
                    exc.results = [self._batch_result(L, pieces[i], logs[i], done + n, 0.0) for i in range(B)]
                    done += n
                    raise exc
                done += n
            for b in range(B):       # each chunk ends with the outputs at its final step
                if k_stop % dec == 0:
                    row = self._log_row(MEM[b, m.O_SIG:m.O_SIG + m.N_SIG], k_stop)[None, :]
                    if writers[b] is not None:
                        writers[b].append(row)
                    else:
                        pieces[b].append(row)
        finally:
            for b, w in enumerate(writers):
                if w is not None:
                    w.close(done >= k_stop, done * self.dt)
        wall = _time.perf_counter() - start
        return [self._batch_result(L, pieces[b], logs[b], k_stop, wall) for b in range(B)]

    @staticmethod
    def _batch_result(layout: Layout, pieces: list[np.ndarray], path: str | None, k: int, wall: float) -> RunResult:
        r = RunResult(steps=k, t_end=k * layout.dt, wall_s=wall, path=path)
        if path is None:
            data = np.concatenate(pieces) if pieces else np.zeros((0, 1 + sum(s.sig[1] - s.sig[0]
                                                                             for s in layout.log_signals)))
            r.time, r.signals = data[:, 0].copy(), _split(layout, data)
        return r

    def _batch_fault(self, mem: np.ndarray, k0: int, n: int, state: slice) -> int:
        """The first step of a batch member's chunk (from its memory ``mem`` at step k0) whose
        signals or states are not finite, found by replaying it step by step."""
        mem = mem.copy()
        if not np.isfinite(mem[state]).all():
            return k0
        for k in range(k0, k0 + n):
            self.module.chunk(k, 1, self.dt, mem, self._no_log, False, 1)
            if not np.isfinite(mem[state]).all():
                return k + 1
        return k0 + n


def _split(layout: Layout, data: np.ndarray) -> dict[str, np.ndarray]:
    """Each logged signal as a view of the log's columns."""
    out = {}
    col = 1
    for s in layout.log_signals:
        w = s.sig[1] - s.sig[0]
        out[s.name] = data[:, col] if w == 1 else data[:, col:col + w]
        col += w
    return out


def _fault(message: str, step: int) -> SimulationError:
    """A NaN/Inf error that carries the first faulty step (``step``)."""
    exc = SimulationError(message)
    exc.step = step
    return exc


def _memory_log(rows: int, cols: int, members: int = 1) -> np.ndarray:
    """The array of an in-memory log, after checking its size against limits.max_memory_log_bytes()."""
    need = float(rows) * cols * 8 * members
    limit = max_memory_log_bytes()
    if need > limit:
        raise SimulationError(f"the log kept in memory would take {need / 2**30:.3g} GiB ({rows} rows x {cols} columns"
                              f"{f' x {members} members' if members > 1 else ''}), more than the limit of "
                              f"{limit / 2**30:.3g} GiB (half the memory): log to a file, decimate (the diagram's "
                              "log.decimation) or run a shorter time")
    try:
        return np.empty((rows, cols))
    except MemoryError:
        raise SimulationError(f"no memory for the log kept in memory ({need / 2**30:.3g} GiB): log to a file, "
                              "decimate (the diagram's log.decimation) or run a shorter time") from None


def _hits(k_start: int, k_stop: int, dec: int) -> int:
    """How many k in [k_start, k_stop) are multiples of dec (the rows a log gets)."""
    return (k_stop - 1) // dec - (k_start - 1) // dec if k_stop > k_start else 0


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    return a == b


def _progress(flag: bool | None, total: int, dt: float):
    if flag is None:
        flag = sys.stderr.isatty()
    if not flag or total < 1:
        return None
    from tqdm import tqdm   # here, not at the top: only a run with a progress bar needs it
    return tqdm(total=total, unit="step", unit_scale=True, dynamic_ncols=True, leave=False,
                desc="simulating")
