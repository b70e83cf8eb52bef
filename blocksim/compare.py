"""``blocksim compare``: several diagrams on one scenario, one table and one figure.

Each diagram is run (with its log in ``OUT/{name}-{scenario}.h5``) and its metrics computed as
``blocksim metrics`` does (docs/metrics.md). Everything the comparison needs is named by the
diagram's ``metrics:`` section: the controlled signal y, its reference r, and optionally the
logged reference ``reference_signal`` r(t) and a ``hold`` signal. The table has one row per diagram:

- the controlled signal: the worst overshoot σ over the segments (start-up included), the longest
  settling time, the largest fluctuation Δy_pp, the peak deviation max|y − r(t)| and the integral
  of the absolute error IAE = ∫|y − r(t)| dt, both over the run after its first segment (over the
  whole run when the scenario has one segment), against ``reference_signal`` when the section
  names one (else the constant r) and only where ``hold`` ≤ 0.5 when it names one (samples where
  no controller acts: a blocked converter, a pre-charge);
- the first of the section's ``currents``: its THD, and the power factor, over the last cycles of
  the last segment.

Variants of one diagram (``blocksim compare D.yaml --variant slow --set ctrl.kp=1.5 --variant fast
--set ctrl.kp=3``) run the one diagram once per variant, each with its own ``--set`` values; their
rows and traces are named by the variant.

The column headers use the section's ``labels`` (signal, symbol, reference, unit; the unit, when
the labels give none, is the one the log records for the controlled signal). The table
prints 5 significant digits: controllers that differ by 0.02 % of IAE or 2e-5 of PF are told apart.
The figure (:func:`blocksim.plotting.plot_compare`) overlays every diagram's controlled signal and
first current.
"""
from __future__ import annotations

import math
import os
import re
from typing import Any, Sequence

import numpy as np

import blocksim

from . import outputs
from .errors import DiagramError, PathError
from .metrics import check_band, compute, load_spec, read_signals
from .metrics_spec import LABEL_DEFAULTS
from .plotting import check_figure


def columns(labels: dict[str, str] | None = None, current: str = "") -> tuple[tuple[str, str, str], ...]:
    """The table's (row key, header, unit) columns, worded with a metrics section's ``labels``
    and the label of the current whose THD is shown."""
    lab = {**LABEL_DEFAULTS, **(labels or {})}
    unit = lab["unit"]
    return (
        ("diagram", "diagram", ""),
        ("sigma_pct", "overshoot σ max", "%"),
        ("settling_s", "longest settling", "s"),
        ("pp", f"largest Δ{lab['symbol']}_pp", unit),
        ("peak_dev", f"peak |{lab['signal']} − {lab['reference']}|", unit),
        ("iae", "IAE", f"{unit}·s" if unit else "s"),
        ("thd_pct", f"THD {current}".rstrip(), "%"),
        ("pf", "PF", ""),
    )


COLUMNS = columns()
"""The columns with the default labels (the row keys are what scripts read)."""


def summarize(h5_path: str, band: float | None = None) -> dict[str, Any]:
    """The comparison row of one log (see the module docstring); ``band``: the settling band in
    place of the log's (``metrics.compute``). The row also carries ``labels`` and ``current`` (the
    label of the current of ``thd_pct``) for the headers."""
    rows = compute(h5_path, segments=True, band=band)
    segs = rows[:-1] if len(rows) > 1 else rows
    sig, sett, pp = [], [], []
    for r in segs:
        u = r.get("tracking") or {}
        if u.get("overshoot"):
            sig.append(u["overshoot"]["sigma_pct"])
        st = u.get("settling_time_s")
        sett.append(math.inf if st is None else st)
        if u.get("fluctuation"):
            pp.append(u["fluctuation"]["pp_v"])
    last = segs[-1]
    spec = load_spec(h5_path)
    current = next(iter(spec["currents"]), "")
    thd = last["thd"].get(current, {}).get("thd_pct") if last.get("thd") else None
    pf = last["power_factor"]["pf"] if last.get("power_factor") else None
    row = {"sigma_pct": max(sig) if sig else None, "settling_s": max(sett) if sett else None,
           "pp": max(pp) if pp else None, "peak_dev": None, "iae": None, "thd_pct": thd, "pf": pf,
           "reference": spec["reference_signal"] or spec["reference"], "labels": spec["labels"],
           "current": current, "h5": h5_path}
    if spec["signal"]:
        row["peak_dev"], row["iae"] = _tracking_error(h5_path, spec, segs[1]["start_s"] if len(segs) > 1 else None)
    return row


def _tracking_error(h5_path: str, spec: dict[str, Any], t0: float | None) -> tuple[float | None, float | None]:
    """(max |y − r(t)|, ∫|y − r(t)| dt) from ``t0`` (None: the start) where the hold signal is ≤ 0.5."""
    refs = [(key, spec[key]) for key in ("signal", "reference_signal", "hold") if spec[key]]
    time, data = read_signals(h5_path, refs)
    y = data[spec["signal"]]
    ref = data[spec["reference_signal"]] if spec["reference_signal"] else spec["reference"]
    keep = time >= (time[0] if t0 is None else t0)
    if spec["hold"]:
        keep &= data[spec["hold"]] < 0.5
    err = np.abs(y - ref)
    dt = float(np.median(np.diff(time))) if time.size > 1 else 0.0
    if not keep.any():
        return None, None
    return float(err[keep].max()), float(err[keep].sum() * dt)


def _cell(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        if math.isinf(v):
            return "never"
        return f"{v:.5g}"
    return str(v)


def format_table(rows: Sequence[dict[str, Any]], markdown: bool = False) -> str:
    """The rows of :func:`run_compare` as a text (or Markdown) table, worded with the first row's labels."""
    cols = columns(rows[0].get("labels"), rows[0].get("current", "")) if rows else COLUMNS
    if rows and rows[0].get("variant"):          # variants of one diagram: the rows are named by variant
        cols = (("diagram", "variant", ""), *cols[1:])
    heads = [f"{h} ({u})" if u else h for _k, h, u in cols]
    cells = [[_cell(r.get(k)) for k, _h, _u in cols] for r in rows]
    if markdown:
        heads = [h.replace("|", "\\|") for h in heads]
        lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
        lines += ["| " + " | ".join(c) + " |" for c in cells]
        return "\n".join(lines)
    widths = [max(len(h), *(len(c[j]) for c in cells)) for j, h in enumerate(heads)]
    out = ["  ".join(h.ljust(w) for h, w in zip(heads, widths)), "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in cells]
    return "\n".join(out)


#: A variant's name: it names a row of the table, a trace of the figure and a part of the log's name.
VARIANT_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+-]{0,63}$")


def variant_problem(name: str) -> str | None:
    """Why ``name`` cannot name a variant (None when it can)."""
    if not isinstance(name, str) or not VARIANT_RE.match(name):
        return (f"a variant name is 1 to 64 letters, digits, '_', '-', '+' or '.', not starting with '-', '+' or '.', "
                f"got {outputs.quote(name)}")
    return None


def run_compare(diagrams: Sequence[str], scenario: str | None, out_dir: str, seed: int | None = None,
                overrides: dict[str, Any] | None = None, progress: bool = False,
                band: float | None = None, figure: str | None = None,
                variants: Sequence[tuple[str, dict[str, Any]]] | None = None) -> list[dict[str, Any]]:
    """Run every diagram on ``scenario`` and summarise each (logs in ``out_dir``, named
    ``{name}-{scenario}.h5``); ``band``: the settling band in place of each diagram's ``metrics``
    one. With ``variants`` ([(name, overrides), ...]: ``blocksim compare D --variant NAME --set
    ...``) the one diagram of ``diagrams`` runs once per variant, with ``overrides`` and then the
    variant's own on top, its log ``{name}-{variant}-{scenario}.h5`` and its row named by the
    variant. Every output is checked before the first run (:mod:`blocksim.outputs`): the folder,
    each log (a blocksim log may be replaced, nothing else; two runs may not share one) and, when
    given, the ``figure`` path (``{scenario}`` in it is replaced by the scenario's name), which
    may replace none of the logs or diagrams; each row's ``figure`` holds its resolved path.
    A row also holds ``name`` (the diagram's), ``variant`` (None without variants) and
    ``variant_overrides`` (the variant's own values)."""
    if band is not None:
        band = check_band(band)                  # before the runs, not after them
    overrides = dict(overrides or {})
    if variants is not None:
        if len(diagrams) != 1:
            raise ValueError(f"variants are of one diagram: give one diagram with them, not {len(diagrams)}")
        names = [v[0] for v in variants]
        for name in names:
            problem = variant_problem(name)
            if problem:
                raise ValueError(problem)
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"variant '{twice[0]}' is given twice: each variant needs a name of its own")
        runs = [(diagrams[0], name, {**overrides, **dict(own)}, dict(own)) for name, own in variants]
    else:
        runs = [(path, None, overrides, {}) for path in diagrams]
    outputs.check_folder(out_dir, create=False)
    planned = []
    for path, variant, sets, own in runs:
        model = blocksim.load(path, sets, scenario=scenario, seed=seed)
        scen = model.scenario["name"] if model.scenario else "default"
        try:
            if variant is None:
                name = outputs.format_template("{name}-{scenario}.h5", name=model.name, scenario=scen)
            else:
                name = outputs.format_template("{name}-{variant}-{scenario}.h5", name=model.name, variant=variant,
                                               scenario=scen)
        except ValueError as exc:
            raise DiagramError(f"the log of the comparison: {exc}", model.loc) from None
        h5 = os.path.join(out_dir, name)
        if any(os.path.abspath(h5) == os.path.abspath(p[2]) for p in planned):
            raise PathError(outputs.quote(h5), "would be the log of two of the compared diagrams (the same name "
                                               "and scenario): give them different names")
        planned.append((model, scen, h5, variant, sets, own))
    inputs = [(p, "a compared diagram") for p in dict.fromkeys(diagrams)]
    for model, *_rest in planned:
        inputs += [(f, "a file a compared diagram includes") for f in model.texts if os.path.isfile(f)]
    for _model, _scen, h5, *_rest in planned:
        outputs.check_target(h5, outputs.LOG, inputs)
    png = None
    if figure is not None and planned:
        png = figure.replace("{scenario}", planned[0][1])
        check_figure(png, inputs + [(p[2], "a log of this comparison") for p in planned
                                    if os.path.exists(p[2])], create_folder=True)
    outputs.check_folder(out_dir, create=True)
    rows = []
    for model, scen, h5, variant, sets, own in planned:
        sim = model.compile(sets)
        sim.run(log=h5, seed=seed, progress=progress)
        row = summarize(h5, band=band)
        row["diagram"] = model.name if variant is None else variant
        row["name"] = model.name
        row["variant"] = variant
        row["variant_overrides"] = own
        row["scenario"] = scen
        row["figure"] = png
        rows.append(row)
    return rows
