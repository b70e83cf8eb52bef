"""Golden-waveform references: record a diagram's log as a small HDF5 file, compare a new run to it.

A golden stores the decimated signals of one run plus the tolerance band of each signal
(``|run - golden| <= atol + rtol * max|golden|``). Goldens are recorded by command
(``blocksim golden record``), never edited by hand.
"""
from __future__ import annotations

from dataclasses import dataclass

import h5py
import numpy as np

from .h5log import read_log


@dataclass
class SignalComparison:
    """The largest error of one signal against its golden and where it happens."""

    name: str
    max_error: float
    at_time: float
    tolerance: float
    ok: bool
    note: str = ""


def record(sim, path: str, rtol: float = 1e-6, atol: float = 1e-9, stop_time: float | None = None,
           seed: int | None = None) -> str:
    """Run ``sim`` and keep its log as a golden with the given tolerance band."""
    sim.run(stop_time=stop_time, log=path, seed=seed, progress=False)
    with h5py.File(path, "a") as fh:
        fh.attrs["golden"] = True
        fh.attrs["golden_rtol"] = float(rtol)
        fh.attrs["golden_atol"] = float(atol)
        for ds in _datasets(fh):
            ds.attrs["rtol"] = float(rtol)
            ds.attrs["atol"] = float(atol)
    return path


def _datasets(fh: h5py.File) -> list[h5py.Dataset]:
    out: list[h5py.Dataset] = []
    fh["signals"].visititems(lambda name, obj: out.append(obj) if isinstance(obj, h5py.Dataset) else None)
    return out


def compare(sim, path: str) -> list[SignalComparison]:
    """Run ``sim`` with the golden's stop time and seed, and compare every golden signal."""
    with h5py.File(path, "r") as fh:
        stop = float(fh.attrs["stop_time"])
        seed = int(fh.attrs["seed"])
        dec = int(fh.attrs["decimation"])
        tol = {}
        for ds in _datasets(fh):
            tol[ds.name[len("/signals/"):]] = (float(ds.attrs.get("rtol", fh.attrs.get("golden_rtol", 1e-6))),
                                                float(ds.attrs.get("atol", fh.attrs.get("golden_atol", 1e-9))))
    ref_time, ref, _ = read_log(path)
    result = sim.run(stop_time=stop, seed=seed, decimation=dec, progress=False)
    out: list[SignalComparison] = []
    for name, ref_data in ref.items():
        rtol, atol = tol[name]
        band = atol + rtol * float(np.max(np.abs(ref_data))) if ref_data.size else atol
        if name not in result.signals:
            out.append(SignalComparison(name, np.inf, np.nan, band, False, "not logged by the diagram"))
            continue
        new = result.signals[name]
        if new.shape != ref_data.shape:
            out.append(SignalComparison(name, np.inf, np.nan, band, False,
                                        f"shape {new.shape} differs from the golden's {ref_data.shape}"))
            continue
        err = np.abs(new - ref_data)
        if err.ndim > 1:
            err = err.max(axis=1)
        bad_nan = ~np.isfinite(new) & np.isfinite(ref_data) if new.ndim == 1 else \
            (~np.isfinite(new) & np.isfinite(ref_data)).any(axis=1)
        err = np.where(bad_nan, np.inf, np.nan_to_num(err, nan=0.0))
        i = int(np.argmax(err)) if err.size else 0
        max_err = float(err[i]) if err.size else 0.0
        out.append(SignalComparison(name, max_err, float(ref_time[i]) if err.size else 0.0, band, max_err <= band))
    return out


def format_report(rows: list[SignalComparison]) -> str:
    """One line per signal: the largest error, its time and the band."""
    width = max((len(r.name) for r in rows), default=6)
    lines = [f"{'signal':<{width}}  {'max error':>12}  {'at t [s]':>12}  {'tolerance':>12}  result"]
    for r in rows:
        status = "ok" if r.ok else "MISMATCH"
        extra = f"  ({r.note})" if r.note else ""
        lines.append(f"{r.name:<{width}}  {r.max_error:12.4g}  {r.at_time:12.6g}  {r.tolerance:12.4g}  {status}{extra}")
    return "\n".join(lines)
