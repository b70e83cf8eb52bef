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

from .helpers import port_offsets, sample_period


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

    Equations: U(t) from ``kv_rms`` at ``times_s`` (held from each time to the next with
    ``interpolation: step``, linear in between with ``linear``; the first value before the first
    time, the last after the last); u = √2·1000·U(t)·cos(2π f t + φ)·live(t);
    live = 0 for dead_start_s[j] ≤ t < dead_end_s[j]. The source is stiff (no impedance).
    """

    type_name = "supply.Catenary"
    params = {
        "times_s": Param("vector", [0.0], unit="s", table=True, doc="times of the voltage profile (increasing)"),
        "kv_rms": Param("vector", [27.5], unit="kV", min=0.0, table=True, doc="rms voltage at those times"),
        "interpolation": Param("choice", "step", choices=("step", "linear"),
                               doc="'step' (held) or 'linear' between the profile points"),
        "f_hz": Param("float", 50.0, unit="Hz", min=0.0, doc="frequency"),
        "phase_rad": Param("float", 0.0, unit="rad", doc="phase at t = 0 (of a cosine)"),
        "dead_start_s": Param("vector", [], unit="s", table=True, doc="start of each neutral section"),
        "dead_end_s": Param("vector", [], unit="s", table=True, doc="end of each neutral section"),
    }
    outputs = {
        "u": Out(width=1, unit="V", doc="instantaneous voltage"),
        "u_rms_kv": Out(width=1, unit="kV", doc="rms value of the profile (0 in a neutral section)"),
        "live": Out(width=1, doc="1 outside the neutral sections, 0 inside"),
    }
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
        m = int(p[_CAT_M])
        kv = p[4 + m]
        for j in range(1, m):
            if t >= p[4 + j]:
                kv = p[4 + m + j]
            elif p[_CAT_LINEAR] > 0.0 and t >= p[3 + j]:
                t0 = p[3 + j]
                kv = p[3 + m + j] + (p[4 + m + j] - p[3 + m + j]) * (t - t0) / (p[4 + j] - t0)
        q0 = 4 + 2 * m
        q = int(p[q0])
        live = 1.0
        for j in range(q):
            if p[q0 + 1 + j] <= t < p[q0 + 1 + q + j]:
                live = 0.0
        y[_CAT_U] = math.sqrt(2.0) * 1000.0 * kv * math.cos(2.0 * math.pi * p[_CAT_F] * t + p[_CAT_PHASE]) * live
        y[_CAT_U_RMS] = kv * live
        y[_CAT_LIVE] = live


# positions in Catenary's p (the head of its pack(); the profile and the sections follow) and y
_CAT_F, _CAT_PHASE, _CAT_LINEAR, _CAT_M = range(4)
_CAT_U, _CAT_U_RMS, _CAT_LIVE = port_offsets(Catenary.outputs, "u", "u_rms_kv", "live")


# sequencer states
_RUN, _RAMP_DOWN, _OPEN, _WAIT_LOCK, _RAMP_REF, _RAMP_LOAD = 0.0, 1.0, 2.0, 3.0, 4.0, 5.0


@register
class NeutralSectionSequencer(Block):
    """Neutral-section passing (and start-up) of one power unit: load ramp-down, pulse block,
    breaker open, re-close, wait for PLL lock, pulse release, reference ramp, load ramp-up.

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
        "dead_start_s": Param("vector", [], unit="s", table=True, doc="start of each neutral section"),
        "dead_end_s": Param("vector", [], unit="s", table=True, doc="end of each neutral section"),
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
    inputs = {"udc": In(width=1, feedthrough=False, doc="measured DC-link voltage, V (start of the reference ramp)"),
              "eps": In(width=1, feedthrough=False, doc="PLL phase error (normalised q voltage), for the lock test")}
    outputs = {
        "vcb": Out(width=1, doc="main breaker closed (1) / open (0)"),
        "pulses": Out(width=1, doc="converter pulses released (1) / blocked (0)"),
        "power_scale": Out(width=1, doc="fraction of the traction/braking power allowed, 0…1"),
        "udc_ref_v": Out(width=1, unit="V", doc="DC-link voltage reference"),
        "hold": Out(width=1, doc="1 while the controllers must hold (pulses blocked)"),
        "state": Out(width=1, doc="0 run, 1 ramp-down, 2 open, 3 wait for lock, 4 reference ramp, 5 load ramp"),
        "open": Out(width=1, doc="1 while the breaker is open (to hold the PLL)"),
    }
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
                v["lock_time_s"], v["udc_ramp_v_s"], v["load_ramp_s"], sample_period(self), float(a.size)]
        return np.concatenate([head, a, b])

    def initial_z(self, seed):
        # z = [state, next section index, timer, reference, power scale]
        if self.values["start_locked"]:
            return np.array([_RUN, 0.0, 0.0, self.values["udc_ref_v"], 1.0])
        return np.array([_WAIT_LOCK, 0.0, 0.0, self.values["udc_ref_v"], 0.0])

    @staticmethod
    def output(t, x, z, u, p, y):
        s = z[_SEQ_STATE]
        y[_SEQ_Y_VCB] = 0.0 if s == _OPEN else 1.0
        blocked = s == _OPEN or s == _WAIT_LOCK
        y[_SEQ_Y_PULSES] = 0.0 if blocked else 1.0
        y[_SEQ_Y_POWER_SCALE] = z[_SEQ_SCALE]
        y[_SEQ_Y_UDC_REF] = z[_SEQ_REF]
        y[_SEQ_Y_HOLD] = 1.0 if blocked else 0.0
        y[_SEQ_Y_STATE] = s
        y[_SEQ_Y_OPEN] = 1.0 - y[_SEQ_Y_VCB]

    # p = [ref, ramp_down, open_lead, close_delay, lock_eps, lock_time, ramp_rate, load_ramp, Ts, q,
    #      start[q], end[q]]
    @staticmethod
    def update(t, x, z, u, p, y):
        ts = p[_SEQ_T]
        q = int(p[_SEQ_Q])
        j = int(z[_SEQ_NEXT])
        s = z[_SEQ_STATE]
        tn = t + ts                       # the state computed here is the one of the next hit
        t_open = math.inf
        t_close = math.inf
        if j < q:
            t_open = p[_SEQ_STARTS + j] - p[_SEQ_OPEN_LEAD]
            t_close = p[_SEQ_STARTS + q + j] + p[_SEQ_CLOSE_DELAY]
        if s == _RUN or s == _RAMP_LOAD or s == _RAMP_DOWN:
            if tn >= t_open:
                z[_SEQ_STATE] = _OPEN
                z[_SEQ_SCALE] = 0.0
            elif tn >= t_open - p[_SEQ_RAMP_DOWN]:
                z[_SEQ_STATE] = _RAMP_DOWN
                lim = (t_open - tn) / p[_SEQ_RAMP_DOWN] if p[_SEQ_RAMP_DOWN] > 0.0 else 0.0
                z[_SEQ_SCALE] = min(z[_SEQ_SCALE], lim)
            elif s == _RAMP_LOAD:
                z[_SEQ_SCALE] = z[_SEQ_SCALE] + ts / p[_SEQ_LOAD_RAMP] if p[_SEQ_LOAD_RAMP] > 0.0 else 1.0
                if z[_SEQ_SCALE] >= 1.0:
                    z[_SEQ_SCALE] = 1.0
                    z[_SEQ_STATE] = _RUN
        elif s == _OPEN:
            if tn >= t_close:
                z[_SEQ_STATE] = _WAIT_LOCK
                z[_SEQ_NEXT] = j + 1.0
                z[_SEQ_TIMER] = 0.0
        elif s == _WAIT_LOCK:
            if abs(u[_SEQ_U_EPS]) < p[_SEQ_LOCK_EPS]:
                z[_SEQ_TIMER] += ts
            else:
                z[_SEQ_TIMER] = 0.0
            if z[_SEQ_TIMER] >= p[_SEQ_LOCK_TIME]:
                z[_SEQ_STATE] = _RAMP_REF
                z[_SEQ_REF] = min(u[_SEQ_U_UDC], p[_SEQ_UDC_REF])
        elif s == _RAMP_REF:
            z[_SEQ_REF] += p[_SEQ_RAMP_RATE] * ts
            if z[_SEQ_REF] >= p[_SEQ_UDC_REF]:
                z[_SEQ_REF] = p[_SEQ_UDC_REF]
                z[_SEQ_STATE] = _RAMP_LOAD


# positions in the sequencer's p (the order of its pack()), z (see initial_z), u and y
(_SEQ_UDC_REF, _SEQ_RAMP_DOWN, _SEQ_OPEN_LEAD, _SEQ_CLOSE_DELAY, _SEQ_LOCK_EPS, _SEQ_LOCK_TIME, _SEQ_RAMP_RATE,
 _SEQ_LOAD_RAMP, _SEQ_T, _SEQ_Q, _SEQ_STARTS) = range(11)
_SEQ_STATE, _SEQ_NEXT, _SEQ_TIMER, _SEQ_REF, _SEQ_SCALE = range(5)
_SEQ_U_UDC, _SEQ_U_EPS = port_offsets(NeutralSectionSequencer.inputs, "udc", "eps")
(_SEQ_Y_VCB, _SEQ_Y_PULSES, _SEQ_Y_POWER_SCALE, _SEQ_Y_UDC_REF, _SEQ_Y_HOLD, _SEQ_Y_STATE,
 _SEQ_Y_OPEN) = port_offsets(NeutralSectionSequencer.outputs, "vcb", "pulses", "power_scale", "udc_ref_v", "hold",
                             "state", "open")
