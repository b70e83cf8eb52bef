"""Waveform plots (PNG) from HDF5 logs, and diagram drawings (SVG/PNG/DOT) with rates coloured."""
from __future__ import annotations

import shutil
import subprocess

import h5py
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import networkx as nx  # noqa: E402

from .h5log import read_log  # noqa: E402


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


#: Plot presets of :func:`plot_preset`; their signals come from the log's ``metrics`` attribute.
PRESETS = {"grid": "grid voltage and primary current; u_dc with its reference and the settling band",
           "iq": "the q-axis currents listed in the metrics attribute's 'iq'"}


def _mark_disturbances(axes, spec: dict, t0: float, t1: float) -> None:
    for seg in spec.get("segments", []):
        d = seg["disturbance"]
        if t0 <= d <= t1 and d > t0:
            for ax in axes:
                ax.axvline(d, color="#888888", lw=0.8, ls=":")


def plot_preset(h5_path: str, preset: str, out_png: str, start: float | None = None, end: float | None = None,
                title: str | None = None) -> str:
    """A standard figure of a traction-rectifier run, its signals named by the ``metrics`` attribute.

    ``grid``: top, the grid voltage (kV, left axis; ``grid_voltage``, else ``power_factor.voltage``) and
    the primary current (A, right axis; ``currents.primary``, else ``power_factor.current``, else the first
    of ``currents``); bottom, u_dc (V) with its centred moving average, the reference ``udc_ref_v`` and the
    ±``band`` lines. ``iq``: the signals of ``iq`` in one panel. Dotted lines mark the segments'
    disturbances. Raises :class:`blocksim.metrics.MetricsError` for a missing attribute, key or signal.
    """
    from .metrics import MetricsError, load_spec, moving_average, read_signals
    if preset not in PRESETS:
        raise MetricsError(f"unknown plot preset '{preset}' (presets: {', '.join(PRESETS)})")
    spec = load_spec(h5_path)
    with h5py.File(h5_path, "r") as fh:
        name = fh.attrs.get("diagram_name", "")
    suptitle = title or f"{name}  ({h5_path})"
    if preset == "grid":
        pf = spec.get("power_factor") or {}
        volt = spec.get("grid_voltage") or pf.get("voltage")
        cur = spec["currents"].get("primary") or pf.get("current") or next(iter(spec["currents"].values()), None)
        missing = [k for k, v in (("grid_voltage (or power_factor.voltage)", volt),
                                  ("currents.primary (or power_factor.current)", cur),
                                  ("udc", spec.get("udc"))) if not v]
        if missing:
            raise MetricsError(f"plot preset 'grid' needs {', '.join(missing)} in the metrics attribute")
        time, sig = read_signals(h5_path, [("grid voltage", volt), ("primary current", cur), ("udc", spec["udc"])])
        try:
            sel = _time_window(time, start, end)
        except KeyError as exc:
            raise MetricsError(exc.args[0]) from None
        t = time[sel]
        fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(9, 6.2))
        top.plot(t, sig[volt][sel] / 1e3, lw=0.9, color="#1f77b4", label=f"grid voltage {volt}")
        top.set_ylabel("grid voltage [kV]", color="#1f77b4")
        right = top.twinx()
        right.plot(t, sig[cur][sel], lw=0.9, color="#d62728", label=f"primary current {cur}")
        right.set_ylabel("primary current [A]", color="#d62728")
        h1, l1 = top.get_legend_handles_labels()
        h2, l2 = right.get_legend_handles_labels()
        top.legend(h1 + h2, l1 + l2, loc="upper right", fontsize=7)
        top.grid(True, alpha=0.3)
        ref, band = spec["udc_ref_v"], spec["band"]
        u = sig[spec["udc"]]
        bottom.plot(t, u[sel], lw=0.8, color="#2ca02c", label=f"u_dc {spec['udc']}")
        if t.size > 1 and spec["average_s"] > 0:
            try:
                ta, ua = moving_average(t, u[sel], spec["average_s"])
                bottom.plot(ta, ua, lw=1.0, color="#111111", label=f"{spec['average_s'] * 1e3:g} ms average")
            except MetricsError:
                pass                     # a window shorter than the average, or a non-uniform log: no average
        bottom.axhline(ref, color="#555555", ls="--", lw=0.9, label=f"U* = {ref:g} V")
        for s in (1 - band, 1 + band):
            bottom.axhline(ref * s, color="#999999", ls=":", lw=0.9)
        bottom.axhspan(ref * (1 - band), ref * (1 + band), color="#cccccc", alpha=0.25,
                       label=f"±{band * 100:g} % band")
        bottom.set_ylabel("u_dc [V]")
        bottom.legend(loc="lower right", fontsize=7)
        bottom.grid(True, alpha=0.3)
        bottom.set_xlabel("time [s]")
        _mark_disturbances([top, bottom], spec, float(t[0]), float(t[-1]))
    else:
        if not spec["iq"]:
            raise MetricsError("plot preset 'iq' needs a non-empty 'iq' list in the metrics attribute")
        time, sig = read_signals(h5_path, [(f"iq[{k}]", s) for k, s in enumerate(spec["iq"])])
        try:
            sel = _time_window(time, start, end)
        except KeyError as exc:
            raise MetricsError(exc.args[0]) from None
        t = time[sel]
        fig, ax = plt.subplots(1, 1, figsize=(9, 3.6))
        for s in spec["iq"]:
            ax.plot(t, sig[s][sel], lw=0.9, label=s)
        ax.set_ylabel("q-axis current [A]")
        ax.set_xlabel("time [s]")
        ax.legend(loc="upper right", fontsize=7)
        ax.grid(True, alpha=0.3)
        _mark_disturbances([ax], spec, float(t[0]), float(t[-1]))
    fig.suptitle(suptitle, fontsize=9)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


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
