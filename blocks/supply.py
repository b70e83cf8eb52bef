"""The railway supply: the catenary (a 50 Hz source with a voltage profile and neutral
sections) and the neutral-section sequencer that takes a train's converters through one.

Neutral sections are given as intervals of dead catenary, ``[dead_start_s[j], dead_end_s[j])``;
the catenary is dead inside them and the sequencer, which knows the same intervals (a train
knows where the sections are), opens the main breaker before each and restarts after it.
"""
from __future__ import annotations

import math

import numpy as np

from blocksim.block import CONTINUOUS, INHERITED, Block, In, Out, Param, ParamError
from blocksim.registry import register

from .discrete import _period


def _sections(values: dict) -> tuple[np.ndarray, np.ndarray]:
    a = np.atleast_1d(np.asarray(values["dead_start_s"], dtype=float))
    b = np.atleast_1d(np.asarray(values["dead_end_s"], dtype=float))
    if a.size != b.size:
        raise ParamError(f"parameters 'dead_start_s' and 'dead_end_s' must have the same length "
                         f"({a.size} and {b.size})")
    if np.any(b < a):
        raise ParamError("parameter 'dead_end_s': every neutral section must end after it starts")
    if a.size > 1 and np.any(np.diff(a) <= 0):
        raise ParamError("parameter 'dead_start_s' must be strictly increasing")
    return a, b


@register
class Catenary(Block):
    """Catenary voltage: a 50 Hz sinusoid whose rms value follows a time profile, dead inside
    the neutral sections.

    | port | direction | width | feedthrough | description |
    |---|---|---|---|---|
    | u | out | 1 | | instantaneous voltage, V |
    | u_rms_kv | out | 1 | | rms value of the profile, kV (0 in a neutral section) |
    | live | out | 1 | | 1 outside the neutral sections, 0 inside |

    Equations: U(t) from ``kv_rms`` at ``times_s`` (held from each time to the next with
    ``interpolation: step``, linear in between with ``linear``; the first value before the first
    time, the last after the last); u = √2·1000·U(t)·cos(2π f t + φ)·live(t);
    live = 0 for dead_start_s[j] ≤ t < dead_end_s[j]. The source is stiff (no impedance).
    """

    type_name = "supply.Catenary"
    params = {
        "times_s": Param("vector", [0.0], unit="s", doc="times of the voltage profile (increasing)"),
        "kv_rms": Param("vector", [27.5], unit="kV", min=0.0, doc="rms voltage at those times"),
        "interpolation": Param("choice", "step", choices=("step", "linear"), structural=True,
                               doc="'step' (held) or 'linear' between the profile points"),
        "f_hz": Param("float", 50.0, unit="Hz", min=0.0, doc="frequency"),
        "phase_rad": Param("float", 0.0, unit="rad", doc="phase at t = 0 (of a cosine)"),
        "dead_start_s": Param("vector", [], unit="s", doc="start of each neutral section"),
        "dead_end_s": Param("vector", [], unit="s", doc="end of each neutral section"),
    }
    outputs = {"u": Out(width=1, unit="V", doc="voltage"), "u_rms_kv": Out(width=1, unit="kV", doc="rms voltage"),
               "live": Out(width=1, doc="1 outside neutral sections")}
    sample_time = CONTINUOUS

    def __init__(self, name, values):
        super().__init__(name, values)
        t = np.atleast_1d(values["times_s"])
        if t.size == 0 or t.size != np.atleast_1d(values["kv_rms"]).size:
            raise ParamError(f"parameters 'times_s' and 'kv_rms' must have the same, nonzero length "
                             f"({t.size} and {np.atleast_1d(values['kv_rms']).size})")
        if t.size > 1 and np.any(np.diff(t) <= 0):
            raise ParamError("parameter 'times_s' must be strictly increasing")
        _sections(values)

    def pack(self):
        v = self.values
        a, b = _sections(v)
        t = np.atleast_1d(v["times_s"]).astype(float)
        lin = 1.0 if v["interpolation"] == "linear" else 0.0
        return np.concatenate([[v["f_hz"], v["phase_rad"], lin, float(t.size)], t,
                               np.atleast_1d(v["kv_rms"]).astype(float), [float(a.size)], a, b])

    # p = [f, phase, linear, m, times[m], kv[m], q, start[q], end[q]]
    @staticmethod
    def output(t, x, z, u, p, y):
        m = int(p[3])
        kv = p[4 + m]
        for j in range(1, m):
            if t >= p[4 + j]:
                kv = p[4 + m + j]
            elif p[2] > 0.0 and t >= p[3 + j]:
                t0 = p[3 + j]
                kv = p[3 + m + j] + (p[4 + m + j] - p[3 + m + j]) * (t - t0) / (p[4 + j] - t0)
        q0 = 4 + 2 * m
        q = int(p[q0])
        live = 1.0
        for j in range(q):
            if p[q0 + 1 + j] <= t < p[q0 + 1 + q + j]:
                live = 0.0
        y[0] = math.sqrt(2.0) * 1000.0 * kv * math.cos(2.0 * math.pi * p[0] * t + p[1]) * live
        y[1] = kv * live
        y[2] = live


# sequencer states
_RUN, _RAMP_DOWN, _OPEN, _WAIT_LOCK, _RAMP_REF, _RAMP_LOAD = 0.0, 1.0, 2.0, 3.0, 4.0, 5.0


@register
class NeutralSectionSequencer(Block):
    """Neutral-section passing (and start-up) of one power unit: load ramp-down, pulse block,
    breaker open, re-close, wait for PLL lock, pulse release, reference ramp, load ramp-up.

    | port | direction | width | feedthrough | description |
    |---|---|---|---|---|
    | udc | in | 1 | no | measured DC-link voltage, V (start of the reference ramp) |
    | eps | in | 1 | no | PLL phase error (normalised q voltage), for the lock test |
    | vcb | out | 1 | | main breaker closed (1) / open (0) |
    | pulses | out | 1 | | converter pulses released (1) / blocked (0) |
    | power_scale | out | 1 | | fraction of the traction/braking power allowed, 0…1 |
    | udc_ref_v | out | 1 | | DC-link voltage reference, V |
    | hold | out | 1 | | 1 while the controllers must hold (pulses blocked) |
    | state | out | 1 | | 0 run, 1 ramp-down, 2 open, 3 wait for lock, 4 reference ramp, 5 load ramp |
    | open | out | 1 | | 1 while the breaker is open (to hold the PLL) |

    Equations (the sequence) for neutral section j (dead on [s_j, e_j)): from s_j − open_lead_s − ramp_down_s
    the power scale falls linearly to 0 at t_open = s_j − open_lead_s; then pulses are blocked
    and the breaker opens; at e_j + close_delay_s the breaker closes; once |eps| < lock_eps
    for lock_time_s the pulses are released, the reference starts at the measured u_dc and
    ramps at udc_ramp_v_s to udc_ref_v; then the power scale ramps back to 1 in load_ramp_s.
    A run starts in 'wait for lock' with the breaker closed and pulses blocked (the DC link
    precharged through the diodes or by its initial voltage), so start-up is the same
    restart. Discrete: give it the controller's ``sample_time``.
    """

    type_name = "supply.NeutralSectionSequencer"
    params = {
        "dead_start_s": Param("vector", [], unit="s", doc="start of each neutral section"),
        "dead_end_s": Param("vector", [], unit="s", doc="end of each neutral section"),
        "udc_ref_v": Param("float", 3600.0, unit="V", doc="DC-link voltage reference"),
        "ramp_down_s": Param("float", 0.5, unit="s", min=0.0, doc="load ramp-down before opening"),
        "open_lead_s": Param("float", 0.1, unit="s", min=0.0, doc="breaker opens this long before the section"),
        "close_delay_s": Param("float", 0.05, unit="s", min=0.0, doc="breaker closes this long after it"),
        "lock_eps": Param("float", 0.05, min=0.0, doc="PLL locked when |eps| stays below this"),
        "lock_time_s": Param("float", 0.02, unit="s", min=0.0, doc="for this long"),
        "udc_ramp_v_s": Param("float", 3000.0, unit="V/s", min=1e-9, doc="reference ramp rate after a restart"),
        "load_ramp_s": Param("float", 0.5, unit="s", min=0.0, doc="load ramp-up after the reference is reached"),
        "start_locked": Param("bool", False, doc="start running (pulses released, full load) instead of "
                                                 "waiting for lock"),
    }
    inputs = {"udc": In(width=1, feedthrough=False, doc="DC-link voltage, V"),
              "eps": In(width=1, feedthrough=False, doc="PLL phase error")}
    outputs = {"vcb": Out(width=1), "pulses": Out(width=1), "power_scale": Out(width=1),
               "udc_ref_v": Out(width=1, unit="V"), "hold": Out(width=1), "state": Out(width=1),
               "open": Out(width=1)}
    discrete_states = True
    sample_time = INHERITED

    def __init__(self, name, values):
        super().__init__(name, values)
        _sections(values)
        self.n_z = 5

    def pack(self):
        v = self.values
        a, b = _sections(v)
        head = [v["udc_ref_v"], v["ramp_down_s"], v["open_lead_s"], v["close_delay_s"], v["lock_eps"],
                v["lock_time_s"], v["udc_ramp_v_s"], v["load_ramp_s"], _period(self), float(a.size)]
        return np.concatenate([head, a, b])

    def initial_z(self, seed):
        # z = [state, next section index, timer, reference, power scale]
        if self.values["start_locked"]:
            return np.array([_RUN, 0.0, 0.0, self.values["udc_ref_v"], 1.0])
        return np.array([_WAIT_LOCK, 0.0, 0.0, self.values["udc_ref_v"], 0.0])

    @staticmethod
    def output(t, x, z, u, p, y):
        s = z[0]
        y[0] = 0.0 if s == _OPEN else 1.0
        blocked = s == _OPEN or s == _WAIT_LOCK
        y[1] = 0.0 if blocked else 1.0
        y[2] = z[4]
        y[3] = z[3]
        y[4] = 1.0 if blocked else 0.0
        y[5] = s
        y[6] = 1.0 - y[0]

    # p = [ref, ramp_down, open_lead, close_delay, lock_eps, lock_time, ramp_rate, load_ramp, Ts, q,
    #      start[q], end[q]]
    @staticmethod
    def update(t, x, z, u, p, y):
        ts = p[8]
        q = int(p[9])
        j = int(z[1])
        s = z[0]
        tn = t + ts                       # the state computed here is the one of the next hit
        t_open = math.inf
        t_close = math.inf
        if j < q:
            t_open = p[10 + j] - p[2]
            t_close = p[10 + q + j] + p[3]
        if s == _RUN or s == _RAMP_LOAD or s == _RAMP_DOWN:
            if tn >= t_open:
                z[0] = _OPEN
                z[4] = 0.0
            elif tn >= t_open - p[1]:
                z[0] = _RAMP_DOWN
                lim = (t_open - tn) / p[1] if p[1] > 0.0 else 0.0
                z[4] = min(z[4], lim)
            elif s == _RAMP_LOAD:
                z[4] = z[4] + ts / p[7] if p[7] > 0.0 else 1.0
                if z[4] >= 1.0:
                    z[4] = 1.0
                    z[0] = _RUN
        elif s == _OPEN:
            if tn >= t_close:
                z[0] = _WAIT_LOCK
                z[1] = j + 1.0
                z[2] = 0.0
        elif s == _WAIT_LOCK:
            if abs(u[1]) < p[4]:
                z[2] += ts
            else:
                z[2] = 0.0
            if z[2] >= p[5]:
                z[0] = _RAMP_REF
                z[3] = min(u[0], p[0])
        elif s == _RAMP_REF:
            z[3] += p[6] * ts
            if z[3] >= p[0]:
                z[3] = p[0]
                z[0] = _RAMP_LOAD
