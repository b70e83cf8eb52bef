"""Waveform plots (PNG) from HDF5 logs, and diagram drawings (SVG/PNG/DOT) with rates coloured."""
from __future__ import annotations

import shutil
import subprocess

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import networkx as nx  # noqa: E402

from .h5log import read_log  # noqa: E402


def plot_signals(h5_path: str, signals: list[str], out_png: str, title: str | None = None) -> str:
    """One subplot per signal against time; names as ``block.port`` or ``block/port``."""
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
        ax.plot(time[: len(y)], y, lw=1.0)
        ax.set_ylabel(key, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title or f"{attrs.get('diagram_name', '')}  ({h5_path})", fontsize=9)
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
