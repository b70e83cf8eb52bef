"""Signal metrics of a logged run, per segment of a scenario: the tracking of a controlled signal
(overshoot, settling time, steady fluctuation) and, for electrical signals, THD and power factor.

These are generic: which logged signal is the controlled one, its reference, the currents and the
voltage are named by the diagram's ``metrics:`` section (schema: :mod:`blocksim.metrics_spec`,
docs/metrics.md), which the log carries as its ``metrics`` root attribute. The metric functions
take a time vector and samples (numpy arrays) and a time window; :func:`compute` reads the
attribute, picks the signals it names and evaluates every metric per segment; :func:`format_table`
prints the result with the labels the section gives. With y the controlled signal and r its
reference:

* overshoot  σ% = (y_max − r)/r·100 and Δy_max = the signed largest deviation y − r;
* settling time: from the disturbance until the moving average of y (one ripple period, centred)
  enters and stays inside r·(1 ± band);
* fluctuation: peak-to-peak of y over whole ripple periods at the end of the window;
* THD = √(Σ_{h=2..H} I_h²)/I_1·100 by FFT over whole fundamental cycles;
* power factor PF = P/(U_rms·I_rms) over whole fundamental cycles.

Every user mistake (no attribute, unknown signal, a window too short) raises :class:`MetricsError`.
"""
from __future__ import annotations

import json
import math
from typing import Any, Sequence

import numpy as np

from . import metrics_spec
from .h5log import MissingSignal, open_log
from .metrics_spec import METRICS_DEFAULTS, SpecError, check_metrics, check_plots, signal_refs

__all__ = ["MetricsError", "check_band", "overshoot", "settling_time", "moving_average", "fluctuation", "thd", "power_factor",
           "load_spec", "signal_unit", "load_plots", "has_metrics", "read_signals", "parse_signal", "signal_refs",
           "compute",
           "format_table", "to_jsonable", "DEFAULTS"]

#: Defaults of the optional keys of the ``metrics`` attribute (:data:`blocksim.metrics_spec.METRICS_DEFAULTS`).
DEFAULTS: dict[str, Any] = METRICS_DEFAULTS

_EPS = 1e-9        # relative slack when counting whole periods in a window
_UNIFORM_RTOL = 1e-6


class MetricsError(ValueError):
    """A metric that cannot be computed: no ``metrics`` attribute, a bad key, an unknown signal, a window
    too short. The CLI prints the message and exits 2 (no traceback)."""


# -- windows ------------------------------------------------------------------------------------------

def _window(t: np.ndarray, t0: float, t1: float, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    """The samples with t0 <= t <= t1 (closed, with a float slack of a millionth of a step)."""
    t = np.asarray(t, dtype=float)
    if t1 < t0:
        raise MetricsError(f"the window {t0:g} to {t1:g} s ends before it starts")
    slack = 1e-6 * (float(np.median(np.diff(t))) if t.size > 1 else 0.0)
    sel = (t >= t0 - slack) & (t <= t1 + slack)
    return (t[sel], *(np.asarray(y, dtype=float)[sel] for y in ys))


def _uniform_step(t: np.ndarray, what: str) -> float:
    """The sample step of ``t``; :class:`MetricsError` unless every step equals it (to 1e-6 of a step)."""
    if t.size < 2:
        raise MetricsError(f"{what}: the window holds {t.size} sample(s); at least 2 are needed")
    d = np.diff(t)
    dt = float(np.median(d))
    if dt <= 0:
        raise MetricsError(f"{what}: the time vector does not increase")
    tol = _UNIFORM_RTOL * dt + 8 * np.finfo(float).eps * float(np.max(np.abs(t)))
    worst = float(np.max(np.abs(d - dt)))
    if worst > tol:
        raise MetricsError(f"{what}: the time vector is not uniformly sampled (step {dt:g} s, a step differs "
                           f"by {worst:g} s); resample the signal onto a uniform grid first")
    return dt


def _whole_cycles(t: np.ndarray, ys: Sequence[np.ndarray], t0: float, t1: float, f: float, cycles: int | None,
                  what: str) -> tuple[list[np.ndarray], dict[str, Any]]:
    """The last whole cycles of frequency ``f`` in [t0, t1], as arrays of exactly ``n·M`` samples
    (``M`` samples per cycle, ``n`` cycles), ending at the last sample of the window.

    The window is periodic: its ``n·M`` samples cover ``n/f`` seconds, the sample one window before the
    last is left out. When ``1/(f·dt)`` is an integer the logged samples are used as they are; otherwise
    every signal is linearly interpolated onto ``M = ceil(1/(f·dt))`` uniform points per cycle
    (``resampled`` is then True). ``cycles=None`` takes as many whole cycles as fit.
    """
    if f <= 0:
        raise MetricsError(f"{what}: the frequency must be positive, got {f:g}")
    tw, *yw = _window(t, t0, t1, *ys)
    dt = _uniform_step(tw, what)
    period = 1.0 / f
    spc = period / dt
    exact = abs(spc - round(spc)) <= 1e-6 * spc and round(spc) >= 1
    m = int(round(spc)) if exact else int(math.ceil(spc))
    h = period / m
    span = float(tw[-1] - tw[0]) + h           # N samples stand for N steps of signal
    n_fit = int(math.floor(span / period + _EPS))
    if n_fit < 1:
        raise MetricsError(f"{what}: the window {t0:g} to {t1:g} s holds {span:.6g} s of samples, less than one "
                           f"{f:g} Hz cycle ({period:.6g} s)")
    n = n_fit if cycles is None else min(int(cycles), n_fit)
    if n < 1:
        raise MetricsError(f"{what}: cycles must be at least 1, got {cycles}")
    big_n = n * m
    t_end = float(tw[-1])
    if exact:
        out = [y[-big_n:] for y in yw]
    else:
        grid = t_end - n * period + (np.arange(big_n) + 1) * h
        grid[0] = max(grid[0], float(tw[0]))   # float slack only; n_fit guarantees it is inside
        out = [np.interp(grid, tw, y) for y in yw]
    info = {"cycles": n, "cycles_requested": cycles, "samples_per_cycle": m, "resampled": not exact,
            "start_s": t_end - n * period + h, "end_s": t_end + h, "fs_hz": 1.0 / h}
    return out, info


# -- the controlled signal ----------------------------------------------------------------------------

def overshoot(t: np.ndarray, u: np.ndarray, ref: float, t0: float, t1: float) -> dict[str, float]:
    """Largest deviation of ``u`` from ``ref`` in [t0, t1] (t0 = the disturbance), on the raw samples.

    Returns ``du_max_v``: the signed deviation u − ref of largest magnitude (negative for a dip), in the unit of u;
    ``du_max_pct``: the same in % of ref; ``sigma_pct``: the overshoot above the reference
    σ% = (max u − ref)/ref·100 (negative when u stays below ref); ``u_max_v``, ``u_min_v``;
    ``t_peak_s``: the time of the largest deviation.
    """
    tw, uw = _window(t, t0, t1, u)
    if tw.size == 0:
        raise MetricsError(f"overshoot: no samples between {t0:g} and {t1:g} s")
    dev = uw - ref
    k = int(np.argmax(np.abs(dev)))
    umax = float(np.max(uw))
    return {"du_max_v": float(dev[k]), "du_max_pct": _percent(float(dev[k]), ref),
            "sigma_pct": _percent(umax - ref, ref), "u_max_v": umax, "u_min_v": float(np.min(uw)),
            "t_peak_s": float(tw[k])}


def moving_average(t: np.ndarray, u: np.ndarray, average_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Centred moving average over ``N = round(average_s/dt)`` samples (uniform ``t`` required).

    The mean of samples j..j+N−1 is placed at the middle of their times, (t_j + t_{j+N−1})/2, so
    it has no lag; over one ripple period it removes the ripple exactly. Returns (times, averages),
    ``N − 1`` points shorter than the input. ``average_s`` of 0 or less returns the samples unchanged.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if not average_s or average_s <= 0:
        return t, u
    dt = _uniform_step(t, "moving average")
    n = max(1, int(round(average_s / dt)))
    if t.size < n:
        raise MetricsError(f"moving average: {t.size} samples, fewer than the {n} of one {average_s:g} s average")
    c = np.concatenate(([0.0], np.cumsum(u)))
    avg = (c[n:] - c[:-n]) / n
    tc = 0.5 * (t[: t.size - n + 1] + t[n - 1:])
    return tc, avg


def settling_time(t: np.ndarray, u: np.ndarray, ref: float, t_dist: float, t_end: float, band: float = 0.02,
                  average_s: float | None = 0.01) -> float:
    """Seconds from ``t_dist`` until the centred ``average_s`` moving average of ``u`` enters and stays
    inside ref·(1 ± band) up to ``t_end``.

    The average at time τ is the mean of the samples in [τ − average_s/2, τ + average_s/2], so the
    samples up to half a window before ``t_dist`` are used and the last averaged point is half a window
    before ``t_end``. The entry instant is linearly interpolated between averaged points. Returns
    ``0.0`` when the average never leaves the band after ``t_dist``, ``nan`` when it is outside the band
    at the end of the window (it never settles there). ``average_s`` None or 0: the raw samples.
    """
    half = 0.5 * average_s if average_s else 0.0
    tw, uw = _window(t, t_dist - half, t_end, u)
    if tw.size < 2:
        raise MetricsError(f"settling time: fewer than 2 samples between {t_dist:g} and {t_end:g} s")
    tc, avg = moving_average(tw, uw, average_s or 0.0)
    keep = tc >= t_dist - 1e-9 * max(1.0, abs(t_dist))
    tc, avg = tc[keep], avg[keep]
    if tc.size == 0:
        raise MetricsError(f"settling time: the window {t_dist:g} to {t_end:g} s is shorter than the "
                           f"{average_s:g} s average")
    lo, hi = ref - band * abs(ref), ref + band * abs(ref)
    inside = (avg >= lo) & (avg <= hi)
    if inside.all():
        return 0.0
    if not inside[-1]:
        return math.nan
    i = int(np.flatnonzero(~inside)[-1])       # the last point outside; i + 1 is inside
    bound = hi if avg[i] > hi else lo
    frac = (bound - avg[i]) / (avg[i + 1] - avg[i])
    return max(0.0, float(tc[i] + frac * (tc[i + 1] - tc[i]) - t_dist))


def _percent(value: float, base: float) -> float:
    """``value`` in % of ``base``; NaN (shown as such in the tables) when the base is zero: a
    reference of 0 V or a signal whose mean is 0 has no relative overshoot or ripple."""
    return value / base * 100.0 if base != 0 else math.nan


def fluctuation(t: np.ndarray, u: np.ndarray, t0: float, t1: float, ripple_hz: float = 100.0,
                ref: float | None = None, periods: int | None = None) -> dict[str, Any]:
    """Peak-to-peak ΔU_pp = max − min of ``u`` over the last whole ripple periods in [t0, t1].

    ``periods``: how many (None: as many as fit). Returns ``pp_v``; ``pp_pct`` (% of ``ref``, or of the
    mean when ``ref`` is None); ``mean_v``; ``ripple_factor_pct`` = ΔU_pp/(2·mean)·100; ``max_v``,
    ``min_v``; ``periods`` used, ``start_s``/``end_s`` of the window.
    """
    (uw,), info = _whole_cycles(t, [u], t0, t1, ripple_hz, periods, "fluctuation")
    mean = float(np.mean(uw))
    pp = float(np.max(uw) - np.min(uw))
    base = mean if ref is None else ref
    return {"pp_v": pp, "pp_pct": _percent(pp, base), "mean_v": mean, "ripple_factor_pct": _percent(pp, 2 * mean),
            "max_v": float(np.max(uw)), "min_v": float(np.min(uw)), "periods": info["cycles"],
            "start_s": info["start_s"], "end_s": info["end_s"], "resampled": info["resampled"]}


# -- current harmonics and power ---------------------------------------------------------------------

def _spectrum(x: np.ndarray, n_cycles: int) -> np.ndarray:
    """Complex amplitudes of the multiples h = 0, 1, 2, ... of the fundamental (peak values; the
    h-th harmonic is bin h·n_cycles of the FFT of a window of n_cycles whole cycles)."""
    big_n = x.size
    x_f = np.fft.rfft(x) / big_n
    x_f[1:] *= 2.0
    if big_n % 2 == 0:
        x_f[-1] /= 2.0                          # the Nyquist bin is not doubled
    return x_f[::n_cycles]


def thd(t: np.ndarray, i: np.ndarray, t0: float, t1: float, f1: float = 50.0, harmonics: int = 50,
        cycles: int = 10) -> dict[str, Any]:
    """THD = √(Σ_{h=2..H} I_h²)/I_1·100 of ``i`` by FFT over the last ``cycles`` whole fundamental cycles
    before ``t1`` (fewer when fewer fit after ``t0``; ``cycles`` in the result says how many).

    The time vector must be uniform in the window (:class:`MetricsError` otherwise). When a cycle is not
    a whole number of samples the window is resampled (``resampled`` True, see :func:`_whole_cycles`).
    ``harmonics`` H is capped below the Nyquist frequency (``harmonics`` in the result is the H used).
    Returns ``thd_pct``, ``i1_peak``, ``i1_rms``, ``irms`` (all of the window), ``amplitudes``
    (peak value of each h = 0..H; 0 is the mean), ``cycles``, ``cycles_requested``, ``samples_per_cycle``,
    ``resampled``, ``start_s``, ``end_s``, ``fs_hz``, ``notes`` (list of strings).
    """
    (iw,), info = _whole_cycles(t, [i], t0, t1, f1, cycles, "THD")
    notes: list[str] = []
    m = info["samples_per_cycle"]
    h_max = (m - 1) // 2                         # harmonics strictly below Nyquist
    if h_max < 2:
        raise MetricsError(f"THD: {m} samples per {f1:g} Hz cycle resolve no harmonic above the fundamental")
    h_used = min(int(harmonics), h_max)
    if h_used < int(harmonics):
        notes.append(f"H capped at {h_used} (Nyquist of {m} samples per cycle)")
    amps = np.abs(_spectrum(iw, info["cycles"])[: h_used + 1])
    i1 = float(amps[1])
    if i1 == 0.0:
        raise MetricsError("THD: the fundamental is zero")
    value = float(np.sqrt(np.sum(amps[2:] ** 2)) / i1 * 100.0)
    if info["resampled"]:
        notes.append(f"resampled to {m} samples per cycle (linear interpolation)")
    if cycles is not None and info["cycles"] < cycles:
        notes.append(f"{info['cycles']} of {cycles} cycles fit")
    return {"thd_pct": value, "i1_peak": i1, "i1_rms": i1 / math.sqrt(2), "irms": float(np.sqrt(np.mean(iw ** 2))),
            "amplitudes": amps.tolist(), "harmonics": h_used, **info, "notes": notes}


def power_factor(t: np.ndarray, v: np.ndarray, i: np.ndarray, t0: float, t1: float, f1: float = 50.0,
                 cycles: int = 10) -> dict[str, Any]:
    """PF = P/(U_rms·I_rms) over the last ``cycles`` whole cycles before ``t1`` (P = mean of v·i).

    Signed: negative when power flows back to the grid (regeneration), with the current measured in the
    consumer direction. Also returns ``p_w``, ``s_va``, ``urms_v``, ``irms_a``, the displacement factor
    ``dpf`` = cos φ1 between the fundamentals and ``phi1_deg`` (current lagging positive), and the window.
    """
    (vw, iw), info = _whole_cycles(t, [v, i], t0, t1, f1, cycles, "power factor")
    p = float(np.mean(vw * iw))
    urms = float(np.sqrt(np.mean(vw ** 2)))
    irms = float(np.sqrt(np.mean(iw ** 2)))
    if urms == 0.0 or irms == 0.0:
        raise MetricsError("power factor: the voltage or the current is zero over the window")
    phi = float(np.angle(_spectrum(vw, info["cycles"])[1]) - np.angle(_spectrum(iw, info["cycles"])[1]))
    phi = (phi + math.pi) % (2 * math.pi) - math.pi
    return {"pf": p / (urms * irms), "p_w": p, "s_va": urms * irms, "urms_v": urms, "irms_a": irms,
            "dpf": math.cos(phi), "phi1_deg": math.degrees(phi), **info}


# -- the metrics attribute ----------------------------------------------------------------------------

def check_band(band: float) -> float:
    """``band`` as a float, or :class:`MetricsError` unless 0 < band < 1 (a fraction of the reference)."""
    try:
        return metrics_spec.check_band(band)
    except SpecError as exc:
        raise MetricsError(exc.message) from None


def parse_signal(ref: str) -> tuple[str, int | None]:
    """``'block/path.port[k]'`` → (``'block/path/port'``, k); see :func:`blocksim.metrics_spec.parse_signal`."""
    try:
        return metrics_spec.parse_signal(ref)
    except SpecError as exc:
        raise MetricsError(exc.message) from None


def _read_attr(h5_path: str, name: str) -> Any:
    """The root attribute ``name`` of the log (text decoded); None when the log has none. The log
    is read with :func:`blocksim.h5log.open_log` (PathError for a file that is not a log)."""
    with open_log(h5_path) as log:
        attr = log.attrs.get(name)
    return attr.decode(errors="replace") if isinstance(attr, bytes) else attr


def _parse_json(attr: Any, name: str) -> Any:
    if not isinstance(attr, str):
        return attr
    try:
        return json.loads(attr)
    except json.JSONDecodeError as exc:
        raise MetricsError(f"the '{name}' attribute is not valid JSON: {exc}") from None


def load_spec(h5_path: str, attr: Any = None) -> dict[str, Any]:
    """Read and check the ``metrics`` root attribute of ``h5_path`` (or parse ``attr`` when given).

    Returns the spec with defaults filled in (:func:`blocksim.metrics_spec.check_metrics`); read
    from the log, a section whose ``labels`` give no ``unit`` takes the controlled signal's unit
    from the log (:func:`signal_unit`). Raises
    :class:`MetricsError` for a missing attribute, bad JSON or a bad key.
    """
    from_log = attr is None
    if from_log:
        attr = _read_attr(h5_path, "metrics")
        if attr is None:
            raise MetricsError("the log has no 'metrics' attribute (its diagram has no metrics: section)")
    spec = _parse_json(attr, "metrics")
    if not isinstance(spec, dict):
        raise MetricsError(f"the 'metrics' attribute must be a JSON object, got {type(spec).__name__}")
    if not spec:
        raise MetricsError("the log's 'metrics' attribute is empty (its diagram has no metrics: section)")
    try:
        spec = check_metrics(spec)
    except SpecError as exc:
        raise MetricsError(f"metrics: {exc.message}") from None
    if from_log and spec["signal"] and not spec["labels"]["unit"]:
        spec["labels"]["unit"] = signal_unit(h5_path, spec["signal"])
    return spec


def signal_unit(h5_path: str, ref: str) -> str:
    """The unit the log records for signal ``ref`` (as the metrics and plots sections name it:
    ``block.port``, ``block.port[k]``): the log entry's or the port's (docs/diagram-format.md,
    "Logging"); '' when it records none or lacks the signal (its reader reports that)."""
    try:
        name, _col = parse_signal(ref)
        with open_log(h5_path) as log:
            return log.info(name).unit
    except (MetricsError, MissingSignal):
        return ""


def load_plots(h5_path: str) -> dict[str, Any]:
    """The checked plot views of the log's ``plots`` root attribute ({} when it has none);
    :class:`MetricsError` for bad JSON or a bad view."""
    attr = _read_attr(h5_path, "plots")
    views = _parse_json(attr, "plots") if attr is not None else {}
    try:
        return check_plots(views or {})
    except SpecError as exc:
        raise MetricsError(f"plots: {exc.message}") from None


def has_metrics(h5_path: str) -> bool:
    """Whether the log carries a non-empty ``metrics`` root attribute (h5log writes ``'{}'`` for a
    diagram without a ``metrics:`` section; that counts as none)."""
    attr = _read_attr(h5_path, "metrics")
    if attr is None:
        return False
    return not (isinstance(attr, str) and attr.strip() in ("", "{}", "null"))


def read_signals(h5_path: str, refs: Sequence[tuple[str, str]]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read ``/time`` and the named signals (only those): (time, {signal name: 1-D samples}).

    ``refs`` are (key, signal name) pairs as :func:`signal_refs` gives; the key only labels errors.
    The log is read with :func:`blocksim.h5log.open_log`: a file that is not a log is a PathError;
    a signal the log lacks, or an element out of range, a :class:`MetricsError`.
    """
    out: dict[str, np.ndarray] = {}
    with open_log(h5_path) as log:
        time = log.time()
        for key, ref in refs:
            if ref in out:
                continue
            path, col = parse_signal(ref)
            try:
                data = log.read(path, what=key, shown=ref)
            except MissingSignal as exc:       # a name the metrics or plots section gives: its mistake
                raise MetricsError(exc.message) from None
            if data.ndim == 2:
                if col is None:
                    if data.shape[1] != 1:
                        raise MetricsError(f"signal '{ref}' ({key}) has width {data.shape[1]}; pick an "
                                           f"element with '{ref}[k]'")
                    col = 0
                if col >= data.shape[1]:
                    raise MetricsError(f"signal '{ref}' ({key}): element {col} is out of range (width "
                                       f"{data.shape[1]})")
                data = data[:, col]
            elif col is not None and col != 0:
                raise MetricsError(f"signal '{ref}' ({key}): element {col} is out of range (width 1)")
            out[ref] = np.asarray(data, dtype=float)
    n = min([time.size, *(v.size for v in out.values())])
    return time[:n].astype(float), {k: v[:n] for k, v in out.items()}


# -- per segment ------------------------------------------------------------------------------------

def _evaluate(time: np.ndarray, sig: dict[str, np.ndarray], spec: dict[str, Any], name: str, start: float,
              end: float, dist: float, ref: float | None, at_log_end: bool) -> dict[str, Any]:
    """Every metric of one segment [start, end) (the sample at ``end`` belongs to the next segment unless
    the segment ends the log)."""
    dt = float(np.median(np.diff(time))) if time.size > 1 else 0.0
    t1 = end if at_log_end else end - 0.5 * dt
    f1, cycles = spec["fundamental_hz"], spec["cycles"]
    ss0 = max(start, dist, end - cycles / f1)  # steady state: the last cycles, after the disturbance
    row: dict[str, Any] = {"segment": name, "start_s": start, "end_s": end, "disturbance_s": dist,
                           "tracking": None, "thd": {}, "power_factor": None, "notes": []}

    def where(metric: str):
        return f"segment '{name}' ({start:g} to {end:g} s), {metric}"

    def attempt(metric: str, fn):
        # A metric that this segment's data cannot give (a dead catenary has no fundamental, a
        # window shorter than one cycle) is left out with a note; the others are still reported.
        try:
            return fn()
        except MetricsError as exc:
            row["notes"].append(f"{metric}: not computed: {exc}")
            return None

    if spec["signal"]:
        u = sig[spec["signal"]]
        row["tracking"] = {"signal": spec["signal"], "reference": ref, "band": spec["band"],
                           "average_s": spec["average_s"], "labels": spec["labels"],
                      "overshoot": attempt("overshoot", lambda: overshoot(time, u, ref, dist, t1)),
                      "settling_time_s": attempt("settling time", lambda: settling_time(
                          time, u, ref, dist, t1, spec["band"], spec["average_s"])),
                      "fluctuation": attempt("fluctuation", lambda: fluctuation(time, u, ss0, t1, spec["ripple_hz"],
                                                                                  ref))}
    for label, s in spec["currents"].items():
        r = attempt(f"THD of '{label}'", lambda s=s: thd(time, sig[s], ss0, t1, f1, spec["harmonics"], cycles))
        if r is not None:
            row["thd"][label] = {"signal": s, **r}
            row["notes"] += [f"THD {label}: {n}" for n in r["notes"]]
    if spec.get("power_factor"):
        pf = spec["power_factor"]
        r = attempt("power factor", lambda: power_factor(time, sig[pf["voltage"]], sig[pf["current"]], ss0, t1, f1,
                                                         cycles))
        if r is not None:
            row["power_factor"] = {"voltage": pf["voltage"], "current": pf["current"], **r}
    return row


def compute(h5_path: str, segments: bool = True, band: float | None = None) -> list[dict[str, Any]]:
    """Evaluate the metrics the log's ``metrics`` attribute asks for.

    ``band`` (a fraction of the reference, 0 < band < 1) replaces the attribute's settling band, as
    ``blocksim metrics --band`` does; None keeps it.

    Returns one row per segment (when ``segments`` and the attribute lists some) followed by a row for
    the whole run (disturbance at its start). Transient metrics (overshoot, settling time) run from the
    segment's disturbance to its end; steady-state ones (fluctuation, THD, PF) over the last ``cycles``
    fundamental cycles of the segment that follow the disturbance. Row keys: ``segment``, ``start_s``,
    ``end_s``, ``disturbance_s``, ``tracking`` (None or {signal, reference, band, average_s, labels,
    overshoot, settling_time_s, fluctuation}), ``thd`` ({label: thd() result + signal}), ``power_factor`` (None or
    power_factor() result + voltage, current), ``notes``.
    """
    spec = load_spec(h5_path)
    if band is not None:
        spec["band"] = check_band(band)
    time, sig = read_signals(h5_path, [r for r in signal_refs(spec) if r[0] not in ("reference_signal", "hold")])
    if time.size < 2:
        raise MetricsError(f"the log holds {time.size} sample(s)")
    t_first, t_last = float(time[0]), float(time[-1])
    ref = spec["reference"]
    rows = []
    if segments:
        for seg in spec["segments"]:
            end = t_last if seg["end"] is None else seg["end"]
            if seg["start"] >= t_last:
                raise MetricsError(f"segment '{seg['name']}' starts at {seg['start']:g} s, after the log ends "
                                   f"({t_last:g} s)")
            notes = []
            if end > t_last + 1e-9:
                notes.append(f"the log ends at {t_last:g} s, before the segment's end {end:g} s")
                end = t_last
            row = _evaluate(time, sig, spec, seg["name"], seg["start"], end, seg["disturbance"],
                            seg["reference"] or ref, end >= t_last - 1e-12)
            row["notes"] = notes + row["notes"]
            rows.append(row)
    rows.append(_evaluate(time, sig, spec, "whole run", t_first, t_last, t_first, ref, True))
    return rows


# -- output -------------------------------------------------------------------------------------------

def _fmt(x: Any, digits: int = 4) -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and math.isnan(x):
        return "never"
    return f"{x:.{digits}g}"


def format_table(rows: list[dict[str, Any]]) -> str:
    """The rows of :func:`compute` as a text table: one line per metric (with its unit), one column per
    segment, and the notes (resampling, fewer cycles) below."""
    if not rows:
        return "(no metrics)"
    lines: list[tuple[str, str, list[str]]] = []

    def add(label: str, unit: str, get):
        vals = []
        for r in rows:
            try:
                vals.append(get(r))
            except (KeyError, TypeError):
                vals.append("-")
        if any(v != "-" for v in vals):
            lines.append((label, unit, vals))

    add("window", "s", lambda r: f"{r['start_s']:g}-{r['end_s']:g}")
    add("disturbance", "s", lambda r: f"{r['disturbance_s']:g}")
    u0 = next((r["tracking"] for r in rows if r["tracking"]), None)
    if u0:
        band = f"{u0['band'] * 100:g} %"
        avg = f"{u0['average_s'] * 1e3:g} ms avg"
        lab = u0["labels"]
        y, sym, ref, unit = lab["signal"], lab["symbol"], lab["reference"], lab["unit"] or "-"
        add(f"{y} reference {ref}", unit, lambda r: _fmt(r["tracking"]["reference"], 6))
        add(f"{y} mean (steady state)", unit, lambda r: _fmt(r["tracking"]["fluctuation"]["mean_v"], 6))
        add(f"max deviation d{sym}_max (signed)", unit, lambda r: _fmt(r["tracking"]["overshoot"]["du_max_v"]))
        add(f"max deviation d{sym}_max (signed)", "%", lambda r: _fmt(r["tracking"]["overshoot"]["du_max_pct"], 3))
        add(f"overshoot sigma ({sym}_max-{ref})/{ref}", "%",
            lambda r: _fmt(r["tracking"]["overshoot"]["sigma_pct"], 3))
        add(f"settling time (+-{band}, {avg})", "s", lambda r: _fmt(r["tracking"]["settling_time_s"]))
        add(f"fluctuation d{sym}_pp", unit, lambda r: _fmt(r["tracking"]["fluctuation"]["pp_v"]))
        add(f"fluctuation d{sym}_pp / {ref}", "%", lambda r: _fmt(r["tracking"]["fluctuation"]["pp_pct"], 3))
        add("ripple periods used", "-", lambda r: str(r["tracking"]["fluctuation"]["periods"]))
    labels = list(dict.fromkeys(k for r in rows for k in r["thd"]))
    for label in labels:
        add(f"THD {label}", "%", lambda r, k=label: _fmt(r["thd"][k]["thd_pct"], 4))
        add(f"  I1 {label} (rms)", "A", lambda r, k=label: _fmt(r["thd"][k]["i1_rms"], 5))
        add("  cycles / H", "-", lambda r, k=label: f"{r['thd'][k]['cycles']} / {r['thd'][k]['harmonics']}")
        add("  largest harmonics h:% of I1", "-", lambda r, k=label: _top_harmonics(r["thd"][k]["amplitudes"]))
    if any(r["power_factor"] for r in rows):
        add("power factor P/(Urms Irms)", "-", lambda r: _fmt(r["power_factor"]["pf"], 4))
        add("displacement factor cos phi1", "-", lambda r: _fmt(r["power_factor"]["dpf"], 4))
        add("active power P", "kW", lambda r: _fmt(r["power_factor"]["p_w"] / 1e3, 5))
    header = ("metric", "unit", [r["segment"] for r in rows])
    w0 = max(len(header[0]), *(len(l[0]) for l in lines))
    w1 = max(len(header[1]), *(len(l[1]) for l in lines))
    wc = [max(len(header[2][j]), *(len(l[2][j]) for l in lines)) for j in range(len(rows))]

    def fmt_line(a: str, b: str, vals: list[str]) -> str:
        return "  ".join([a.ljust(w0), b.ljust(w1), *(v.rjust(w) for v, w in zip(vals, wc))]).rstrip()

    text = [fmt_line(*header), "  ".join(["-" * w0, "-" * w1, *("-" * w for w in wc)])]
    text += [fmt_line(*l) for l in lines]
    notes = [f"  {r['segment']}: {n}" for r in rows for n in r["notes"]]
    if notes:
        text += ["notes:", *notes]
    return "\n".join(text)


def _top_harmonics(amps: Sequence[float], n: int = 3) -> str:
    a = np.asarray(amps, dtype=float)
    if a.size < 3 or a[1] == 0:
        return "-"
    order = [h for h in np.argsort(a[2:])[::-1][:n] + 2 if a[h] >= 1e-4 * a[1]]   # from 0.01 % of I1
    return " ".join(f"{h}:{a[h] / a[1] * 100:.2g}" for h in order) or "none"


def to_jsonable(obj: Any) -> Any:
    """``obj`` with numpy scalars/arrays as Python numbers/lists and NaN/inf as None (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj
