"""Performance metrics of a logged run: DC-link overshoot, settling time and ripple, current THD,
power factor, per segment of a scenario.

The metric functions take a time vector and signal samples (numpy arrays) and a time window;
:func:`compute` reads the ``metrics`` root attribute of an HDF5 log (a JSON string, format in
``docs/metrics.md``), picks the signals it names and evaluates every metric per segment;
:func:`format_table` prints the result. Definitions follow the traction-rectifier literature:

* overshoot  σ% = (U_max − U*)/U*·100 and ΔU_max = the signed largest deviation u − U*;
* settling time: from the disturbance until the moving average of u (one ripple period, centred)
  enters and stays inside U*·(1 ± band);
* fluctuation: peak-to-peak of u over whole ripple periods at the end of the window;
* THD = √(Σ_{h=2..H} I_h²)/I_1·100 by FFT over whole fundamental cycles;
* power factor PF = P/(U_rms·I_rms) over whole fundamental cycles.

Every user mistake (no attribute, unknown signal, a window too short) raises :class:`MetricsError`.
"""
from __future__ import annotations

import json
import math
import re
from typing import Any, Sequence

import numpy as np

__all__ = ["MetricsError", "check_band", "overshoot", "settling_time", "moving_average", "fluctuation", "thd", "power_factor",
           "load_spec", "has_metrics", "read_signals", "parse_signal", "signal_refs", "compute", "format_table",
           "to_jsonable", "DEFAULTS"]

#: Defaults of the optional keys of the ``metrics`` attribute.
DEFAULTS: dict[str, Any] = {"f_grid_hz": 50.0, "ripple_hz": 100.0, "band": 0.02, "harmonics": 50, "cycles": 10,
                            "average_s": None}   # None: one ripple period, 1/ripple_hz

_KNOWN_KEYS = {"udc", "udc_ref_v", "currents", "power_factor", "grid_voltage", "iq", "segments", *DEFAULTS}
_SEGMENT_KEYS = {"name", "start", "end", "disturbance", "udc_ref_v"}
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


# -- DC-link voltage --------------------------------------------------------------------------------

def overshoot(t: np.ndarray, u: np.ndarray, ref: float, t0: float, t1: float) -> dict[str, float]:
    """Largest deviation of ``u`` from ``ref`` in [t0, t1] (t0 = the disturbance), on the raw samples.

    Returns ``du_max_v``: the signed deviation u − ref of largest magnitude (negative for a dip), in V;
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
    return {"du_max_v": float(dev[k]), "du_max_pct": float(dev[k] / ref * 100.0),
            "sigma_pct": float((umax - ref) / ref * 100.0), "u_max_v": umax, "u_min_v": float(np.min(uw)),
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
    return {"pp_v": pp, "pp_pct": pp / base * 100.0, "mean_v": mean, "ripple_factor_pct": pp / (2 * mean) * 100.0,
            "max_v": float(np.max(uw)), "min_v": float(np.min(uw)), "periods": info["cycles"],
            "start_s": info["start_s"], "end_s": info["end_s"], "resampled": info["resampled"]}


# -- grid current and power ---------------------------------------------------------------------------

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

_SIGNAL_RE = re.compile(r"^(?P<name>[^\[\]]+?)(?:\[(?P<col>\d+)\])?$")


def parse_signal(ref: str) -> tuple[str, int | None]:
    """``'block/path.port[k]'`` → (``'block/path/port'``, k); the ``[k]`` suffix is optional, and a name
    already written with slashes only (``'block/port'``) is taken as the dataset path."""
    m = _SIGNAL_RE.match(ref.strip()) if isinstance(ref, str) else None
    if not m:
        raise MetricsError(f"bad signal name {ref!r}: expected 'block/path.port' or 'block/path.port[k]'")
    name = m.group("name")
    last = name.rpartition("/")[2]
    if "." in last:
        block, _, port = name.rpartition(".")
        name = f"{block}/{port}"
    return name, (int(m.group("col")) if m.group("col") is not None else None)


def _number(spec: dict, key: str, positive: bool = True) -> float:
    value = spec[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MetricsError(f"metrics: '{key}' must be a number, got {value!r}")
    if positive and value <= 0:
        raise MetricsError(f"metrics: '{key}' must be positive, got {value!r}")
    return float(value)


def _signal_list(value: Any, key: str) -> list[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise MetricsError(f"metrics: '{key}' must be a signal name or a list of them, got {value!r}")
    return list(value)


def check_band(band: float) -> float:
    """``band`` as a float, or :class:`MetricsError` unless 0 < band < 1 (a fraction of U*)."""
    try:
        value = float(band)
    except (TypeError, ValueError):
        raise MetricsError(f"the settling band must be a number, got {band!r}") from None
    if not 0.0 < value < 1.0:
        raise MetricsError(f"the settling band is a fraction of U*: 0 < band < 1, got {band!r}")
    return value


def load_spec(h5_path: str, attr: Any = None) -> dict[str, Any]:
    """Read and check the ``metrics`` root attribute of ``h5_path`` (or parse ``attr`` when given).

    Returns the spec with defaults filled in: ``currents`` as {label: signal}, ``iq`` as a list,
    ``segments`` as a (possibly empty) list of {name, start, end (None: the end of the run), disturbance,
    udc_ref_v}. Raises :class:`MetricsError` for a missing attribute, bad JSON or a bad key.
    """
    if attr is None:
        import h5py
        with h5py.File(h5_path, "r") as fh:
            if "metrics" not in fh.attrs:
                raise MetricsError("the log has no 'metrics' attribute (its diagram has no metrics: section)")
            attr = fh.attrs["metrics"]
    if isinstance(attr, bytes):
        attr = attr.decode()
    if isinstance(attr, str):
        try:
            spec = json.loads(attr)
        except json.JSONDecodeError as exc:
            raise MetricsError(f"the 'metrics' attribute is not valid JSON: {exc}") from None
    else:
        spec = attr
    if not isinstance(spec, dict):
        raise MetricsError(f"the 'metrics' attribute must be a JSON object, got {type(spec).__name__}")
    if not spec:
        raise MetricsError("the log's 'metrics' attribute is empty (its diagram has no metrics: section)")
    unknown = sorted(set(spec) - _KNOWN_KEYS)
    if unknown:
        raise MetricsError(f"metrics: unknown key(s) {', '.join(map(repr, unknown))} (known: "
                           f"{', '.join(sorted(_KNOWN_KEYS))})")
    out: dict[str, Any] = {**DEFAULTS, **spec}
    for key in ("f_grid_hz", "ripple_hz", "band"):
        out[key] = _number(out, key)
    if out["average_s"] is None:
        out["average_s"] = 1.0 / out["ripple_hz"]
    out["average_s"] = _number(out, "average_s", positive=False)
    for key in ("harmonics", "cycles"):
        v, least = out[key], (2 if key == "harmonics" else 1)
        if isinstance(v, float) and v.is_integer():
            v = int(v)                           # an expression evaluated to 10.0
        if isinstance(v, bool) or not isinstance(v, int) or v < least:
            raise MetricsError(f"metrics: '{key}' must be an integer >= {least}, got {out[key]!r}")
        out[key] = v
    if out.get("udc") is not None:
        if not isinstance(out["udc"], str):
            raise MetricsError(f"metrics: 'udc' must be a signal name, got {out['udc']!r}")
        if "udc_ref_v" not in out:
            raise MetricsError("metrics: 'udc' is given without 'udc_ref_v' (the DC-link reference in V)")
    if "udc_ref_v" in out:
        out["udc_ref_v"] = _number(out, "udc_ref_v")
    cur = out.get("currents", {})
    if isinstance(cur, (str, list)):
        cur = {name: name for name in _signal_list(cur, "currents")}
    if not isinstance(cur, dict) or not all(isinstance(v, str) for v in cur.values()):
        raise MetricsError(f"metrics: 'currents' must map labels to signal names, got {cur!r}")
    out["currents"] = {str(k): v for k, v in cur.items()}
    pf = out.get("power_factor")
    if pf is not None and (not isinstance(pf, dict) or set(pf) != {"voltage", "current"}
                           or not all(isinstance(v, str) for v in pf.values())):
        raise MetricsError(f"metrics: 'power_factor' must be {{\"voltage\": SIGNAL, \"current\": SIGNAL}}, got {pf!r}")
    if out.get("grid_voltage") is not None and not isinstance(out["grid_voltage"], str):
        raise MetricsError(f"metrics: 'grid_voltage' must be a signal name, got {out['grid_voltage']!r}")
    out["iq"] = _signal_list(out.get("iq", []), "iq")
    out["segments"] = _segments(out.get("segments") or [])
    for _, ref in signal_refs(out):
        parse_signal(ref)
    return out


def _segments(raw: Any) -> list[dict[str, Any]]:
    if not isinstance(raw, list):
        raise MetricsError(f"metrics: 'segments' must be a list, got {raw!r}")
    segs = []
    for k, s in enumerate(raw):
        if not isinstance(s, dict) or "start" not in s:
            raise MetricsError(f"metrics: segment {k + 1} must be an object with at least 'start', got {s!r}")
        bad = sorted(set(s) - _SEGMENT_KEYS)
        if bad:
            raise MetricsError(f"metrics: segment {k + 1}: unknown key(s) {', '.join(map(repr, bad))} "
                               f"(known: {', '.join(sorted(_SEGMENT_KEYS))})")
        name = str(s.get("name", f"segment {k + 1}"))
        seg = {"name": name, "start": _number(s, "start", positive=False)}
        nxt = raw[k + 1].get("start") if k + 1 < len(raw) and isinstance(raw[k + 1], dict) else None
        seg["end"] = _number(s, "end", positive=False) if s.get("end") is not None else \
            (float(nxt) if isinstance(nxt, (int, float)) else None)
        seg["disturbance"] = _number(s, "disturbance", positive=False) if s.get("disturbance") is not None \
            else seg["start"]
        seg["udc_ref_v"] = _number(s, "udc_ref_v") if s.get("udc_ref_v") is not None else None
        if seg["end"] is not None and seg["end"] <= seg["start"]:
            raise MetricsError(f"metrics: segment '{name}' ends at {seg['end']:g} s, not after its start "
                               f"{seg['start']:g} s")
        if seg["disturbance"] < seg["start"] or (seg["end"] is not None and seg["disturbance"] >= seg["end"]):
            raise MetricsError(f"metrics: segment '{name}': the disturbance at {seg['disturbance']:g} s is outside "
                               f"the segment")
        segs.append(seg)
    return segs


def signal_refs(spec: dict[str, Any]) -> list[tuple[str, str]]:
    """Every (key, signal name) the spec names, e.g. ('currents.primary', 'xfmr.i_primary')."""
    refs: list[tuple[str, str]] = []
    if spec.get("udc"):
        refs.append(("udc", spec["udc"]))
    refs += [(f"currents.{k}", v) for k, v in spec.get("currents", {}).items()]
    if spec.get("power_factor"):
        refs += [(f"power_factor.{k}", spec["power_factor"][k]) for k in ("voltage", "current")]
    if spec.get("grid_voltage"):
        refs.append(("grid_voltage", spec["grid_voltage"]))
    refs += [(f"iq[{k}]", v) for k, v in enumerate(spec.get("iq", []))]
    return refs


def has_metrics(h5_path: str) -> bool:
    """Whether the log carries a non-empty ``metrics`` root attribute (h5log writes ``'{}'`` for a
    diagram without a ``metrics:`` section; that counts as none)."""
    import h5py
    with h5py.File(h5_path, "r") as fh:
        if "metrics" not in fh.attrs:
            return False
        attr = fh.attrs["metrics"]
    if isinstance(attr, bytes):
        attr = attr.decode()
    return not (isinstance(attr, str) and attr.strip() in ("", "{}", "null"))


def read_signals(h5_path: str, refs: Sequence[tuple[str, str]]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read ``/time`` and the named signals (only those): (time, {signal name: 1-D samples}).

    ``refs`` are (key, signal name) pairs as :func:`signal_refs` gives; the key only labels errors.
    """
    import h5py
    out: dict[str, np.ndarray] = {}
    with h5py.File(h5_path, "r") as fh:
        if "time" not in fh:
            raise MetricsError("the log has no /time dataset")
        time = fh["time"][()]
        group = fh["signals"] if "signals" in fh else None
        for key, ref in refs:
            if ref in out:
                continue
            path, col = parse_signal(ref)
            ds = group.get(path) if group is not None else None
            if not isinstance(ds, h5py.Dataset):
                names: list[str] = []
                if group is not None:
                    group.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
                have = ", ".join(sorted(names)) or "no signals"
                raise MetricsError(f"signal '{ref}' ({key}) is not in the log (it has: {have})")
            data = ds[()]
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
    f1, cycles = spec["f_grid_hz"], spec["cycles"]
    ss0 = max(start, dist, end - cycles / f1)  # steady state: the last cycles, after the disturbance
    row: dict[str, Any] = {"segment": name, "start_s": start, "end_s": end, "disturbance_s": dist,
                           "udc": None, "thd": {}, "power_factor": None, "notes": []}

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

    if spec.get("udc"):
        u = sig[spec["udc"]]
        row["udc"] = {"signal": spec["udc"], "ref_v": ref, "band": spec["band"], "average_s": spec["average_s"],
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

    ``band`` (a fraction of U*, 0 < band < 1) replaces the attribute's settling band, as
    ``blocksim metrics --band`` does; None keeps it.

    Returns one row per segment (when ``segments`` and the attribute lists some) followed by a row for
    the whole run (disturbance at its start). Transient metrics (overshoot, settling time) run from the
    segment's disturbance to its end; steady-state ones (fluctuation, THD, PF) over the last ``cycles``
    fundamental cycles of the segment that follow the disturbance. Row keys: ``segment``, ``start_s``,
    ``end_s``, ``disturbance_s``, ``udc`` (None or {signal, ref_v, band, average_s, overshoot,
    settling_time_s, fluctuation}), ``thd`` ({label: thd() result + signal}), ``power_factor`` (None or
    power_factor() result + voltage, current), ``notes``.
    """
    spec = load_spec(h5_path)
    if band is not None:
        spec["band"] = check_band(band)
    time, sig = read_signals(h5_path, [r for r in signal_refs(spec) if not r[0].startswith(("iq", "grid_voltage"))])
    if time.size < 2:
        raise MetricsError(f"the log holds {time.size} sample(s)")
    t_first, t_last = float(time[0]), float(time[-1])
    ref = spec.get("udc_ref_v")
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
                            seg["udc_ref_v"] or ref, end >= t_last - 1e-12)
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
    u0 = next((r["udc"] for r in rows if r["udc"]), None)
    if u0:
        band = f"{u0['band'] * 100:g} %"
        avg = f"{u0['average_s'] * 1e3:g} ms avg"
        add("u_dc reference U*", "V", lambda r: _fmt(r["udc"]["ref_v"], 6))
        add("u_dc mean (steady state)", "V", lambda r: _fmt(r["udc"]["fluctuation"]["mean_v"], 6))
        add("max deviation dU_max (signed)", "V", lambda r: _fmt(r["udc"]["overshoot"]["du_max_v"]))
        add("max deviation dU_max (signed)", "%", lambda r: _fmt(r["udc"]["overshoot"]["du_max_pct"], 3))
        add("overshoot sigma (U_max-U*)/U*", "%", lambda r: _fmt(r["udc"]["overshoot"]["sigma_pct"], 3))
        add(f"settling time (+-{band}, {avg})", "s", lambda r: _fmt(r["udc"]["settling_time_s"]))
        add("fluctuation dU_pp", "V", lambda r: _fmt(r["udc"]["fluctuation"]["pp_v"]))
        add("fluctuation dU_pp / U*", "%", lambda r: _fmt(r["udc"]["fluctuation"]["pp_pct"], 3))
        add("ripple periods used", "-", lambda r: str(r["udc"]["fluctuation"]["periods"]))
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
