"""Waveform plots (PNG) from HDF5 logs (signals, the plot views a diagram declares, the comparison
figure), and diagram drawings (SVG/PNG/DOT) with rates coloured."""
from __future__ import annotations

import shutil
import subprocess
from typing import Any, Sequence

import h5py
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import networkx as nx  # noqa: E402

from .h5log import read_log  # noqa: E402
from .metrics import MetricsError, has_metrics, load_plots, load_spec, moving_average, read_signals  # noqa: E402
from .metrics_spec import view_signals  # noqa: E402


def _time_window(time: np.ndarray, start: float | None, end: float | None) -> np.ndarray:
    """Boolean mask of the samples with start <= t <= end (either bound optional)."""
    sel = np.ones(time.shape, dtype=bool)
    if start is not None:
        sel &= time >= start
    if end is not None:
        sel &= time <= end
    if not sel.any():
        raise KeyError(f"no samples between {start if start is not None else time[0]:g} and "
                       f"{end if end is not None else time[-1]:g} s (the log covers {time[0]:g} to {time[-1]:g} s)")
    return sel


def plot_signals(h5_path: str, signals: list[str], out_png: str, title: str | None = None,
                 start: float | None = None, end: float | None = None) -> str:
    """One subplot per signal against time; names as ``block.port`` or ``block/port``; ``start``/``end``
    limit the time window (seconds)."""
    time, data, attrs = read_log(h5_path)
    keys = []
    for s in signals:
        key = s.replace(".", "/")
        if key not in data:
            raise KeyError(f"signal '{s}' is not in {h5_path} (it has: {', '.join(sorted(data))})")
        keys.append(key)
    fig, axes = plt.subplots(len(keys), 1, sharex=True, figsize=(9, 2.4 * len(keys) + 0.6), squeeze=False)
    for ax, key in zip(axes[:, 0], keys):
        y = data[key]
        t = time[: len(y)]
        sel = _time_window(t, start, end)
        ax.plot(t[sel], y[sel], lw=1.0)
        ax.set_ylabel(key, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title or f"{attrs.get('diagram_name', '')}  ({h5_path})", fontsize=9)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def _mark_disturbances(axes, spec: dict | None, t0: float, t1: float) -> None:
    for seg in (spec or {}).get("segments", []):
        d = seg["disturbance"]
        if t0 <= d <= t1 and d > t0:
            for ax in axes:
                ax.axvline(d, color="#888888", lw=0.8, ls=":")


def _draw_lines(ax, axis: dict, t: np.ndarray, sel: np.ndarray, sig: dict[str, np.ndarray]) -> None:
    for line in axis["signals"]:
        ax.plot(t, sig[line["signal"]][sel] * axis["scale"], lw=line["width"], color=line["color"],
                label=line["label"])


def _draw_tracking(ax, spec: dict, t: np.ndarray, sel: np.ndarray, sig: dict[str, np.ndarray]) -> None:
    """The metrics section's controlled signal's moving average (when it is logged over the window),
    its reference and ±band."""
    ref, band, lab = spec["reference"], spec["band"], spec["labels"]
    y = sig.get(spec["signal"])
    if y is not None and t.size > 1 and spec["average_s"] > 0:
        try:
            ta, ya = moving_average(t, y[sel], spec["average_s"])
            ax.plot(ta, ya, lw=1.0, color="#111111", label=f"{spec['average_s'] * 1e3:g} ms average")
        except MetricsError:
            pass                     # a window shorter than the average, or a non-uniform log: no average
    unit = f" {lab['unit']}" if lab["unit"] else ""
    ax.axhline(ref, color="#555555", ls="--", lw=0.9, label=f"{lab['reference']} = {ref:g}{unit}")
    for s in (1 - band, 1 + band):
        ax.axhline(ref * s, color="#999999", ls=":", lw=0.9)
    ax.axhspan(ref * (1 - band), ref * (1 + band), color="#cccccc", alpha=0.25, label=f"±{band * 100:g} % band")


def _ylabel(ax, text: str, color: str | None) -> None:
    if color is None:
        ax.set_ylabel(text)
    else:
        ax.set_ylabel(text, color=color)


def plot_preset(h5_path: str, preset: str, out_png: str, start: float | None = None, end: float | None = None,
                title: str | None = None) -> str:
    """The plot view ``preset`` that the log's diagram declares in its ``plots:`` section
    (docs/metrics.md, "Plot views"): one panel per entry, each with its signals (scaled), an
    optional right-hand axis, and, for a ``tracking`` panel, the metrics section's reference, band
    and moving average; dotted lines mark the metrics segments' disturbances. ``start``/``end``
    limit the time window (s). Raises :class:`blocksim.metrics.MetricsError` for an unknown view, a
    bad section or a signal the log lacks.
    """
    views = load_plots(h5_path)
    if preset not in views:
        have = ", ".join(views) or "none: its diagram has no plots: section"
        raise MetricsError(f"the log declares no plot view '{preset}' (views: {have})")
    view = views[preset]
    spec = load_spec(h5_path) if has_metrics(h5_path) else None
    if spec is None and any(p["tracking"] for p in view["panels"]):
        raise MetricsError(f"plot view '{preset}' has a tracking panel, but the log has no metrics section")
    names = view_signals(view)
    if spec is not None and spec["signal"] and any(p["tracking"] for p in view["panels"]):
        names.append(spec["signal"])
    time, sig = read_signals(h5_path, [(f"plots.{preset}", n) for n in names])
    try:
        sel = _time_window(time, start, end)
    except KeyError as exc:
        raise MetricsError(exc.args[0]) from None
    t = time[sel]
    with h5py.File(h5_path, "r") as fh:
        name = fh.attrs.get("diagram_name", "")
    fig, axes = plt.subplots(len(view["panels"]), 1, sharex=True, figsize=(9, view["height"]), squeeze=False)
    for ax, panel in zip(axes[:, 0], view["panels"]):
        _draw_lines(ax, panel, t, sel, sig)
        if panel["tracking"]:
            _draw_tracking(ax, spec, t, sel, sig)
        handles, labels = ax.get_legend_handles_labels()
        if panel["right"]:
            right = ax.twinx()
            _draw_lines(right, panel["right"], t, sel, sig)
            _ylabel(right, panel["right"]["ylabel"], panel["right"]["signals"][0]["color"])
            h2, l2 = right.get_legend_handles_labels()
            handles, labels = handles + h2, labels + l2
        # with two axes the colour of each axis' first line tells which axis a line belongs to
        _ylabel(ax, panel["ylabel"], panel["signals"][0]["color"] if panel["right"] else None)
        ax.legend(handles, labels, loc=panel["legend"], fontsize=7)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    _mark_disturbances(list(axes[:, 0]), spec, float(t[0]), float(t[-1]))
    fig.suptitle(title or f"{name}  ({h5_path})", fontsize=9)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def plot_compare(rows: Sequence[dict[str, Any]], path: str, title: str = "") -> None:
    """``blocksim compare``'s figure: every log's controlled signal with the first log's reference and
    settling band (top), and their first current over its last three fundamental cycles (bottom,
    when the metrics section names currents);
    ``rows`` as :func:`blocksim.compare.run_compare` returns them."""
    first = load_spec(rows[0]["h5"])
    current = next(iter(first["currents"]), "")
    fig, axes = plt.subplots(2 if current else 1, 1, figsize=(9, 6.5 if current else 3.6), squeeze=False)
    a1, a2 = axes[0, 0], axes[-1, 0] if current else None
    for r in rows:
        spec = load_spec(r["h5"])
        refs = [("signal", spec["signal"])]
        cur = next(iter(spec["currents"].values()), None)
        if cur:
            refs.append(("current", cur))
        t, d = read_signals(r["h5"], refs)
        a1.plot(t, d[spec["signal"]], lw=0.8, label=r["diagram"])
        if cur and a2 is not None:
            w = t >= t[-1] - 3 / spec["fundamental_hz"]
            a2.plot(t[w], d[cur][w], lw=0.8, label=r["diagram"])
    ref, band, lab = first["reference"], first["band"], first["labels"]
    unit = f" ({lab['unit']})" if lab["unit"] else ""
    a1.axhline(ref, color="k", lw=0.6, ls="--")
    a1.axhspan(ref * (1 - band), ref * (1 + band), color="0.9", zorder=0)
    a1.set_ylabel(f"{lab['signal']}{unit}")
    a1.set_xlabel("t (s)")
    a1.legend(loc="lower right", fontsize=8)
    a1.grid(True, alpha=0.3)
    if title:
        a1.set_title(title)
    if a2 is not None:
        a2.set_ylabel(f"{current} current (A)")
        a2.set_xlabel("t (s)")
        a2.grid(True, alpha=0.3)
        a2.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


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


def draw_graph(layout, out_path: str) -> str:
    """Write the diagram as .dot, or draw it with matplotlib to .svg/.png."""
    if out_path.endswith(".dot"):
        with open(out_path, "w", encoding="utf-8") as fh:
            fh.write(to_dot(layout))
        return out_path
    dot = shutil.which("dot")
    if dot:   # Graphviz lays diagrams out best; matplotlib below is the fallback without it
        fmt = "svg" if out_path.endswith(".svg") else "png"
        subprocess.run([dot, f"-T{fmt}", "-o", out_path], input=to_dot(layout).encode(), check=True)
        return out_path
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
    fig.savefig(out_path)
    plt.close(fig)
    return out_path
