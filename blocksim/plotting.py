"""Waveform plots (PNG) from HDF5 logs (signals, the plot views a diagram declares, the comparison
figure), and diagram drawings (SVG/PNG/DOT) with rates coloured."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import textwrap
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import networkx as nx  # noqa: E402
from matplotlib.backend_bases import FigureCanvasBase  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402

from . import outputs  # noqa: E402
from .errors import PathError  # noqa: E402
from .h5log import SignalInfo, open_log, text_attr  # noqa: E402
from .metrics import MetricsError, has_metrics, load_plots, load_spec, moving_average, read_signals  # noqa: E402
from .metrics_spec import LABEL_DEFAULTS, SpecError, parse_signal, view_signals  # noqa: E402

#: The figure formats a waveform plot may be written in (matplotlib's), by extension.
FIGURE_FORMATS: tuple[str, ...] = tuple(sorted(FigureCanvasBase.get_supported_filetypes()))

#: The formats of a diagram drawing (``blocksim graph``).
GRAPH_FORMATS = ("dot", "png", "svg")


def check_figure(path: str, inputs: Iterable[str | tuple[str, str]] = (), formats: Sequence[str] = FIGURE_FORMATS,
                 create_folder: bool = False) -> outputs.Kind:
    """Check, before any work, that a figure may be written to ``path`` (:mod:`blocksim.outputs`):
    its extension names one of ``formats``, its folder exists (or, with ``create_folder``, can be
    created), and it replaces only a figure of the same format that is none of ``inputs``.
    Returns the figure's kind; PathError otherwise."""
    kind = outputs.figure_kind(path, formats)
    outputs.check_target(path, kind, inputs, create_folder=create_folder)
    return kind


def save_figure(fig, path: str, inputs: Iterable[str | tuple[str, str]] = (), create_folder: bool = False,
                **savefig) -> str:
    """``fig.savefig`` through :func:`blocksim.outputs.write_file` (a temporary file beside ``path``,
    then renamed over it), in the format the extension names; the figure is closed."""
    kind = check_figure(path, inputs, create_folder=create_folder)
    fmt = outputs.extension(path)
    try:
        return outputs.write_file(path, kind, lambda tmp: fig.savefig(tmp, format=fmt, **savefig), inputs,
                                  create_folder=create_folder)
    finally:
        plt.close(fig)


# -- what every waveform figure shares ------------------------------------------------------------------

#: The width (inches) and resolution of a waveform figure: 990 pixels across.
FIGURE_WIDTH_IN = 9.0
FIGURE_DPI = 110

#: Where a dense waveform is drawn as the min/max of each pixel column instead of a line (see
#: _Trace): columns of at least ENVELOPE_SAMPLES_PER_COLUMN samples, where the signal turns (a
#: local min or max) at least TURNS_PER_WINDOW times within TURN_WINDOW_PX columns on either side
#: (a line would go up and down every few pixels there and fill them solid), and whose samples
#: span THIN_PX pixels or more (a thinner fill would not show: the line is drawn instead).
ENVELOPE_SAMPLES_PER_COLUMN = 3
TURNS_PER_WINDOW = 2
TURN_WINDOW_PX = 8
THIN_PX = 2.0

#: How the runs of an overlay differ besides colour: the first is drawn solid and thicker, the
#: next ones dashed, dotted, dash-dotted and thinner on top of it, so that none hides another.
RUN_STYLES = ("-", "--", ":", "-.")
RUN_WIDTHS = (1.5, 1.0, 1.0, 1.0)
#: The opacity of each run's envelope fill; a later run's is lighter and hatched (RUN_HATCHES),
#: so that the first run's band shows through it.
RUN_FILL_ALPHA = (0.55, 0.15, 0.15, 0.15)
RUN_HATCHES = ("////", "\\\\\\\\", "xxxx")

#: Where drawn things sit: the band behind the traces, the reference above them.
Z_BAND, Z_TRACE, Z_REFERENCE = 0.5, 2.0, 5.0

#: The longest line of a title (9-point text across a 9-inch figure).
TITLE_CHARS = 150

_COLOURS = tuple(matplotlib.rcParams["axes.prop_cycle"].by_key().get("color", ["C0"]))


def _new_figure(rows: int, height_in: float, share_time: bool = True):
    """A figure of ``rows`` panels (sharing the time axis unless not ``share_time``), laid out by
    matplotlib's constrained layout (which makes room for legends outside the axes)."""
    fig, axes = plt.subplots(rows, 1, sharex=share_time, figsize=(FIGURE_WIDTH_IN, height_in), squeeze=False,
                             dpi=FIGURE_DPI, layout="constrained")
    return fig, list(axes[:, 0])


def _time_window(time: np.ndarray, start: float | None, end: float | None) -> np.ndarray:
    """Boolean mask of the samples with start <= t <= end (either bound optional)."""
    if time.size == 0:
        raise KeyError("the log holds no samples")
    sel = np.ones(time.shape, dtype=bool)
    if start is not None:
        sel &= time >= start
    if end is not None:
        sel &= time <= end
    if not sel.any():
        raise KeyError(f"no samples between {start if start is not None else time[0]:g} and "
                       f"{end if end is not None else time[-1]:g} s (the log covers {time[0]:g} to {time[-1]:g} s)")
    return sel


def _window_of(path: str, time: np.ndarray, start: float | None, end: float | None) -> np.ndarray:
    """:func:`_time_window` of the log ``path``; its refusal a PathError naming the log."""
    try:
        return _time_window(time, start, end)
    except KeyError as exc:
        raise PathError(outputs.quote(path), exc.args[0]) from None


@dataclass
class Envelope:
    """A signal per pixel column (:func:`envelope`): column ``j`` spans ``edges[j]`` to
    ``edges[j + 1]`` (the last one includes its right edge) and holds ``counts[j]`` samples whose
    smallest is ``lo[j]`` and largest ``hi[j]`` (NaN for an empty column)."""

    edges: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    counts: np.ndarray
    turns: np.ndarray     # how many samples of each column are a local min or max (the signal turns there)

    @property
    def centres(self) -> np.ndarray:
        return 0.5 * (self.edges[:-1] + self.edges[1:])


def envelope(t: np.ndarray, y: np.ndarray, t0: float, t1: float, columns: int) -> Envelope:
    """The min/max of the samples ``y`` (at increasing times ``t``) in each of ``columns`` equal
    columns of [t0, t1]. NaN samples are left out of a column's min/max."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    columns = max(int(columns), 1)
    edges = np.linspace(t0, t1, columns + 1)
    starts = np.searchsorted(t, edges[:-1], side="left")
    ends = np.append(starts[1:], np.searchsorted(t, edges[-1], side="right"))
    counts = ends - starts
    lo = np.full(columns, np.nan)
    hi = np.full(columns, np.nan)
    turns = np.zeros(columns, dtype=np.int64)
    full = counts > 0
    if full.any():
        first, last = int(starts[full][0]), int(ends[full][-1])
        index = starts[full] - first       # empty columns take no samples: the others stay contiguous
        with np.errstate(invalid="ignore"):
            lo[full] = np.fmin.reduceat(y[first:last], index)
            hi[full] = np.fmax.reduceat(y[first:last], index)
        step = np.diff(y)
        turn = np.zeros(y.size, dtype=np.int64)
        turn[1:-1] = step[:-1] * step[1:] < 0
        turns[full] = np.add.reduceat(turn[first:last], index)
    return Envelope(edges, lo, hi, counts, turns)


class _Trace:
    """One curve of a panel, drawn for the pixels of its axes (:meth:`fit`, again once the figure
    is laid out). A line through the samples would fill solid where the signal goes up and down
    every few pixels (a 50 Hz wave over 10 s): there, in the columns that hold many samples
    (:data:`ENVELOPE_SAMPLES_PER_COLUMN`), turn often (:data:`TURNS_PER_WINDOW` local extremes
    within :data:`TURN_WINDOW_PX` columns) and span :data:`THIN_PX` pixels or more, each pixel
    column is filled from the min to the max of its samples (:func:`envelope`); everywhere else
    (sparse samples, a step response, a ripple thinner than a line) the samples are drawn as a
    line. Artists' gids: ``envelope:LABEL`` (the fill) and ``trace:LABEL`` (the line)."""

    def __init__(self, ax, t: np.ndarray, y: np.ndarray, label: str, color: str, run: int = 0,
                 width: float | None = None, zorder: float = Z_TRACE):
        self.ax, self.t, self.y, self.label, self.color, self.run = ax, t, y, label, color, run
        self.style = RUN_STYLES[run % len(RUN_STYLES)]
        self.width = width if width is not None else RUN_WIDTHS[min(run, len(RUN_WIDTHS) - 1)]
        self.fill_alpha = RUN_FILL_ALPHA[min(run, len(RUN_FILL_ALPHA) - 1)]
        self.zorder = zorder + 0.01 * run      # a later, thinner run above the first, thicker one
        self.artists: list = []
        self.fitted_for: tuple | None = None
        self.envelope: Envelope | None = None
        self.banded = np.zeros(0, dtype=bool)
        self.fit()

    def fit(self) -> None:
        ax = self.ax
        columns = self.columns()
        key = (columns, tuple(ax.get_ylim()), round(ax.bbox.height))
        if key == self.fitted_for:
            return
        for artist in self.artists:
            artist.remove()
        self.fitted_for, self.artists = key, []
        t, y = self.t, self.y
        style = dict(color=self.color, ls=self.style, lw=self.width, zorder=self.zorder)
        if t.size < 2 or not t[-1] > t[0]:
            (line,) = ax.plot(t, y, marker=".", **style)
            line.set_gid(f"trace:{self.label}")
            self.artists, self.handle = [line], line
            return
        env = self.envelope = envelope(t, y, float(t[0]), float(t[-1]), columns)
        y0, y1 = ax.get_ylim()
        px_per_unit = ax.bbox.height / (y1 - y0) if y1 > y0 else 0.0
        window = np.ones(2 * TURN_WINDOW_PX + 1)
        # near the ends the window is cut short: the turns it holds count for a whole window
        seen = np.convolve(np.ones(columns), window, mode="same")
        turning = np.convolve(env.turns, window, mode="same") * window.size >= TURNS_PER_WINDOW * seen
        dense = env.counts >= ENVELOPE_SAMPLES_PER_COLUMN
        with np.errstate(invalid="ignore"):
            band = dense & turning & ((env.hi - env.lo) * px_per_unit >= THIN_PX)
        band = _close_gaps(band, 2 * TURN_WINDOW_PX) & dense
        self.banded = band
        handles = []
        if band.any():
            # the first run's band filled, a later one's hatched: where they overlap both show
            look = dict(color=self.color, alpha=self.fill_alpha) if not self.run else \
                dict(facecolor=to_rgba(self.color, self.fill_alpha), edgecolor=self.color,
                     hatch=RUN_HATCHES[(self.run - 1) % len(RUN_HATCHES)])
            fill = ax.fill_between(env.centres, np.where(band, env.lo, np.nan), np.where(band, env.hi, np.nan),
                                   where=band, step="mid", lw=0, zorder=self.zorder - 0.005, **look)
            fill.set_gid(f"envelope:{self.label}")
            self.artists.append(fill)
            handles.append(fill)
        if not band.all():                   # the other columns: the samples themselves
            column = np.clip(np.searchsorted(env.edges, t, side="right") - 1, 0, columns - 1)
            (line,) = ax.plot(t, np.where(band[column], np.nan, y), **style)
            line.set_gid(f"trace:{self.label}")
            self.artists.append(line)
            handles.append(line)
        self.handle = tuple(handles) if len(handles) > 1 else handles[0]


    def columns(self) -> int:
        """The pixel columns the trace's time span covers on its axes (as the x limits are now)."""
        x0, x1 = self.ax.get_xlim()
        span = float(self.t[-1] - self.t[0]) if self.t.size > 1 else 0.0
        share = span / (x1 - x0) if x1 > x0 and span > 0 else 1.0
        return max(int(round(self.ax.bbox.width * min(share, 1.0))), 1)


def _close_gaps(mask: np.ndarray, longest: int) -> np.ndarray:
    """``mask`` with every run of False of at most ``longest`` items that has True on both sides
    (or on one side and the end of the array there) set True: a band is not broken for a few
    columns where the wave happens to turn less often (a whole False mask stays False)."""
    out = mask.copy()
    if not mask.any():
        return out
    edges = np.diff(np.r_[1, mask.astype(np.int8), 1])
    for start, stop in zip(np.flatnonzero(edges == -1), np.flatnonzero(edges == 1)):
        if stop - start <= longest:
            out[start:stop] = True
    return out


def _fit_traces(fig, traces: Sequence[_Trace]) -> None:
    """Lay the figure out, then redraw every trace for its axes' final width in pixels."""
    fig.draw_without_rendering()
    for trace in traces:
        trace.fit()


def _legend(ax, handles: Sequence, labels: Sequence[str], where: str = "above"):
    """The legend of a panel, outside the data: above the axes (default) or beside them; a
    matplotlib location puts it inside."""
    if not handles:
        return None
    if where == "above":
        # as many columns as fit across the axes (a legend wider than its axes breaks the layout)
        entry_px = (max(len(label) for label in labels) * 0.6 * 7 + 40) * FIGURE_DPI / 72
        fit = max(1, int(FIGURE_WIDTH_IN * FIGURE_DPI * 0.8 // entry_px))
        return ax.legend(handles, labels, loc="lower left", bbox_to_anchor=(0.0, 1.01), borderaxespad=0.0,
                         ncols=min(len(labels), 4, fit), fontsize=7, frameon=False)
    if where == "beside":
        return ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                         fontsize=7, frameon=False)
    return ax.legend(handles, labels, loc=where, fontsize=7)


def _json_attr(attrs: dict[str, Any], key: str) -> Any:
    value = attrs.get(key)
    if isinstance(value, bytes):
        value = value.decode("utf-8", errors="replace")
    try:
        return json.loads(value) if isinstance(value, str) else None
    except ValueError:
        return None


def run_description(attrs: dict[str, Any]) -> str:
    """What a log's root attributes say about its run, for a title: the diagram's name, the
    scenario, the seed and the ``--set`` overrides ('dc_motor_pi · scenario default · seed 0 ·
    ctrl.kp=3')."""
    name = text_attr(attrs.get("diagram_name")) or "(unnamed diagram)"
    scenario = _json_attr(attrs, "scenario")
    scen = text_attr(scenario.get("name")) if isinstance(scenario, dict) else ""
    parts = [name, f"scenario {scen or 'default'}"]
    seed = attrs.get("seed")
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
        parts.append(f"seed {int(seed)}")
    overrides = _json_attr(attrs, "overrides")
    if isinstance(overrides, dict) and overrides:
        parts.append(text_attr(", ".join(f"{k}={v}" for k, v in overrides.items())))
    return " · ".join(parts)


def _title(fig, runs: Sequence[tuple[str, str, dict[str, Any]]], title: str | None) -> None:
    """The figure's title: ``title``, else each run's :func:`run_description` (with its log)."""
    if title is None:
        if len(runs) == 1:
            title = f"{run_description(runs[0][2])}  ({runs[0][1]})"
        else:
            title = "\n".join(f"{label}: {run_description(attrs)}" for label, _path, attrs in runs)
    fig.suptitle(_wrapped(title), fontsize=9)


def _wrapped(text: str, width: int = TITLE_CHARS) -> str:
    """``text`` with each line broken to lines of at most ``width`` characters (a title across the figure)."""
    return "\n".join(textwrap.fill(line, width, break_long_words=True, break_on_hyphens=False) or line
                     for line in text.splitlines() or [""])


def run_labels(paths: Sequence[str]) -> list[str]:
    """How an overlay names each log's traces: its file name without the extension, or the path
    as given when two logs share a file name."""
    stems = [os.path.splitext(os.path.basename(os.fspath(p)))[0] for p in paths]
    return stems if len(set(stems)) == len(stems) else [os.fspath(p) for p in paths]


def _axis_label(infos: Sequence[SignalInfo]) -> str:
    """An axis label for the same signal of several runs: the first one's label and every unit."""
    units = list(dict.fromkeys(i.unit for i in infos if i.unit))
    return f"{infos[0].label} [{', '.join(units)}]" if units else infos[0].label


# -- blocksim plot LOG... SIGNAL... ----------------------------------------------------------------------

def _read_signal(log, text: str) -> tuple[SignalInfo, list[tuple[str, np.ndarray]]]:
    """A signal named on the command line ('ref.y', 'sub/pi.y', 'ref/y', 'x.y[1]'): what the log
    says about it and its columns as (suffix, samples); a vector without ``[k]`` gives one per element."""
    try:
        name, col = parse_signal(text)
    except SpecError:
        name, col = text.replace(".", "/"), None     # not a signal name: the log reports it missing
    data = log.read(name, shown=text)
    info = log.info(name, shown=text)
    if data.ndim == 2 and data.shape[1] == 0:
        raise KeyError(f"signal '{text}' has no elements (width 0)")
    if data.ndim == 1:
        if col not in (None, 0):
            raise KeyError(f"signal '{text}': element {col} is out of range (width 1)")
        return info, [("", np.asarray(data, dtype=float))]
    if col is not None:
        if col >= data.shape[1]:
            raise KeyError(f"signal '{text}': element {col} is out of range (width {data.shape[1]})")
        return info, [(f"[{col}]", np.asarray(data[:, col], dtype=float))]
    return info, [(f"[{k}]", np.asarray(data[:, k], dtype=float)) for k in range(data.shape[1])]


def signals_figure(logs: Sequence[str], signals: Sequence[str], title: str | None = None,
                   start: float | None = None, end: float | None = None):
    """The figure of ``blocksim plot LOG... SIGNAL...`` (not saved): one panel per signal against
    time, with one trace per (log, signal element), named as the diagram wrote the signal
    (``sub/pi.y``; with several logs ``RUN: sub/pi.y``, RUN from :func:`run_labels`); each panel's
    y label is the signal's label and unit from the log; dense traces are drawn as min/max
    envelopes (:class:`_Trace`); the title is each run's :func:`run_description`. PathError for a
    log that cannot be read, lacks a signal, holds no samples or none in [start, end]."""
    labels = run_labels(logs)
    runs, panels = [], [[] for _ in signals]
    for path, label in zip(logs, labels):
        with open_log(path) as log:
            time, attrs = log.time(), log.attrs
            read = [_read_signal(log, s) for s in signals]
        if time.size == 0:
            raise PathError(outputs.quote(path), "the log holds no samples")
        runs.append((label, path, attrs))
        for k, (info, columns) in enumerate(read):
            for suffix, y in columns:
                n = min(time.size, y.size)
                sel = _window_of(path, time[:n], start, end)
                panels[k].append((label, info, suffix, time[:n][sel], y[:n][sel]))
    fig, axes = _new_figure(len(signals), 2.4 * len(signals) + 0.9 + 0.25 * len(logs))
    traces = []
    for ax, panel in zip(axes, panels):
        for j, (run_label, info, suffix, t, y) in enumerate(panel):
            name = f"{info.signal}{suffix}"
            traces.append(_Trace(ax, t, y, f"{run_label}: {name}" if len(logs) > 1 else name,
                                 _COLOURS[j % len(_COLOURS)], run=labels.index(run_label)))
        ax.set_ylabel(_axis_label([p[1] for p in panel]), fontsize=8)
        ax.grid(True, alpha=0.3)
    _set_time_axis(axes, [t for panel in panels for (_l, _i, _s, t, _y) in panel])
    _fit_traces(fig, traces)
    for ax in axes:
        mine = [tr for tr in traces if tr.ax is ax]
        _legend(ax, [tr.handle for tr in mine], [tr.label for tr in mine])
    _title(fig, runs, title)
    _fit_traces(fig, traces)             # the legends took room: the axes may have narrowed
    return fig


def _set_time_axis(axes, times: Sequence[np.ndarray]) -> None:
    """The shared time axis spans the data exactly (an envelope's columns are the axes' pixels)."""
    t0 = min(float(t[0]) for t in times if t.size)
    t1 = max(float(t[-1]) for t in times if t.size)
    if t1 > t0:
        axes[-1].set_xlim(t0, t1)
    axes[-1].set_xlabel("time [s]")


def plot_signals(h5_path: str | Sequence[str], signals: list[str], out_png: str, title: str | None = None,
                 start: float | None = None, end: float | None = None) -> str:
    """Write :func:`signals_figure` of one log (``h5_path``) or several (a list: an overlay) to
    ``out_png``; names as ``block.port``, ``sub/block.port`` or ``block/port``; ``start``/``end``
    limit the time window (seconds). The figure's format is its extension's (:data:`FIGURE_FORMATS`);
    it is checked before a log is read, and it never replaces a log being plotted."""
    logs = [os.fspath(h5_path)] if isinstance(h5_path, (str, os.PathLike)) else [os.fspath(p) for p in h5_path]
    inputs = [(p, "the log being plotted") for p in logs]
    check_figure(out_png, inputs)
    fig = signals_figure(logs, signals, title=title, start=start, end=end)
    return save_figure(fig, out_png, inputs, dpi=FIGURE_DPI)


# -- blocksim plot LOG... --preset VIEW ------------------------------------------------------------------

def _mark_disturbances(axes, spec: dict | None, t0: float, t1: float) -> None:
    for seg in (spec or {}).get("segments", []):
        d = seg["disturbance"]
        if t0 <= d <= t1 and d > t0:
            for ax in axes:
                ax.axvline(d, color="#888888", lw=0.8, ls=":")


def _draw_lines(ax, axis: dict, run: tuple, sig: dict[str, np.ndarray], traces: list, on_top: str | None,
                several: bool) -> None:
    """The lines of one axis of a panel for one run (``run``: index, label, t, sel); the line of
    signal ``on_top`` (the metrics' logged reference) is drawn above the traces."""
    index, label, t, sel = run
    for k, line in enumerate(axis["signals"]):
        colour = line["color"] or _COLOURS[k % len(_COLOURS)]
        reference = line["signal"] == on_top
        traces.append(_Trace(ax, t, sig[line["signal"]][sel] * axis["scale"],
                             f"{label}: {line['label']}" if several else line["label"], colour, run=index,
                             width=None if several else line["width"],
                             zorder=Z_REFERENCE if reference else Z_TRACE))


def _draw_tracking(ax, spec: dict, runs: Sequence[tuple], sigs: Sequence[dict[str, np.ndarray]]) -> list:
    """The metrics section's reference and ±band (above the traces, the band's fill behind them)
    and, for one run, the controlled signal's moving average; the legend entries (handle, label)."""
    ref, band, lab = spec["reference"], spec["band"], spec["labels"]
    extra = []
    if len(runs) == 1:           # with several runs, one average per run would hide the runs themselves
        (_i, _label, t, sel), sig = runs[0], sigs[0]
        y = sig.get(spec["signal"])
        if y is not None and t.size > 1 and spec["average_s"] > 0:
            try:
                ta, ya = moving_average(t, y[sel], spec["average_s"])
                (avg,) = ax.plot(ta, ya, lw=1.0, color="#111111", zorder=Z_REFERENCE - 0.5)
                extra.append((avg, f"{spec['average_s'] * 1e3:g} ms average"))
            except MetricsError:
                pass                 # a window shorter than the average, or a non-uniform log: no average
    unit = f" {lab['unit']}" if lab["unit"] else ""
    line = ax.axhline(ref, color="#333333", ls="--", lw=1.0, zorder=Z_REFERENCE)
    for s in (1 - band, 1 + band):
        ax.axhline(ref * s, color="#777777", ls=":", lw=0.9, zorder=Z_REFERENCE)
    span = ax.axhspan(ref * (1 - band), ref * (1 + band), color="#cccccc", alpha=0.35, zorder=Z_BAND, lw=0)
    return extra + [(line, f"{lab['reference']} = {ref:g}{unit}"), (span, f"±{band * 100:g} % band")]


def _ylabel(ax, text: str, color: str | None) -> None:
    if color is None:
        ax.set_ylabel(text)
    else:
        ax.set_ylabel(text, color=color)


def _infos(path: str, names: Sequence[str]) -> dict[str, SignalInfo]:
    """What the log says about each signal of ``names`` (as the plots and metrics sections write them)."""
    out = {}
    with open_log(path) as log:
        for ref in names:
            try:
                out[ref] = log.info(parse_signal(ref)[0], shown=ref)
            except (PathError, SpecError):
                pass                 # read_signals has read it already: a name it took is in the log
    return out


def _axis_ylabel(axis: dict, infos: dict[str, SignalInfo]) -> str:
    """An axis' ``ylabel``, else the label and unit its first signal has in the log."""
    if axis["ylabel"]:
        return axis["ylabel"]
    info = infos.get(axis["signals"][0]["signal"])
    return info.axis_label() if info is not None else ""


def preset_figure(logs: Sequence[str], preset: str, start: float | None = None, end: float | None = None,
                  title: str | None = None):
    """The figure of the plot view ``preset`` (not saved) that the first log's diagram declares in
    its ``plots:`` section (docs/metrics.md, "Plot views"), every log drawn over it (each must
    declare the view and log its signals): one panel per entry, each with its signals (scaled), an
    optional right-hand axis, and, for a ``tracking`` panel, the first log's metrics reference
    and band above the traces (and, for one log, its moving average); dotted lines mark the
    segments' disturbances. Legends sit above the panels unless a panel's ``legend`` says
    otherwise. Raises :class:`blocksim.metrics.MetricsError` for an unknown view, a bad section or a
    signal a log lacks, PathError for a file that is not a log or a window without samples."""
    labels = run_labels(logs)
    several = len(logs) > 1
    views = load_plots(logs[0])
    if preset not in views:
        have = ", ".join(views) or "none: its diagram has no plots: section"
        raise MetricsError(f"the log declares no plot view '{preset}' (views: {have})")
    view = views[preset]
    tracking = any(p["tracking"] for p in view["panels"])
    spec = load_spec(logs[0]) if has_metrics(logs[0]) else None
    if spec is None and tracking:
        raise MetricsError(f"plot view '{preset}' has a tracking panel, but the log has no metrics section")
    names = view_signals(view)
    if spec is not None and spec["signal"] and tracking:
        names.append(spec["signal"])
    runs, sigs, info = [], [], {}
    for index, (path, label) in enumerate(zip(logs, labels)):
        if index and preset not in load_plots(path):
            raise MetricsError(f"{outputs.quote(path)} declares no plot view '{preset}': an overlay draws the view "
                               f"of {outputs.quote(logs[0])} over logs that declare it too")
        time, sig = read_signals(path, [(f"plots.{preset}", n) for n in names])
        if time.size == 0:
            raise PathError(outputs.quote(path), "the log holds no samples")
        sel = _window_of(path, time, start, end)
        with open_log(path) as log:
            attrs = log.attrs
        runs.append((index, label, time[sel], sel, path, attrs))
        sigs.append(sig)
        if not info:
            info = _infos(path, names)
    on_top = spec["reference_signal"] if spec is not None and tracking else None
    fig, axes = _new_figure(len(view["panels"]), view["height"] + 0.25 * len(logs))
    traces: list[_Trace] = []
    legends = []
    for ax, panel in zip(axes, view["panels"]):
        mine = len(traces)
        for run, sig in zip(runs, sigs):
            _draw_lines(ax, panel, run[:4], sig, traces, on_top if panel["tracking"] else None, several)
        extra = _draw_tracking(ax, spec, [r[:4] for r in runs], sigs) if panel["tracking"] else []
        right_traces = []
        if panel["right"]:
            right = ax.twinx()
            first = len(traces)
            for run, sig in zip(runs, sigs):
                _draw_lines(right, panel["right"], run[:4], sig, traces, None, several)
            right_traces = traces[first:]
            _ylabel(right, _axis_ylabel(panel["right"], info), panel["right"]["signals"][0]["color"])
        # with two axes the colour of each axis' first line tells which axis a line belongs to
        _ylabel(ax, _axis_ylabel(panel, info), panel["signals"][0]["color"] if panel["right"] else None)
        ax.grid(True, alpha=0.3)
        legends.append((ax, traces[mine:len(traces) - len(right_traces)] + right_traces, extra, panel["legend"]))
    t_all = [r[2] for r in runs]
    _set_time_axis(axes, t_all)
    t0 = min(float(t[0]) for t in t_all)
    t1 = max(float(t[-1]) for t in t_all)
    _mark_disturbances(axes, spec, t0, t1)
    _fit_traces(fig, traces)
    for ax, mine, extra, where in legends:
        _legend(ax, [tr.handle for tr in mine] + [h for h, _ in extra],
                [tr.label for tr in mine] + [text for _, text in extra], where)
    _title(fig, [(r[1], r[4], r[5]) for r in runs], title)
    _fit_traces(fig, traces)
    return fig


def plot_preset(h5_path: str | Sequence[str], preset: str, out_png: str, start: float | None = None,
                end: float | None = None, title: str | None = None) -> str:
    """Write :func:`preset_figure` of one log (``h5_path``) or several (a list: an overlay) to
    ``out_png`` (checked first: PathError for an output that may not be written)."""
    logs = [os.fspath(h5_path)] if isinstance(h5_path, (str, os.PathLike)) else [os.fspath(p) for p in h5_path]
    inputs = [(p, "the log being plotted") for p in logs]
    check_figure(out_png, inputs)
    fig = preset_figure(logs, preset, start=start, end=end, title=title)
    return save_figure(fig, out_png, inputs, dpi=FIGURE_DPI)


# -- blocksim compare ------------------------------------------------------------------------------------

def _run_legend(row: dict[str, Any]) -> str:
    """A compared run in a legend: its name and, for a variant, its own ``--set`` values."""
    own = row.get("variant_overrides") or {}
    return f"{row['diagram']} ({', '.join(f'{k}={v}' for k, v in own.items())})" if own else str(row["diagram"])


def compare_figure(rows: Sequence[dict[str, Any]], title: str = ""):
    """``blocksim compare``'s figure (not saved): every run's controlled signal with the first
    run's reference (its logged ``reference_signal`` when the metrics section names one, else the
    constant) and settling band drawn above them (top), and their first current over its last three
    fundamental cycles (bottom, when the metrics section names currents). The first run is drawn
    solid and thicker, the later ones dashed and thinner (dense ones as min/max envelopes), so that
    none hides another; ``rows`` as :func:`blocksim.compare.run_compare` returns them."""
    first = load_spec(rows[0]["h5"])
    current = next(iter(first["currents"]), "")
    fig, axes = _new_figure(2 if current else 1, (6.8 if current else 3.9) + 0.2 * len(rows), share_time=False)
    a1, a2 = axes[0], axes[-1] if current else None
    traces: list[_Trace] = []
    current_info = None
    for index, r in enumerate(rows):
        spec = load_spec(r["h5"])
        refs = [("signal", spec["signal"])]
        cur = next(iter(spec["currents"].values()), None)
        if cur:
            refs.append(("current", cur))
        if index == 0 and spec["reference_signal"]:
            refs.append(("reference_signal", spec["reference_signal"]))
        t, d = read_signals(r["h5"], refs)
        colour = _COLOURS[index % len(_COLOURS)]
        traces.append(_Trace(a1, t, d[spec["signal"]], _run_legend(r), colour, run=index))
        if index == 0 and spec["reference_signal"]:
            reference = (t, d[spec["reference_signal"]])
        if cur and a2 is not None:
            w = t >= t[-1] - 3 / spec["fundamental_hz"]
            traces.append(_Trace(a2, t[w], d[cur][w], _run_legend(r), colour, run=index))
            if current_info is None:
                current_info = _infos(r["h5"], [cur]).get(cur)
    ref, band, lab = first["reference"], first["band"], first["labels"]
    unit = f" {lab['unit']}" if lab["unit"] else ""
    if first["reference_signal"]:
        t, r_t = reference
        (ref_line,) = a1.plot(t, r_t, color="k", lw=1.0, ls="--", zorder=Z_REFERENCE)
        span = a1.fill_between(t, r_t * (1 - band), r_t * (1 + band), color="0.85", alpha=0.6, lw=0, zorder=Z_BAND)
        ref_label = f"{lab['reference']} ({first['reference_signal']})"
    else:
        ref_line = a1.axhline(ref, color="k", lw=1.0, ls="--", zorder=Z_REFERENCE)
        span = a1.axhspan(ref * (1 - band), ref * (1 + band), color="0.85", alpha=0.6, lw=0, zorder=Z_BAND)
        ref_label = f"{lab['reference']} = {ref:g}{unit}"
    # the section's name for the signal, else (labels without 'signal') the log's label of it
    shown = lab["signal"] if lab["signal"] != LABEL_DEFAULTS["signal"] else \
        getattr(_infos(rows[0]["h5"], [first["signal"]]).get(first["signal"]), "label", lab["signal"])
    a1.set_ylabel(f"{shown} [{lab['unit']}]" if lab["unit"] else shown)
    a1.grid(True, alpha=0.3)
    if a2 is not None:
        a2.set_ylabel(f"{current} current" + (f" [{current_info.unit}]" if current_info and current_info.unit else ""))
        a2.grid(True, alpha=0.3)
    for ax in axes:
        _set_time_axis([ax], [tr.t for tr in traces if tr.ax is ax])
    if a2 is not None:
        a2.set_xlabel("time [s] (the last three fundamental cycles)")
    _fit_traces(fig, traces)
    top = [tr for tr in traces if tr.ax is a1]
    _legend(a1, [tr.handle for tr in top] + [ref_line, span],
            [tr.label for tr in top] + [ref_label, f"±{band * 100:g} % band"])
    if a2 is not None:
        _legend(a2, [tr.handle for tr in traces if tr.ax is a2], [tr.label for tr in traces if tr.ax is a2])
    if title:
        fig.suptitle(_wrapped(title), fontsize=9)
    _fit_traces(fig, traces)
    return fig


def plot_compare(rows: Sequence[dict[str, Any]], path: str, title: str = "",
                 inputs: Iterable[str | tuple[str, str]] = ()) -> None:
    """Write :func:`compare_figure` to ``path``; it replaces neither a log of ``rows`` nor one of
    ``inputs`` (the diagrams)."""
    inputs = [*inputs, *((r["h5"], "a log of this comparison") for r in rows)]
    check_figure(path, inputs, create_folder=True)
    fig = compare_figure(rows, title)
    save_figure(fig, path, inputs, create_folder=True, dpi=FIGURE_DPI)


RATE_COLOURS = {"continuous": "#4c9be8", "constant": "#bbbbbb"}
DISCRETE_PALETTE = ["#e8744c", "#5cb85c", "#b05cc8", "#e8c84c", "#4cc8c0", "#c84c7a"]


def _colours(layout) -> dict[str, str]:
    periods = sorted({n.rate.period_ticks for n in layout.nodes if n.rate.kind == "discrete"})
    out = {}
    for n in layout.nodes:
        if n.rate.kind == "discrete":
            out[n.path] = DISCRETE_PALETTE[periods.index(n.rate.period_ticks) % len(DISCRETE_PALETTE)]
        else:
            out[n.path] = RATE_COLOURS[n.rate.kind]
    return out


def to_dot(layout) -> str:
    """Graphviz DOT text of the flattened diagram; node colour = rate, label = type and rate."""
    colours = _colours(layout)
    lines = [f'digraph "{layout.model.name}" {{', "  rankdir=LR;", '  node [shape=box, style=filled, fontsize=10];']
    for n in layout.nodes:
        label = f"{n.path}\\n{n.cls.type_name}\\n{n.rate.describe(layout.dt)}"
        lines.append(f'  "{n.path}" [label="{label}", fillcolor="{colours[n.path]}"];')
    for n in layout.nodes:
        for dport, (src, sport) in n.drivers.items():
            style = "" if n.in_ports[dport].feedthrough else ", style=dashed"
            lines.append(f'  "{src}" -> "{n.path}" [label="{sport}→{dport}", fontsize=8{style}];')
    lines.append("}")
    return "\n".join(lines) + "\n"


def check_graph(out_path: str, inputs: Iterable[str | tuple[str, str]] = ()) -> outputs.Kind:
    """Check, before any work, that a diagram drawing may be written to ``out_path`` (.dot, .png or
    .svg; the rules of :func:`check_figure`)."""
    return check_figure(out_path, inputs, formats=GRAPH_FORMATS)


def draw_graph(layout, out_path: str, inputs: Iterable[str | tuple[str, str]] = ()) -> str:
    """Write the diagram as .dot, or draw it to .svg/.png (with Graphviz when installed, else
    matplotlib), through :mod:`blocksim.outputs`: it never replaces one of ``inputs`` (the
    diagram's files) nor a file of another kind."""
    inputs = list(inputs)
    kind = check_graph(out_path, inputs)
    fmt = outputs.extension(out_path)
    if fmt == "dot":
        return outputs.write_file(out_path, kind, to_dot(layout), inputs, create_folder=False)
    dot = shutil.which("dot")
    if dot:   # Graphviz lays diagrams out best; matplotlib below is the fallback without it
        def run_dot(tmp: str) -> None:
            subprocess.run([dot, f"-T{fmt}", "-o", tmp], input=to_dot(layout).encode(), check=True,
                           capture_output=True)
        try:
            return outputs.write_file(out_path, kind, run_dot, inputs, create_folder=False)
        except subprocess.CalledProcessError:
            pass                       # a Graphviz that fails: draw with matplotlib below
    g = nx.DiGraph()
    for n in layout.nodes:
        g.add_node(n.path)
        for _, (src, _) in n.drivers.items():
            g.add_edge(src, n.path)
    # Layer by longest path over the feedthrough order so signals flow left to right.
    layer: dict[str, int] = {}
    for n in layout.nodes:
        layer[n.path] = max([layer.get(src, -1) + 1 for _, (src, _) in n.drivers.items()
                             if src in layer] or [0])
    for path, l in layer.items():
        g.nodes[path]["layer"] = l
    pos = nx.multipartite_layout(g, subset_key="layer")
    colours = _colours(layout)
    n_layers = max(layer.values(), default=0) + 1
    fig, ax = plt.subplots(figsize=(max(6, 2.2 * n_layers), max(4, 0.9 * len(layout.nodes) / max(n_layers, 1) + 3)))
    nx.draw_networkx_edges(g, pos, ax=ax, arrows=True, arrowsize=12, node_size=2200, edge_color="#555555")
    nx.draw_networkx_nodes(g, pos, ax=ax, node_color=[colours[p] for p in g.nodes], node_shape="s",
                           node_size=2200, edgecolors="#333333")
    labels = {n.path: f"{n.path}\n{n.cls.type_name.split('.')[-1]}" for n in layout.nodes}
    nx.draw_networkx_labels(g, pos, labels, ax=ax, font_size=7)
    seen = {}
    for n in layout.nodes:
        seen.setdefault(n.rate.describe(layout.dt), colours[n.path])
    for text, colour in seen.items():
        ax.scatter([], [], c=colour, marker="s", s=80, label=text)
    ax.legend(loc="upper left", fontsize=7, frameon=False)
    ax.set_title(layout.model.name)
    ax.axis("off")
    fig.tight_layout()
    return save_figure(fig, out_path, inputs)
