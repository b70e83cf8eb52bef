"""The block contract: a block type declares ports, parameters, states and sample time,
and provides numba-compilable kernels; the engine does everything else.

Kernels are plain Python functions written in the numba subset, given as static methods:

``output(t, x, z, u, p, y)``
    write the outputs ``y`` at time ``t`` from continuous states ``x``, discrete states
    ``z``, the concatenated inputs ``u`` (ports in declaration order) and the packed
    parameters ``p``.
``update(t, x, z, u, p, y)``
    discrete blocks: advance ``z`` in place at a sample hit, after every output is known;
    ``y`` holds this block's outputs at the hit (read it instead of recomputing them).
    A continuous block may have discrete states too (modes, like Simulink's mode vector): its
    ``update`` runs once per base step, before the solver's stages, which all see the same ``z``.
``derivative(t, x, z, u, p, dx)``
    continuous blocks: write ``dx/dt``.
``project(t, x, z, u, p, x0)``
    continuous blocks, optional: after each completed base step, correct the new state ``x``
    in place (``x0`` is the state at the start of the step, ``t`` the end of the step). This is
    where a state that must not cross a bound (a diode's current at its zero crossing, an
    integrator at its limit) is clamped, since a fixed-step solver cannot stop at the crossing.

All arrays are 1-D float64. Parameters arrive packed (see :meth:`Block.pack`) so that a
parameter change rewrites numbers in an array and never recompiles.

A block with *table* parameters (``Param(..., table=True)``: profiles, section lists, lookup
data, whose length is data) gets more room in the parameter memory than it packs today
(:func:`parameter_capacity`), filled with NaN after the packed numbers, so that a table of
another length runs on the same compiled schedule. Its kernels therefore read every length
from the packed numbers (pack it as a header), never from ``p.size``.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import numpy as np

from .limits import quote

# Sample-time kinds, as Simulink users know them.
INHERITED = -1.0   #: take the rate of the driving blocks
CONTINUOUS = 0.0   #: evaluated at every solver stage
CONSTANT = math.inf  #: never changes during a run (evaluated at every base step: cheap and always fresh)


class ParamError(ValueError):
    """A parameter value of the wrong type or out of range; the message names the parameter."""


class WidthError(ValueError):
    """Port widths that do not fit together; ``port`` names the offending port."""

    def __init__(self, port: str, message: str):
        super().__init__(message)
        self.port = port


@dataclass
class Param:
    """A block parameter declaration.

    kind: ``float``, ``int``, ``bool``, ``vector`` (1-D floats, a scalar is taken as length 1),
    ``matrix`` (2-D floats), ``str``, ``choice`` (one of ``choices``) or ``path`` (a file name,
    relative to the diagram file that gives it).
    ``structural`` parameters shape the compiled code (port counts, widths, kernel branches);
    every other numeric parameter can be changed after compilation. ``table`` marks a vector or
    matrix whose *length* is data too (a profile's breakpoints, a list of sections): changing
    it recompiles only when the block's packed parameters outgrow their capacity
    (:func:`parameter_capacity`).
    """

    kind: str = "float"
    default: Any = None
    unit: str = ""
    doc: str = ""
    min: float | None = None
    max: float | None = None
    choices: tuple = ()
    structural: bool = False
    required: bool = False
    table: bool = False

    def __post_init__(self) -> None:
        if self.table and (self.kind not in ("vector", "matrix") or self.structural):
            raise TypeError("a table parameter is a non-structural vector or matrix")

    def coerce(self, name: str, value: Any) -> Any:
        """Check and convert a user value; raises ParamError with a message naming ``name``."""
        kind = self.kind
        try:
            if kind == "float":
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ParamError(f"parameter '{name}' must be a number, got {_show(value)}")
                out: Any = float(value)
                self._range(name, out)
                return out
            if kind == "int":
                if isinstance(value, bool) or not isinstance(value, (int, float)) or float(value) != int(value):
                    raise ParamError(f"parameter '{name}' must be an integer, got {_show(value)}")
                out = int(value)
                self._range(name, out)
                return out
            if kind == "bool":
                if isinstance(value, bool):
                    return value
                if isinstance(value, (int, float)) and value in (0, 1):
                    return bool(value)
                raise ParamError(f"parameter '{name}' must be true or false, got {_show(value)}")
            if kind == "vector":
                if isinstance(value, np.ndarray):
                    value = value.tolist()
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    value = [value]
                arr = np.asarray(value, dtype=float) if _is_numeric_list(value) else None
                if arr is None or arr.ndim != 1:
                    raise ParamError(f"parameter '{name}' must be a number or a list of numbers, got {_show(value)}")
                for v in arr:
                    self._range(name, float(v))
                return arr
            if kind == "matrix":
                if isinstance(value, np.ndarray):
                    value = value.tolist()
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    value = [[value]]
                if _is_numeric_list(value) and value and not isinstance(value[0], list):
                    value = [value]
                arr = np.asarray(value, dtype=float) if _is_numeric_list(value) else None
                if arr is None or arr.ndim != 2:
                    raise ParamError(f"parameter '{name}' must be a matrix (a list of rows), got {_show(value)}")
                return arr
            if kind in ("str", "choice", "path"):
                if not isinstance(value, str):
                    raise ParamError(f"parameter '{name}' must be a string, got {_show(value)}")
                if self.choices and value not in self.choices:
                    raise ParamError(f"parameter '{name}' must be one of {', '.join(map(repr, self.choices))}, "
                                     f"got {value!r}")
                return value
        except (TypeError, ValueError) as exc:
            if isinstance(exc, ParamError):
                raise
            raise ParamError(f"parameter '{name}' has a bad value {_show(value)}") from None
        raise AssertionError(f"unknown parameter kind {kind}")

    def _range(self, name: str, v: float) -> None:
        if math.isnan(v):
            raise ParamError(f"parameter '{name}' is NaN")
        if self.min is not None and v < self.min:
            raise ParamError(f"parameter '{name}' = {v:g} is out of range: must be >= {self.min:g}")
        if self.max is not None and v > self.max:
            raise ParamError(f"parameter '{name}' = {v:g} is out of range: must be <= {self.max:g}")


def _is_numeric_list(value: Any) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return True
    if isinstance(value, (list, tuple, np.ndarray)):
        items = list(value)
        if not items:
            return True
        return all(_is_numeric_list(v) for v in items)
    return False


def _show(value: Any) -> str:
    return quote(value)


@dataclass
class In:
    """An input port. ``width``: an int, ``None`` for any width, or the name of another port
    whose width it must equal. ``feedthrough``: the outputs read this input at the same instant."""

    width: int | str | None = None
    feedthrough: bool = True
    doc: str = ""


@dataclass
class Out:
    """An output port. ``width``: an int, or the name of an input port whose width it copies."""

    width: int | str = 1
    unit: str = ""
    doc: str = ""


@dataclass
class Rate:
    """A resolved rate: ``kind`` is 'continuous', 'discrete' or 'constant'; ticks of the base step."""

    kind: str
    period_ticks: int = 1
    offset_ticks: int = 0

    def describe(self, dt: float) -> str:
        if self.kind == "continuous":
            return "continuous"
        if self.kind == "constant":
            return "constant"
        text = f"discrete {self.period_ticks * dt:g} s ({self.period_ticks} ticks"
        if self.offset_ticks:
            text += f", offset {self.offset_ticks}"
        return text + ")"


class Block:
    """Base class of every block type. Subclasses set the class attributes and kernels.

    Class attributes
    ----------------
    type_name: registry key, ``family.Name``.
    params: name -> :class:`Param`.
    inputs / outputs: name -> :class:`In` / :class:`Out` (override :meth:`input_ports` /
        :meth:`output_ports` when the ports depend on parameters).
    sample_time: default rate (``INHERITED``, ``CONTINUOUS``, ``CONSTANT`` or a period in s).
    discrete_states: the block has discrete states, so its rate is never continuous.
    """

    type_name: ClassVar[str] = ""
    params: ClassVar[dict[str, Param]] = {}
    inputs: ClassVar[dict[str, In]] = {}
    outputs: ClassVar[dict[str, Out]] = {}
    sample_time: ClassVar[float] = INHERITED
    discrete_states: ClassVar[bool] = False

    output: ClassVar[Callable | None] = None
    update: ClassVar[Callable | None] = None
    derivative: ClassVar[Callable | None] = None
    project: ClassVar[Callable | None] = None

    def __init__(self, name: str, values: dict[str, Any]):
        self.name = name
        self.values = values          # coerced parameter values, every declared name present
        self.n_x = 0                  # continuous states
        self.n_z = 0                  # discrete states
        self.period_s = 0.0           # resolved sample period (0 for continuous/constant)
        self.in_widths: dict[str, int] = {}
        self.out_widths: dict[str, int] = {}

    # -- ports -----------------------------------------------------------------------------
    def input_ports(self) -> dict[str, In]:
        """The input ports of this instance (default: the class's ``inputs``)."""
        return dict(self.inputs)

    def output_ports(self) -> dict[str, Out]:
        """The output ports of this instance (default: the class's ``outputs``)."""
        return dict(self.outputs)

    # -- shapes ----------------------------------------------------------------------------
    def configure(self, in_widths: dict[str, int | None]) -> dict[str, int | None]:
        """Given the input widths known so far (None where still unknown), return the output
        widths that can be decided (None where not yet). Raise :class:`WidthError` on a
        mismatch. Called repeatedly until the widths settle; set ``n_x``/``n_z`` here when
        they depend on widths. The default follows the ``In``/``Out`` declarations."""
        ports = self.input_ports()
        for pname, port in ports.items():
            w = in_widths.get(pname)
            if w is None:
                continue
            if isinstance(port.width, int) and w != port.width:
                raise WidthError(pname, f"input '{pname}' must have width {port.width}, got {w}")
            if isinstance(port.width, str):
                other = in_widths.get(port.width)
                if other is not None and other != w:
                    raise WidthError(pname, f"input '{pname}' has width {w} but '{port.width}' has width {other}; "
                                            "they must match")
        out: dict[str, int | None] = {}
        for oname, oport in self.output_ports().items():
            out[oname] = oport.width if isinstance(oport.width, int) else in_widths.get(oport.width)
        return out

    # -- parameters and states -------------------------------------------------------------
    def pack(self) -> np.ndarray:
        """Numbers the kernels read as ``p``. Default: every numeric, non-structural parameter
        in declaration order, vectors and matrices flattened (row-major)."""
        parts = []
        for pname, spec in self.params.items():
            if spec.kind in ("str", "choice", "path") or spec.structural:
                continue
            parts.append(np.atleast_1d(np.asarray(self.values[pname], dtype=float)).ravel())
        return np.concatenate(parts) if parts else np.zeros(0)

    def initial_x(self, seed: int) -> np.ndarray:
        """Initial continuous states (default zeros)."""
        return np.zeros(self.n_x)

    def initial_z(self, seed: int) -> np.ndarray:
        """Initial discrete states (default zeros). ``seed`` is the run's seed mixed with the block name."""
        return np.zeros(self.n_z)

    def default_sample_time(self) -> float | tuple[float, float]:
        """The rate when the diagram gives none (default: the class's ``sample_time``)."""
        return self.sample_time

    # -- documentation ---------------------------------------------------------------------
    @classmethod
    def summary(cls) -> str:
        doc = (cls.__doc__ or "").strip()
        return doc.splitlines()[0] if doc else ""


#: The least room, in numbers, that a block with table parameters gets in the parameter memory.
MIN_TABLE_CAPACITY = 64


def has_tables(cls: type[Block]) -> bool:
    """Whether the block type declares a table parameter (``Param(..., table=True)``)."""
    return any(spec.table for spec in cls.params.values())


def parameter_capacity(cls: type[Block], n_packed: int) -> int:
    """The room a block of type ``cls`` that packs ``n_packed`` numbers gets in the parameter
    memory: exactly ``n_packed`` without table parameters; with them the next power of two, at
    least :data:`MIN_TABLE_CAPACITY`, so that tables of other lengths (another scenario's
    profile) fit the same compiled schedule and only a table that outgrows it recompiles."""
    if not has_tables(cls):
        return n_packed
    return max(MIN_TABLE_CAPACITY, 1 << max(n_packed - 1, 0).bit_length())


def pad_parameters(packed: np.ndarray, capacity: int) -> np.ndarray:
    """``packed`` followed by NaN up to ``capacity`` numbers (a kernel that reads past its
    tables then computes NaN, which the run reports, instead of stale numbers)."""
    if packed.size > capacity:
        raise ValueError(f"{packed.size} numbers do not fit a capacity of {capacity}")
    return np.concatenate([packed, np.full(capacity - packed.size, np.nan)])


def coerce_values(cls: type[Block], given: dict[str, Any]) -> dict[str, Any]:
    """Fill defaults and check every given value against ``cls.params``.

    Raises ParamError naming the parameter (unknown names included)."""
    out: dict[str, Any] = {}
    for pname in given:
        if pname not in cls.params:
            close = difflib.get_close_matches(pname, list(cls.params), n=3)
            hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
            known = f" (known: {', '.join(cls.params)})" if cls.params else " (it has none)"
            raise ParamError(f"block type '{cls.type_name}' has no parameter '{pname}'{hint or known}")
    for pname, spec in cls.params.items():
        if pname in given:
            out[pname] = spec.coerce(pname, given[pname])
        elif spec.required or spec.default is None:
            raise ParamError(f"parameter '{pname}' is required")
        else:
            out[pname] = spec.coerce(pname, spec.default)
    return out
