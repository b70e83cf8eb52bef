"""The ``metrics:`` and ``plots:`` sections of a diagram: their schema, defaults and checks.

Both sections name logged signals and say what they mean, so that the generic analysis
(:mod:`blocksim.metrics`, :mod:`blocksim.compare`, :mod:`blocksim.plotting`) needs no knowledge of
any particular diagram. The schema is documented in docs/metrics.md.

One checker per section serves two readers: the diagram loader (:func:`parse_metrics`,
:func:`parse_plots`: numbers may be expressions of the diagram's parameters, a mistake is a
:class:`~blocksim.errors.DiagramError` at its line and column) and the log reader
(:func:`check_metrics`, :func:`check_plots`: the JSON the log stores, a mistake is a
:class:`SpecError` naming the key).
"""
from __future__ import annotations

import difflib
import math
import re
from typing import Any, Sequence

from .errors import DiagramError, Location
from .expr import ExpressionError, evaluate
from .limits import quote
from .yamlio import key_loc, loc_of, value_loc

__all__ = ["SpecError", "METRICS_DEFAULTS", "LABEL_DEFAULTS", "METRICS_KEYS", "SEGMENT_KEYS", "PLOT_VIEW_KEYS",
           "PANEL_KEYS", "AXIS_KEYS", "LINE_KEYS", "check_band", "parse_signal", "check_metrics", "signal_refs",
           "check_plots", "view_signals", "parse_metrics", "parse_plots"]


class SpecError(ValueError):
    """A bad ``metrics``/``plots`` specification; ``path`` is the key path to the culprit
    (``("segments", 1, "end")``), ``at_key`` whether the key itself is wrong (an unknown key)."""

    def __init__(self, message: str, path: Sequence[Any] = (), at_key: bool = False):
        super().__init__(message)
        self.message = message
        self.path = tuple(path)
        self.at_key = at_key


# -- the metrics section ------------------------------------------------------------------------------

#: Defaults of the optional numeric keys (``average_s`` None: one ripple period, 1/``ripple_hz``).
METRICS_DEFAULTS: dict[str, Any] = {"fundamental_hz": 50.0, "ripple_hz": 100.0, "band": 0.02, "harmonics": 50,
                                    "cycles": 10, "average_s": None}
#: How the printed tables name the controlled signal: ``signal`` its name (u_dc), ``symbol`` the
#: letter of its formulas (U: U_max, dU_pp), ``reference`` its set-point (U*), ``unit`` (V).
LABEL_DEFAULTS: dict[str, str] = {"signal": "y", "symbol": "y", "reference": "r", "unit": ""}
_SIGNAL_KEYS = ("signal", "reference_signal", "hold")
_NUMBER_KEYS = ("reference", *METRICS_DEFAULTS)
METRICS_KEYS = (*_SIGNAL_KEYS, *_NUMBER_KEYS, "currents", "power_factor", "segments", "labels")
SEGMENT_KEYS = ("name", "start", "end", "disturbance", "reference")
_SEGMENT_NUMBERS = ("start", "end", "disturbance", "reference")


def _unknown(mapping: dict, known: Sequence[str], what: str, path: tuple) -> None:
    for key in mapping:
        if key not in known:
            close = difflib.get_close_matches(str(key), list(known), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else f" (known: {', '.join(known)})"
            raise SpecError(f"unknown {what} key '{key}'{hint}", (*path, key), at_key=True)


def _number(value: Any, path: tuple, what: str, positive: bool = False, nonzero: bool = False) -> float:
    try:        # an integer beyond the floats (10**400) is not a number a metric can use
        finite = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(float(value))
    except OverflowError:
        finite = False
    if not finite:
        raise SpecError(f"{what} must be a finite number, got {quote(value)}", path)
    if positive and value <= 0:
        raise SpecError(f"{what} must be positive, got {value!r}", path)
    if nonzero and value == 0:
        raise SpecError(f"{what} must not be zero (metrics are relative to it)", path)
    return float(value)


def _integer(value: Any, least: int, path: tuple, what: str) -> int:
    if isinstance(value, float) and value.is_integer():
        value = int(value)                       # an expression evaluated to 10.0
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise SpecError(f"{what} must be an integer >= {least}, got {value!r}", path)
    return value


def check_band(band: Any) -> float:
    """``band`` as a float, or :class:`SpecError` unless 0 < band < 1 (a fraction of the reference)."""
    try:
        value = float(band)
    except (TypeError, ValueError):
        raise SpecError(f"the settling band must be a number, got {band!r}", ("band",)) from None
    if not 0.0 < value < 1.0:
        raise SpecError(f"the settling band is a fraction of the reference: 0 < band < 1, got {band!r}", ("band",))
    return value


_SIGNAL_RE = re.compile(r"^(?P<name>[^\[\]]+?)(?:\[(?P<col>\d+)\])?$")


def parse_signal(ref: str) -> tuple[str, int | None]:
    """``'block/path.port[k]'`` → (``'block/path/port'``, k); the ``[k]`` suffix is optional, and a name
    already written with slashes only (``'block/port'``) is taken as the dataset path."""
    m = _SIGNAL_RE.match(ref.strip()) if isinstance(ref, str) else None
    if not m:
        raise SpecError(f"bad signal name {ref!r}: expected 'block/path.port' or 'block/path.port[k]'")
    name = m.group("name")
    last = name.rpartition("/")[2]
    if "." in last:
        block, _, port = name.rpartition(".")
        name = f"{block}/{port}"
    return name, (int(m.group("col")) if m.group("col") is not None else None)


def _signal(value: Any, path: tuple, what: str) -> str:
    if not isinstance(value, str):
        raise SpecError(f"{what} must be a signal name, got {value!r}", path)
    try:
        parse_signal(value)
    except SpecError as exc:
        raise SpecError(f"{what}: {exc.message}", path) from None
    return value


def _segments(raw: Any) -> list[dict[str, Any]]:
    if not isinstance(raw, list):
        raise SpecError(f"'segments' must be a list, got {raw!r}", ("segments",))
    segs = []
    for k, s in enumerate(raw):
        at = ("segments", k)
        if not isinstance(s, dict) or "start" not in s:
            raise SpecError(f"segment {k + 1} must be a mapping with at least 'start', got {s!r}", at)
        _unknown(s, SEGMENT_KEYS, "segment", at)
        name = str(s.get("name", f"segment {k + 1}"))
        seg = {"name": name, "start": _number(s["start"], (*at, "start"), f"segment '{name}' 'start'")}
        nxt = raw[k + 1].get("start") if k + 1 < len(raw) and isinstance(raw[k + 1], dict) else None
        if s.get("end") is not None:
            seg["end"] = _number(s["end"], (*at, "end"), f"segment '{name}' 'end'")
        else:
            seg["end"] = float(nxt) if isinstance(nxt, (int, float)) and not isinstance(nxt, bool) else None
        seg["disturbance"] = seg["start"] if s.get("disturbance") is None else \
            _number(s["disturbance"], (*at, "disturbance"), f"segment '{name}' 'disturbance'")
        seg["reference"] = None if s.get("reference") is None else \
            _number(s["reference"], (*at, "reference"), f"segment '{name}' 'reference'", nonzero=True)
        if seg["end"] is not None and seg["end"] <= seg["start"]:
            raise SpecError(f"segment '{name}' ends at {seg['end']:g} s, not after its start {seg['start']:g} s",
                            (*at, "end"))
        if seg["disturbance"] < seg["start"] or (seg["end"] is not None and seg["disturbance"] >= seg["end"]):
            raise SpecError(f"segment '{name}': the disturbance at {seg['disturbance']:g} s is outside the segment",
                            (*at, "disturbance"))
        segs.append(seg)
    return segs


def check_metrics(raw: Any) -> dict[str, Any]:
    """Check a ``metrics`` specification (numbers already evaluated) and fill in its defaults.

    Returns every key of :data:`METRICS_KEYS`: ``signal``, ``reference_signal``, ``hold`` (None when
    not given), ``currents`` as {label: signal}, ``power_factor`` (None or {voltage, current}),
    ``segments`` as a list of {name, start, end (None: the end of the run), disturbance, reference
    (None: the global one)}, ``labels`` with every key of :data:`LABEL_DEFAULTS`. Raises
    :class:`SpecError` for an unknown key or a bad value.
    """
    if not isinstance(raw, dict):
        raise SpecError(f"the metrics specification must be a mapping, got {type(raw).__name__}")
    _unknown(raw, METRICS_KEYS, "metrics", ())
    out: dict[str, Any] = {**METRICS_DEFAULTS, **raw}
    for key in ("fundamental_hz", "ripple_hz"):
        out[key] = _number(out[key], (key,), f"'{key}'", positive=True)
    out["band"] = _number(out["band"], ("band",), "'band'")
    try:
        check_band(out["band"])
    except SpecError as exc:
        raise SpecError(f"'band': {exc.message}", ("band",)) from None
    out["average_s"] = 1.0 / out["ripple_hz"] if out["average_s"] is None else \
        _number(out["average_s"], ("average_s",), "'average_s'")
    if out["average_s"] < 0:
        raise SpecError(f"'average_s' must be >= 0 (0: the raw samples), got {out['average_s']!r}", ("average_s",))
    out["harmonics"] = _integer(out["harmonics"], 2, ("harmonics",), "'harmonics'")
    out["cycles"] = _integer(out["cycles"], 1, ("cycles",), "'cycles'")
    for key in _SIGNAL_KEYS:
        out[key] = None if out.get(key) is None else _signal(out[key], (key,), f"'{key}'")
    if out["signal"] is not None and raw.get("reference") is None:
        raise SpecError("'signal' is given without 'reference' (its set-point, a number or an expression)",
                        ("signal",))
    out["reference"] = None if out.get("reference") is None else \
        _number(out["reference"], ("reference",), "'reference'", nonzero=True)
    for key in ("reference_signal", "hold"):
        if out[key] is not None and out["signal"] is None:
            raise SpecError(f"'{key}' is given without 'signal' (the controlled signal it belongs to)", (key,))
    cur = out.get("currents") or {}
    if isinstance(cur, (str, list)):
        names = [cur] if isinstance(cur, str) else cur
        cur = {name: name for name in names} if all(isinstance(n, str) for n in names) else cur
    if not isinstance(cur, dict):
        raise SpecError(f"'currents' must map labels to signal names, got {cur!r}", ("currents",))
    out["currents"] = {str(k): _signal(v, ("currents", k), f"'currents' '{k}'") for k, v in cur.items()}
    pf = out.get("power_factor")
    if pf is not None:
        if not isinstance(pf, dict) or set(pf) != {"voltage", "current"}:
            raise SpecError(f"'power_factor' must be {{voltage: SIGNAL, current: SIGNAL}}, got {pf!r}",
                            ("power_factor",))
        pf = {k: _signal(pf[k], ("power_factor", k), f"'power_factor' '{k}'") for k in ("voltage", "current")}
    out["power_factor"] = pf
    out["segments"] = _segments(out.get("segments") or [])
    labels = out.get("labels") or {}
    if not isinstance(labels, dict):
        raise SpecError(f"'labels' must be a mapping, got {labels!r}", ("labels",))
    _unknown(labels, tuple(LABEL_DEFAULTS), "labels", ("labels",))
    for key, value in labels.items():
        if not isinstance(value, str):
            raise SpecError(f"'labels' '{key}' must be a string, got {value!r}", ("labels", key))
    out["labels"] = {**LABEL_DEFAULTS, **labels}
    return out


def signal_refs(spec: dict[str, Any]) -> list[tuple[str, str]]:
    """Every (key, signal name) a checked metrics spec names, e.g. ('currents.primary', 'xf.i_primary')."""
    refs: list[tuple[str, str]] = [(key, spec[key]) for key in _SIGNAL_KEYS if spec.get(key)]
    refs += [(f"currents.{k}", v) for k, v in spec.get("currents", {}).items()]
    if spec.get("power_factor"):
        refs += [(f"power_factor.{k}", spec["power_factor"][k]) for k in ("voltage", "current")]
    return refs


# -- the plots section --------------------------------------------------------------------------------

PLOT_VIEW_KEYS = ("description", "height", "panels")
PANEL_KEYS = ("signals", "ylabel", "scale", "legend", "tracking", "right")
AXIS_KEYS = ("signals", "ylabel", "scale")
LINE_KEYS = ("signal", "label", "color", "width")
#: Where a panel's legend goes: ``above`` the axes (the default) or ``beside`` them, outside the
#: data, or inside at a matplotlib location.
_LEGENDS = ("above", "beside", "best", "upper right", "upper left", "lower left", "lower right", "right", "center left",
            "center right", "lower center", "upper center", "center")


def _lines(raw: Any, path: tuple) -> list[dict[str, Any]]:
    if isinstance(raw, str):
        raw = [raw]
    if not isinstance(raw, list) or not raw:
        raise SpecError(f"'signals' must be a non-empty list of signal names or {{signal: NAME, label: TEXT, "
                        f"color: COLOUR, width: POINTS}} mappings, got {raw!r}", path)
    lines = []
    for k, item in enumerate(raw):
        at = (*path, k)
        entry = {"signal": item} if isinstance(item, str) else item
        if not isinstance(entry, dict) or "signal" not in entry:
            raise SpecError(f"a plotted signal must be a name or a mapping with 'signal', got {item!r}", at)
        _unknown(entry, LINE_KEYS, "plotted signal", at)
        name = _signal(entry["signal"], (*at, "signal") if isinstance(item, dict) else at, "a plotted signal")
        label = entry.get("label", "{signal}")
        if not isinstance(label, str):
            raise SpecError(f"'label' must be a string, got {label!r}", (*at, "label"))
        color = entry.get("color")
        if color is not None and not isinstance(color, str):
            raise SpecError(f"'color' must be a colour name or '#rrggbb', got {color!r}", (*at, "color"))
        width = _number(entry.get("width", 0.9), (*at, "width"), "'width'", positive=True)
        lines.append({"signal": name, "label": label.replace("{signal}", name), "color": color, "width": width})
    return lines


def _axis(raw: Any, path: tuple, known: Sequence[str]) -> dict[str, Any]:
    if not isinstance(raw, dict) or "signals" not in raw:
        raise SpecError(f"a plot axis must be a mapping with 'signals', got {raw!r}", path)
    _unknown(raw, known, "plot panel" if "right" in known else "plot axis", path)
    ylabel = raw.get("ylabel", "")
    if not isinstance(ylabel, str):
        raise SpecError(f"'ylabel' must be a string, got {ylabel!r}", (*path, "ylabel"))
    return {"signals": _lines(raw["signals"], (*path, "signals")), "ylabel": ylabel,
            "scale": _number(raw.get("scale", 1.0), (*path, "scale"), "'scale'", nonzero=True)}


def check_plots(raw: Any) -> dict[str, dict[str, Any]]:
    """Check a ``plots`` specification ({view name: view}) and fill in its defaults.

    A view is {description, height (inches; default 0.6 + 2.8 per panel), panels}; a panel is
    {signals, ylabel, scale (a factor on every sample; default 1), legend ('above' the axes, the
    default, or 'beside' them, outside the data; or a matplotlib location inside), tracking (draw
    the metrics section's reference, band and moving average; default false), right (an axis on
    the right: {signals, ylabel, scale})}. Each signal
    is a name or {signal, label ('{signal}' is replaced by the name), color, width}. Raises
    :class:`SpecError` for an unknown key or a bad value.
    """
    if not isinstance(raw, dict):
        raise SpecError(f"the plots specification must map view names to views, got {type(raw).__name__}")
    views = {}
    for name, view in raw.items():
        at = (name,)
        if not isinstance(view, dict) or "panels" not in view:
            raise SpecError(f"plot view '{name}' must be a mapping with 'panels', got {view!r}", at)
        _unknown(view, PLOT_VIEW_KEYS, "plot view", at)
        panels_raw = view["panels"]
        if not isinstance(panels_raw, list) or not panels_raw:
            raise SpecError(f"plot view '{name}': 'panels' must be a non-empty list", (*at, "panels"))
        panels = []
        for k, p in enumerate(panels_raw):
            pat = (*at, "panels", k)
            panel = _axis(p, pat, PANEL_KEYS)
            legend = p.get("legend", "above")
            if legend not in _LEGENDS:
                raise SpecError(f"'legend' must be one of {', '.join(_LEGENDS)}, got {legend!r}", (*pat, "legend"))
            tracking = p.get("tracking", False)
            if not isinstance(tracking, bool):
                raise SpecError(f"'tracking' must be true or false, got {tracking!r}", (*pat, "tracking"))
            panel.update(legend=legend, tracking=tracking,
                         right=None if p.get("right") is None else _axis(p["right"], (*pat, "right"), AXIS_KEYS))
            panels.append(panel)
        description = view.get("description", "")
        if not isinstance(description, str):
            raise SpecError(f"'description' must be a string, got {description!r}", (*at, "description"))
        height = _number(view.get("height", 0.6 + 2.8 * len(panels)), (*at, "height"), "'height'", positive=True)
        views[str(name)] = {"description": description, "height": height, "panels": panels}
    return views


def view_signals(view: dict[str, Any]) -> list[str]:
    """Every signal a checked plot view draws, in order, each once."""
    names = [line["signal"] for p in view["panels"] for axis in (p, p["right"]) if axis
             for line in axis["signals"]]
    return list(dict.fromkeys(names))


# -- reading the sections from a diagram --------------------------------------------------------------

def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def _locate(root: Any, path: Sequence[Any], at_key: bool, default: Location) -> Location:
    """The location of the deepest node of ``path`` found under ``root`` (its key when ``at_key``)."""
    node, loc = root, loc_of(root, default)
    for i, step in enumerate(path):
        try:
            child = node[step]
        except (KeyError, IndexError, TypeError):
            return loc
        last = i == len(path) - 1
        loc = key_loc(node, step, loc) if last and at_key else value_loc(node, step, loc)
        node = child
    return loc


def _evaluate(raw: Any, names: dict[str, Any], loc: Location, what: str) -> Any:
    """A number written as an expression of the diagram's parameters, evaluated; anything else as is
    (the checker then says what is wrong with it)."""
    if not isinstance(raw, str):
        return raw
    try:
        return evaluate(raw, names)
    except ExpressionError as exc:
        raise DiagramError(f"{what}: {exc}", loc) from None


def _evaluate_segments(raw: Any, names: dict[str, Any], loc: Location) -> Any:
    if not isinstance(raw, list):
        return raw
    out = []
    for k, seg in enumerate(raw):
        if isinstance(seg, dict):
            seg = {key: _evaluate(v, names, value_loc(seg, key, loc), f"metrics segment '{key}'")
                   if key in _SEGMENT_NUMBERS else v for key, v in seg.items()}
        out.append(seg)
    return out


def parse_metrics(sections: Sequence[Any], names: dict[str, Any], segments: list[dict[str, Any]] | None = None,
                  segments_loc: Location | None = None) -> dict[str, Any]:
    """The ``metrics`` sections of a diagram and its scenario (MarkedDicts, later ones replace
    earlier keys), with the scenario's ``segments`` (already parsed) on top, as the log stores it.

    Numeric keys may be expressions of ``names`` (the diagram's parameter values); they are
    evaluated here, signal names are kept as written. The result is checked with
    :func:`check_metrics`; a mistake raises :class:`DiagramError` at the offending key or value.
    """
    out: dict[str, Any] = {}
    origin: dict[str, Any] = {}
    for section in sections:
        loc = loc_of(section, Location(""))
        for key, value in section.items():
            vloc = value_loc(section, key, loc)
            if key in _NUMBER_KEYS:
                value = _evaluate(value, names, vloc, f"metrics '{key}'")
            elif key == "segments":
                value = _evaluate_segments(value, names, vloc)
            out[key] = _plain(value)
            origin[key] = section
    if segments is not None:
        out["segments"] = [dict(s) for s in segments]
        origin["segments"] = None
    if out:
        try:
            check_metrics(out)
        except SpecError as exc:
            top = exc.path[0] if exc.path else None
            src = origin.get(top)
            if src is None:
                where = segments_loc if top == "segments" and segments_loc is not None else \
                    loc_of(sections[-1], Location("")) if sections else Location("")
            else:
                where = _locate(src, exc.path, exc.at_key, loc_of(src, Location("")))
            raise DiagramError(f"metrics: {exc.message}", where) from None
    return out


def parse_plots(section: Any, names: dict[str, Any]) -> dict[str, Any]:
    """The diagram's ``plots`` section (a MarkedDict) as the log stores it: ``scale``, ``width`` and
    ``height`` may be expressions of ``names``; checked with :func:`check_plots` (a mistake raises
    :class:`DiagramError` at the offending key or value)."""
    default = loc_of(section, Location(""))

    def walk(node: Any, loc: Location) -> Any:
        if isinstance(node, dict):
            return {str(k): _evaluate(v, names, value_loc(node, k, loc), f"plots '{k}'")
                    if k in ("scale", "width", "height") else walk(v, value_loc(node, k, loc))
                    for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v, value_loc(node, i, loc)) for i, v in enumerate(node)]
        return node

    out = walk(section, default)
    try:
        check_plots(out)
    except SpecError as exc:
        raise DiagramError(f"plots: {exc.message}", _locate(section, exc.path, exc.at_key, default)) from None
    return out
