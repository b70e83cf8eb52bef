"""The block reference: ``blocksim blocks`` (text) and ``blocksim blocks --markdown`` (docs/blocks.md)."""
from __future__ import annotations

import inspect
import math
from typing import Any

from . import registry
from .block import CONSTANT, CONTINUOUS, INHERITED, Block, In, Out, ParamError, WidthError, coerce_values


def _sample_time(cls) -> str:
    st = cls.sample_time
    if st == INHERITED:
        return "inherited"
    if st == CONTINUOUS:
        return "continuous"
    if st == CONSTANT or (isinstance(st, float) and math.isinf(st)):
        return "constant"
    return f"{st:g} s"


def _default(v) -> str:
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return str(v)


def _ports(cls):
    ins = ", ".join(f"{n}{'' if p.feedthrough else ' (no feedthrough)'}" for n, p in cls.inputs.items())
    outs = ", ".join(cls.outputs)
    return ins or "(from parameters)" if cls.inputs or not cls.outputs else "-", outs or "-"


def _variants(cls: type[Block]) -> list[tuple[str | None, Block]]:
    """Instances of ``cls`` with its default parameters (label None) and with each other value of
    one structural choice or bool parameter (or 1 for a structural int that defaults to 0), the
    others at their defaults: together they show every port a diagram can give the block.
    Values that cannot be built with defaults (a required parameter) are left out."""
    trials: list[tuple[str | None, dict[str, Any]]] = [(None, {})]
    for pname, spec in cls.params.items():
        if not spec.structural:
            continue
        if spec.kind == "choice":
            others = [c for c in spec.choices if c != spec.default]
        elif spec.kind == "bool":
            others = [not spec.default]
        elif spec.kind == "int" and spec.default == 0:
            others = [1]
        else:
            others = []
        trials += [(f"{pname}: {str(v).lower() if isinstance(v, bool) else v}", {pname: v}) for v in others]
    out = []
    for label, given in trials:
        try:
            out.append((label, cls("reference", coerce_values(cls, given))))
        except (ParamError, WidthError):
            continue
    return out


def _width(w, port: str) -> str:
    if w is None or w == port:        # a port whose width refers to itself (the first of a Sum's)
        return "any"
    if isinstance(w, str):
        return f"as `{w}`"
    return str(w)


def _out_widths(block: Block) -> dict[str, int | None]:
    """The output widths ``block.configure`` decides from the fixed input widths alone (None
    where they depend on inputs of any width, or when configure needs those widths)."""
    ins = {name: port.width if isinstance(port.width, int) else None for name, port in block.input_ports().items()}
    try:
        return block.configure(ins)
    except (ParamError, WidthError, TypeError):
        return {}


def port_rows(cls: type[Block]) -> list[str]:
    """The port table of ``cls`` from its declarations (see :func:`_variants`). A width decided
    in ``configure`` (a Mux's sum, a Constant's length) shows as "—" unless fixed by the
    parameters' defaults; the description then says what it is."""
    variants = _variants(cls)
    buildable = bool(variants) and variants[0][0] is None
    custom_configure = cls.configure is not Block.configure
    decls: dict[str, dict[str, list[tuple[str | None, In | Out, int | str | None]]]] = {"in": {}, "out": {}}
    if buildable:
        for label, block in variants:
            outs = _out_widths(block) if custom_configure else {}
            for name, port in block.input_ports().items():
                decls["in"].setdefault(name, []).append((label, port, port.width))
            for name, port in block.output_ports().items():
                w = port.width
                if custom_configure and not isinstance(w, str):
                    w = outs.get(name, w) if name in outs else w
                    w = "—" if w is None else w
                decls["out"].setdefault(name, []).append((label, port, w))
    else:     # a required parameter: the class's declarations; widths set per instance are unknown
        fixed_in = cls.input_ports is Block.input_ports
        fixed_out = cls.output_ports is Block.output_ports and not custom_configure
        for name, port in cls.inputs.items():
            decls["in"][name] = [(None, port, port.width if fixed_in or isinstance(port.width, int) else "—")]
        for name, port in cls.outputs.items():
            decls["out"][name] = [(None, port, port.width if fixed_out else "—")]
    rows = []
    for direction in ("in", "out"):
        for name, found in decls[direction].items():
            label0, port, width = found[0]
            doc = port.doc
            if label0 is not None:
                doc = f"only with {', '.join(f'`{lab}`' for lab, _, _ in found)}: {doc}"
            ft, unit = "", getattr(port, "unit", "")
            if direction == "in":
                ft = "yes" if port.feedthrough else "no"
                other = [lab for lab, p, _ in found[1:] if p.feedthrough != port.feedthrough]
                if other:
                    ft += f"; {'no' if port.feedthrough else 'yes'} with " + ", ".join(f"`{lab}`" for lab in other)
            width_text = width if width == "—" else _width(width, name)
            rows.append(f"| `{name}` | {direction} | {width_text} | {ft} | {unit} | {doc} |")
    return rows


def block_listing() -> str:
    """Every type with its ports and parameters, for a terminal."""
    lines = []
    for name, cls in registry.all_types().items():
        ins, outs = _ports(cls)
        lines.append(f"{name}  —  {cls.summary()}")
        lines.append(f"    inputs: {ins}   outputs: {outs}   sample time: {_sample_time(cls)}")
        for pname, p in cls.params.items():
            unit = f" [{p.unit}]" if p.unit else ""
            choices = f" one of {', '.join(p.choices)}" if p.choices else ""
            lines.append(f"    {pname}{unit}: {p.kind}, default {_default(p.default)}{choices} — {p.doc}")
    return "\n".join(lines)


def block_reference_markdown() -> str:
    """The whole block reference as Markdown: one section per type with its docstring (the
    equations) and its port and parameter tables, generated from the declarations."""
    types = registry.all_types()
    out = ["# Block reference", "",
           "Generated by `blocksim blocks --markdown`; do not edit by hand. Each block's ports, equations",
           "and parameters come from its declaration in `blocks/`. A *structural* parameter shapes the",
           "compiled schedule (changing it recompiles); a *table* may change its length too without a",
           "recompile while it fits its room ([engine.md, What recompiles](engine.md#what-recompiles)).", ""]
    families: dict[str, list[str]] = {}
    for name in types:
        families.setdefault(name.split(".")[0], []).append(name)
    out.append("| family | types |")
    out.append("|---|---|")
    for fam, names in families.items():
        links = ", ".join("[`" + n + "`](#" + n.replace(".", "").lower() + ")" for n in names)
        out.append(f"| {fam} | {links} |")
    out.append("")
    for name, cls in types.items():
        out.append(f"## {name}")
        out.append("")
        doc = inspect.cleandoc(cls.__doc__ or "")
        out.append(doc)
        out.append("")
        out.append(f"Default sample time: {_sample_time(cls)}."
                   + (" Has discrete states." if cls.discrete_states else ""))
        out.append("")
        ports = port_rows(cls)
        if ports:
            out.append("| port | direction | width | feedthrough | unit | description |")
            out.append("|---|---|---|---|---|---|")
            out += ports
            out.append("")
        if cls.params:
            out.append("| parameter | kind | default | unit | range | description |")
            out.append("|---|---|---|---|---|---|")
            for pname, p in cls.params.items():
                rng = []
                if p.min is not None:
                    rng.append(f"≥ {p.min:g}")
                if p.max is not None:
                    rng.append(f"≤ {p.max:g}")
                if p.choices:
                    rng.append(" / ".join(f"`{c}`" for c in p.choices))
                kind = p.kind + (" (structural)" if p.structural else "") + (" (table)" if p.table else "")
                out.append(f"| `{pname}` | {kind} | `{_default(p.default)}` | {p.unit} | {', '.join(rng)} | "
                           f"{p.doc} |")
            out.append("")
    return "\n".join(out) + "\n"
