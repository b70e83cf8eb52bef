"""``blocksim compare``: several diagrams on one scenario, one table and one figure.

Each diagram is run (with its log in ``OUT/{name}-{scenario}.h5``) and its metrics computed as
``blocksim metrics`` does (docs/metrics.md). The table has one row per diagram:

- the DC-link voltage: the worst overshoot σ over the segments (start-up included), the longest
  settling time, the largest fluctuation ΔU_pp, the peak deviation max|u_dc − U*| and the
  integral of the absolute error IAE = ∫|u_dc − U*| dt, both over the run after its first
  segment (after start-up; over the whole run when the scenario has one segment), against the
  sequencer's reference U*(t) (``seq.udc_ref_v``, with its restart ramp) and only while the
  pulses are enabled (``seq.hold`` = 0) when the log has those signals;
- the grid current: THD of the primary current and the power factor, over the last cycles of the
  last segment.

The table prints 5 significant digits: controllers that differ by 0.02 % of IAE or 2e-5 of PF
(0.98975 against 0.98973) are told apart.

The figure overlays every diagram's u_dc (top) and primary current over the last 60 ms (bottom).
"""
from __future__ import annotations

import math
import os
from typing import Any, Sequence

import numpy as np

from .metrics import compute, load_spec, read_signals

REFERENCE_SIGNAL = "seq.udc_ref_v"
"""The time-varying U_dc* the peak deviation and IAE are measured against, when logged (else the
metrics' constant ``udc_ref_v``)."""
HOLD_SIGNAL = "seq.hold"
"""Where this logged signal is > 0.5 (pulses blocked: a neutral section, the start-up's
pre-charge) no controller acts, and those samples are left out of the peak deviation and IAE."""

COLUMNS = (
    ("diagram", "diagram", ""),
    ("sigma_pct", "overshoot σ max", "%"),
    ("settling_s", "longest settling", "s"),
    ("pp_v", "largest ΔU_pp", "V"),
    ("peak_dev_v", "peak |u_dc − U*|", "V"),
    ("iae_vs", "IAE", "V·s"),
    ("thd_primary_pct", "THD primary", "%"),
    ("pf", "PF", ""),
)


def _optional(h5_path: str, name: str) -> np.ndarray | None:
    """A logged signal of width 1, or None when the log does not have it."""
    from .metrics import MetricsError
    try:
        return read_signals(h5_path, [(name, name)])[1][name]
    except MetricsError:
        return None


def summarize(h5_path: str, reference: str = REFERENCE_SIGNAL, hold: str = HOLD_SIGNAL,
              band: float | None = None) -> dict[str, Any]:
    """The comparison row of one log (see the module docstring); ``band``: the settling band in
    place of the log's (``metrics.compute``)."""
    rows = compute(h5_path, segments=True, band=band)
    segs = rows[:-1] if len(rows) > 1 else rows
    sig, sett, pp = [], [], []
    for r in segs:
        u = r.get("udc") or {}
        if u.get("overshoot"):
            sig.append(u["overshoot"]["sigma_pct"])
        st = u.get("settling_time_s")
        sett.append(math.inf if st is None else st)
        if u.get("fluctuation"):
            pp.append(u["fluctuation"]["pp_v"])
    last = segs[-1]
    spec = load_spec(h5_path)
    time, data = read_signals(h5_path, [("udc", spec["udc"])])
    udc = data[spec["udc"]]
    ref = float(spec.get("udc_ref_v") or 3600.0)
    t0 = segs[1]["start_s"] if len(segs) > 1 else time[0]
    keep = time >= t0
    ref_t = _optional(h5_path, reference)
    held = _optional(h5_path, hold)
    n = min([time.size] + [a.size for a in (ref_t, held) if a is not None])
    time, udc, keep = time[:n], udc[:n], keep[:n]
    if held is not None:
        keep &= held[:n] < 0.5
    err = np.abs(udc - (ref_t[:n] if ref_t is not None else ref))
    dt = float(np.median(np.diff(time))) if time.size > 1 else 0.0
    thd = last["thd"].get("primary", {}).get("thd_pct") if last.get("thd") else None
    pf = last["power_factor"]["pf"] if last.get("power_factor") else None
    return {"sigma_pct": max(sig) if sig else None, "reference": reference if ref_t is not None else ref,
            "settling_s": max(sett) if sett else None,
            "pp_v": max(pp) if pp else None,
            "peak_dev_v": float(err[keep].max()) if keep.any() else None,
            "iae_vs": float(err[keep].sum() * dt) if keep.any() else None,
            "thd_primary_pct": thd, "pf": pf, "h5": h5_path}


def _cell(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        if math.isinf(v):
            return "never"
        return f"{v:.5g}"
    return str(v)


def format_table(rows: Sequence[dict[str, Any]], markdown: bool = False) -> str:
    heads = [f"{h} ({u})" if u else h for _k, h, u in COLUMNS]
    cells = [[_cell(r.get(k)) for k, _h, _u in COLUMNS] for r in rows]
    if markdown:
        heads = [h.replace("|", "\\|") for h in heads]
        lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
        lines += ["| " + " | ".join(c) + " |" for c in cells]
        return "\n".join(lines)
    widths = [max(len(h), *(len(c[j]) for c in cells)) for j, h in enumerate(heads)]
    out = ["  ".join(h.ljust(w) for h, w in zip(heads, widths)), "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in cells]
    return "\n".join(out)


def plot_overlay(rows: Sequence[dict[str, Any]], path: str, title: str = "") -> None:
    """u_dc of every diagram (top) and their primary currents over the last 60 ms (bottom)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6.5))
    for r in rows:
        spec = load_spec(r["h5"])
        refs = [("udc", spec["udc"])]
        cur = spec.get("currents", {}).get("primary")
        if cur:
            refs.append(("primary", cur))
        t, d = read_signals(r["h5"], refs)
        a1.plot(t, d[spec["udc"]], lw=0.8, label=r["diagram"])
        if cur:
            w = t >= t[-1] - 0.06
            a2.plot(t[w], d[cur][w], lw=0.8, label=r["diagram"])
    ref = float(load_spec(rows[0]["h5"]).get("udc_ref_v") or 3600.0)
    a1.axhline(ref, color="k", lw=0.6, ls="--")
    a1.axhspan(ref * 0.98, ref * 1.02, color="0.9", zorder=0)
    a1.set_ylabel("u_dc (V)")
    a1.set_xlabel("t (s)")
    a1.legend(loc="lower right", fontsize=8)
    a1.grid(True, alpha=0.3)
    if title:
        a1.set_title(title)
    a2.set_ylabel("primary current (A)")
    a2.set_xlabel("t (s)")
    a2.grid(True, alpha=0.3)
    a2.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_compare(diagrams: Sequence[str], scenario: str | None, out_dir: str, seed: int | None = None,
                overrides: dict[str, Any] | None = None, progress: bool = False,
                band: float | None = None) -> list[dict[str, Any]]:
    """Run every diagram on ``scenario`` and summarise each (logs in ``out_dir``); ``band``: the
    settling band in place of each diagram's ``metrics`` one."""
    import blocksim
    from .metrics import check_band
    if band is not None:
        band = check_band(band)                  # before the runs, not after them
    os.makedirs(out_dir, exist_ok=True)
    rows = []
    for path in diagrams:
        model = blocksim.load(path, overrides or {}, scenario=scenario, seed=seed)
        sim = model.compile(overrides or {})
        scen = model.scenario["name"] if model.scenario else "default"
        h5 = os.path.join(out_dir, f"{model.name}-{scen}.h5")
        sim.run(log=h5, seed=seed, progress=progress)
        row = summarize(h5, band=band)
        row["diagram"] = model.name
        row["scenario"] = scen
        rows.append(row)
    return rows
