"""Discrete blocks: unit delay, zero-order hold, rate transition, discrete-time integrator,
discrete transfer function, discrete state space and discrete PID controller.

Every block here has ``discrete_states = True`` and an inherited sample time by default; the
engine runs ``output`` at the block's sample hits (holding ``y`` in between) and ``update``
after every output of that hit is known.
"""
from __future__ import annotations

import math

import numpy as np

from blocksim.block import INHERITED, Block, In, Out, Param, WidthError
from blocksim.registry import register

from .helpers import (SS_A, SS_FEEDTHROUGH, SS_M, SS_N, SS_Q, copy_input, copy_input_to_state, copy_state, input_width,
                      limits, per_element, sample_period)
from .linear import StateSpaceBase, TransferFunctionBase

def ss_output(t, x, z, u, p, y):
    """Output kernel of the discrete state-space block: y = C z + D u."""
    n = int(p[SS_N])
    m = int(p[SS_M])
    q = int(p[SS_Q])
    oc = SS_A + n * n + n * m
    od = oc + q * n
    for i in range(q):
        acc = 0.0
        for j in range(n):
            acc += p[oc + i * n + j] * z[j]
        if p[SS_FEEDTHROUGH] != 0.0:
            for j in range(m):
                acc += p[od + i * m + j] * u[j]
        y[i] = acc


# -- blocks -------------------------------------------------------------------------------


@register
class UnitDelay(Block):
    """One-sample delay (Simulink's Unit Delay, 1/z).

    Equations: y(k) = z(k); z(k+1) = u(k); z(0) = x0 (a scalar, or one value per element).
    """

    type_name = "discrete.UnitDelay"
    params = {"x0": Param("vector", 0.0, doc="initial output, scalar or one per element")}
    inputs = {"u": In(feedthrough=False, doc="input")}
    outputs = {"y": Out(width="u", doc="the input of the previous sample hit")}
    discrete_states = True
    sample_time = INHERITED

    def configure(self, in_widths):
        w = input_width("x0", self.values["x0"], in_widths.get("u"))
        if w is not None:
            self.n_z = w
        return {"y": w}

    def pack(self):
        return np.zeros(0)        # x0 only sets the initial states

    def initial_z(self, seed):
        return per_element("x0", self.values["x0"], self.n_z)

    output = staticmethod(copy_state)
    update = staticmethod(copy_input_to_state)


@register
class ZeroOrderHold(Block):
    """Zero-order hold: samples the input at the block's sample hits and holds it in between.

    Equations: y(k) = u(k) at each sample hit k; the engine holds y between hits. No states.
    """

    type_name = "discrete.ZeroOrderHold"
    params = {}
    inputs = {"u": In(doc="input")}
    outputs = {"y": Out(width="u", doc="input sampled at the last hit")}
    discrete_states = True
    sample_time = INHERITED

    output = staticmethod(copy_input)


@register
class RateTransition(Block):
    """Explicit rate transition between blocks of different sample times.

    Equations: ``zoh`` (fast to slow, or same rate): y(k) = u(k) at each hit of the block's
    rate, held between hits (a zero-order hold). ``delay`` (slow to fast with deterministic
    data transfer, as Simulink's "ensure deterministic data transfer" with a delay):
    y(k) = z(k); z(k+1) = u(k); z(0) = x0 — the output is the value the source produced one
    period of the block earlier, so it never depends on when within a period the reader runs
    and it breaks algebraic loops.
    """

    type_name = "discrete.RateTransition"
    params = {
        "mode": Param("choice", "zoh", choices=("zoh", "delay"), structural=True,
                      doc="'zoh': sample and hold (feedthrough); 'delay': one-sample delay (no feedthrough)"),
        "x0": Param("vector", 0.0, doc="initial output in 'delay' mode, scalar or one per element"),
    }
    outputs = {"y": Out(width="u", doc="input transferred at the block's rate")}
    discrete_states = True
    sample_time = INHERITED

    def input_ports(self):
        return {"u": In(feedthrough=self.values["mode"] == "zoh", doc="input at the source rate")}

    def configure(self, in_widths):
        w = in_widths.get("u")
        delay = self.values["mode"] == "delay"
        if delay:
            w = input_width("x0", self.values["x0"], w)
        if w is not None:
            self.n_z = w if delay else 0
        return {"y": w}

    def pack(self):
        return np.array([1.0 if self.values["mode"] == "delay" else 0.0])

    def initial_z(self, seed):
        return per_element("x0", self.values["x0"], self.n_z)

    @staticmethod
    def output(t, x, z, u, p, y):
        if p[0] != 0.0:
            for i in range(y.size):
                y[i] = z[i]
        else:
            for i in range(y.size):
                y[i] = u[i]

    update = staticmethod(copy_input_to_state)


_INT_METHODS = ("forward", "backward", "trapezoidal")
_RESETS = ("none", "rising", "level")


@register
class Integrator(Block):
    """Discrete-time integrator (Simulink's Discrete-Time Integrator) with limits and reset.

    Equations (T the sample period, sat(v) = min(max(v, lower), upper), x(0) = initial):
    forward Euler: y(k) = sat(x(k)); x(k+1) = sat(y(k) + K·T·u(k)).
    backward Euler: y(k) = sat(x(k) + K·T·u(k)); x(k+1) = y(k).
    trapezoidal: y(k) = sat(x(k) + K·T/2·u(k)); x(k+1) = sat(y(k) + K·T/2·u(k)).
    Without limits these are y(k) = y(k-1) + K·T·u(k-1), y(k) = y(k-1) + K·T·u(k) and
    y(k) = y(k-1) + K·T/2·(u(k) + u(k-1)). When a reset occurs at hit k, y(k) = sat(initial)
    and the state update proceeds from that output (forward: x(k+1) = sat(initial + K·T·u(k))).
    'rising' resets when the reset signal goes from <= 0 (at the previous hit; 0 before the
    first) to > 0; 'level' resets at every hit where it is nonzero.
    """

    type_name = "discrete.Integrator"
    params = {
        "method": Param("choice", "forward", choices=_INT_METHODS, structural=True,
                        doc="integration method: forward Euler, backward Euler or trapezoidal"),
        "K": Param("float", 1.0, doc="gain applied to the input"),
        "initial": Param("vector", 0.0, doc="initial state, scalar or one per element"),
        "upper": Param("float", math.inf, doc="upper saturation limit of output and state"),
        "lower": Param("float", -math.inf, doc="lower saturation limit of output and state"),
        "reset": Param("choice", "none", choices=_RESETS, structural=True,
                       doc="external reset: 'none' (no reset port), 'rising' edge or nonzero 'level'"),
    }
    outputs = {"y": Out(width="u", doc="integral")}
    discrete_states = True
    sample_time = INHERITED

    def __init__(self, name, values):
        super().__init__(name, values)
        limits(values)

    def input_ports(self):
        ports = {"u": In(feedthrough=self.values["method"] != "forward", doc="integrand")}
        if self.values["reset"] != "none":
            ports["reset"] = In(feedthrough=True, doc="width 1 or n: resets the state to ``initial``")
        return ports

    def configure(self, in_widths):
        w = input_width("initial", self.values["initial"], in_widths.get("u"))
        nr = in_widths.get("reset") if self.values["reset"] != "none" else 0
        if w is not None and nr not in (None, 0, 1, w):
            raise WidthError("reset", f"input 'reset' must have width 1 or {w} (the width of 'u'), got {nr}")
        if w is not None:
            extra = 0
            if self.values["reset"] == "rising":
                extra = 1 if nr is None else nr
            self.n_z = w + extra
        return {"y": w}

    def _widths(self) -> tuple[int, int]:
        n = self.out_widths.get("y", self.in_widths.get("u", 1))
        nr = self.in_widths.get("reset", 1) if self.values["reset"] != "none" else 0
        return n, nr

    def pack(self):
        lo, hi = limits(self.values)
        n, nr = self._widths()
        kt = float(self.values["K"]) * sample_period(self)
        init = per_element("initial", self.values["initial"], n)
        head = [float(_INT_METHODS.index(self.values["method"])), float(_RESETS.index(self.values["reset"])),
                float(n), float(nr), kt, lo, hi]
        return np.concatenate([head, init])

    def initial_z(self, seed):
        n, nr = self._widths()
        z = np.zeros(n + (nr if self.values["reset"] == "rising" else 0))
        z[:n] = per_element("initial", self.values["initial"], n)
        return z

    # p = [method, reset mode, n, n_reset, K*T, lower, upper, initial[n]]
    # z = [state[n], previous reset signal[n_reset] (rising only)]
    @staticmethod
    def output(t, x, z, u, p, y):
        method = p[_INT_METHOD]
        rmode = p[_INT_RESET]
        n = int(p[_INT_N])
        nr = int(p[_INT_N_RESET])
        kt = p[_INT_KT]
        lo = p[_INT_LOWER]
        hi = p[_INT_UPPER]
        for i in range(n):
            reset = False
            if rmode != 0.0:
                j = i if nr > 1 else 0
                r = u[n + j]
                if rmode == 1.0:
                    reset = z[n + j] <= 0.0 and r > 0.0
                else:
                    reset = r != 0.0
            if reset:
                v = p[_INT_INITIAL + i]
            elif method == 0.0:
                v = z[i]
            elif method == 1.0:
                v = z[i] + kt * u[i]
            else:
                v = z[i] + 0.5 * kt * u[i]
            y[i] = min(max(v, lo), hi)

    @staticmethod
    def update(t, x, z, u, p, y):
        method = p[_INT_METHOD]
        rmode = p[_INT_RESET]
        n = int(p[_INT_N])
        nr = int(p[_INT_N_RESET])
        kt = p[_INT_KT]
        lo = p[_INT_LOWER]
        hi = p[_INT_UPPER]
        for i in range(n):
            yi = y[i]          # the output at this hit, reset and limits applied
            if method == 0.0:
                s = yi + kt * u[i]
            elif method == 1.0:
                s = yi
            else:
                s = yi + 0.5 * kt * u[i]
            z[i] = min(max(s, lo), hi)
        if rmode == 1.0:
            for j in range(nr):
                z[n + j] = u[n + j]


# positions in the integrator's p (the order of its pack())
_INT_METHOD, _INT_RESET, _INT_N, _INT_N_RESET, _INT_KT, _INT_LOWER, _INT_UPPER, _INT_INITIAL = range(8)


@register
class TransferFunction(TransferFunctionBase):
    """Discrete transfer function (Simulink's Discrete Transfer Fcn), one filter per element.

    Equations: H(z) = (b_0 z^n + … + b_n) / (a_0 z^n + … + a_n), coefficients in descending
    powers of z (``num`` is left-padded with zeros to the length of ``den``; proper:
    len(num) <= len(den); everything is divided by a_0). Realised per element as a direct
    form II transposed filter with n states s_1…s_n (initially zero):
    y(k) = b_0 u(k) + s_1(k); s_i(k+1) = s_{i+1}(k) + b_i u(k) - a_i y(k) (s_{n+1} = 0),
    i.e. y(k) = Σ b_i u(k-i) - Σ_{i>=1} a_i y(k-i) (scipy.signal.lfilter(b, a)). The input
    feeds through iff num has a term of the degree of den (b_0 != 0 after padding).
    The lengths of ``num``/``den`` fix the number of states; their values can change at run time.
    """

    type_name = "discrete.TransferFunction"
    variable = "z"
    params = {
        "num": Param("vector", [1.0], doc="numerator coefficients, descending powers of z"),
        "den": Param("vector", [1.0, 0.5], doc="denominator coefficients, descending powers of z"),
    }
    discrete_states = True
    sample_time = INHERITED

    def pack(self):
        b, a, _ = self.coefficients()
        return np.concatenate([[float(b.size - 1)], b, a[1:]])

    # p = [n, b_0 … b_n, a_1 … a_n]; z = n states per element
    # The order comes from z.size (a constant in the compiled schedule), not from p, so the
    # loops unroll; p[0] still records it for readers of the packed array.
    @staticmethod
    def output(t, x, z, u, p, y):
        n = y.size
        m = z.size // n
        b0 = p[1]
        for c in range(n):
            acc = 0.0
            if m > 0:
                acc = z[c * m]
            if b0 != 0.0:
                acc += b0 * u[c]
            y[c] = acc

    @staticmethod
    def update(t, x, z, u, p, y):
        n = u.size
        m = z.size // n if n > 0 else 0
        if m == 0:
            return
        b0 = p[1]
        for c in range(u.size):
            base = c * m
            uc = u[c]
            yc = z[base]
            if b0 != 0.0:
                yc += b0 * uc
            for i in range(m - 1):
                z[base + i] = z[base + i + 1] + p[2 + i] * uc - p[2 + m + i] * yc
            z[base + m - 1] = p[1 + m] * uc - p[1 + 2 * m] * yc


@register
class StateSpace(StateSpaceBase):
    """Discrete state-space model (Simulink's Discrete State-Space).

    Equations: y(k) = C s(k) + D u(k); s(k+1) = A s(k) + B u(k); s(0) = x0.
    A is n×n, B n×m, C q×n, D q×m (a scalar D = 0 means zeros). ``u`` has width m (the
    columns of B) and feeds through iff D has a nonzero entry; ``y`` has width q (the rows
    of C). The block keeps 2n discrete states: s, then n scratch entries the update uses to
    avoid allocating.
    """

    type_name = "discrete.StateSpace"
    scratch_per_state = 1
    discrete_states = True
    sample_time = INHERITED

    def initial_z(self, seed):
        n = np.asarray(self.values["A"]).shape[0]
        z = np.zeros(2 * n)
        z[:n] = per_element("x0", self.values["x0"], n)
        return z

    output = staticmethod(ss_output)

    # p = [n, m, q, feedthrough, A, B, C, D]; z = [s[n], scratch[n]]
    @staticmethod
    def update(t, x, z, u, p, y):
        n = int(p[SS_N])
        m = int(p[SS_M])
        oa = SS_A
        ob = oa + n * n
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += p[oa + i * n + j] * z[j]
            for j in range(m):
                acc += p[ob + i * m + j] * u[j]
            z[n + i] = acc
        for i in range(n):
            z[i] = z[n + i]


_ANTI_WINDUP = ("none", "clamping", "back-calculation")


@register
class PID(Block):
    """Discrete PID controller, parallel form, with output limits and anti-windup.

    Equations: C(z) = kp + ki·T/(z-1) + kd·N/(1 + N·T/(z-1)), T the sample period (forward
    Euler integrator and derivative filter). With integrator state I (I(0) = initial) and
    filter state F (F(0) = 0): d(k) = N·(kd·e(k) - F(k)); v(k) = kp·e(k) + I(k) + d(k);
    u(k) = sat(v(k)) = min(max(v, lower), upper); F(k+1) = F(k) + T·d(k);
    I(k+1) = I(k) + T·g(k) with g = ki·e for 'none'; for 'clamping' g = 0 when v != u and
    (v - u)·ki·e > 0 (saturated and the error drives further into saturation), else ki·e;
    for 'back-calculation' g = ki·e + kb·(u - v). The filter is stable for N·T < 2.
    With a level reset, while reset > 0.5: I = F = 0 in the output and I(k+1), F(k+1) computed
    from zero (the controller restarts from rest when the reset is released).
    """

    type_name = "discrete.PID"
    params = {
        "kp": Param("float", 1.0, doc="proportional gain"),
        "ki": Param("float", 0.0, unit="1/s", doc="integral gain"),
        "kd": Param("float", 0.0, unit="s", doc="derivative gain"),
        "N": Param("float", 100.0, min=0.0, unit="1/s", doc="derivative filter coefficient"),
        "upper": Param("float", math.inf, doc="upper output limit"),
        "lower": Param("float", -math.inf, doc="lower output limit"),
        "anti_windup": Param("choice", "none", choices=_ANTI_WINDUP, structural=True,
                             doc="integrator anti-windup: 'none', 'clamping' or 'back-calculation'"),
        "kb": Param("float", 1.0, unit="1/s", doc="back-calculation gain"),
        "initial": Param("vector", 0.0, doc="initial integrator state, scalar or one per element"),
        "external_reset": Param("choice", "none", choices=("none", "level"), structural=True,
                                doc="'level': a 'reset' input; while it is > 0.5 the integrator and filter "
                                    "states are zero (Simulink's level reset)"),
    }
    inputs = {"e": In(doc="error (setpoint - measurement), one controller per element")}
    outputs = {"u": Out(width="e", doc="control signal")}
    discrete_states = True
    sample_time = INHERITED

    def __init__(self, name, values):
        super().__init__(name, values)
        limits(values)

    def input_ports(self):
        ports = {"e": In(doc="error (setpoint - measurement), one controller per element")}
        if self.values["external_reset"] == "level":
            ports["reset"] = In(width=1, doc="states held at zero while > 0.5")
        return ports

    def configure(self, in_widths):
        w = input_width("initial", self.values["initial"], in_widths.get("e"), "e")
        if w is not None:
            self.n_z = 2 * w
        return {"u": w}

    def pack(self):
        lo, hi = limits(self.values)
        v = self.values
        return np.array([float(_ANTI_WINDUP.index(v["anti_windup"])), v["kp"], v["ki"], v["kd"], v["N"],
                         lo, hi, v["kb"], sample_period(self)], dtype=float)

    def initial_z(self, seed):
        n = self.n_z // 2
        z = np.zeros(2 * n)
        z[:n] = per_element("initial", self.values["initial"], n, "e")
        return z

    # p = [anti-windup, kp, ki, kd, N, lower, upper, kb, T]; z = [I[n], F[n]]; u = [e[n], (reset)]
    # The derivative and the limits sit behind branches: with kd = 0 or no limit hit they cost
    # nothing on the step's critical path (a PI in a tight loop runs about twice as fast).
    # With an external reset u has one more element than y (a constant in the schedule).
    @staticmethod
    def output(t, x, z, u, p, y):
        n = y.size
        kp = p[_PID_KP]
        kd = p[_PID_KD]
        lo = p[_PID_LOWER]
        hi = p[_PID_UPPER]
        live = 1.0
        if u.size > n and u[n] > 0.5:
            live = 0.0
        for i in range(n):
            e = u[i]
            v = kp * e + live * z[i]
            if kd != 0.0:
                v += p[_PID_N] * (kd * e - live * z[n + i])
            if v > hi:
                v = hi
            elif v < lo:
                v = lo
            y[i] = v

    @staticmethod
    def update(t, x, z, u, p, y):
        n = y.size
        aw = p[_PID_ANTI_WINDUP]
        ki = p[_PID_KI]
        kd = p[_PID_KD]
        ts = p[_PID_T]
        if u.size > n and u[n] > 0.5:
            for i in range(2 * n):
                z[i] = 0.0
        for i in range(n):
            e = u[i]
            g = ki * e
            d = 0.0
            if kd != 0.0:
                d = p[_PID_N] * (kd * e - z[n + i])
            if aw != 0.0:       # anti-windup needs the output before the limits
                v = p[_PID_KP] * e + z[i] + d
                if aw == 1.0:
                    if (v - y[i]) * g > 0.0:
                        g = 0.0
                else:
                    g += p[_PID_KB] * (y[i] - v)
            z[i] += ts * g
            if kd != 0.0:
                z[n + i] += ts * d


# positions in the PID's p (the order of its pack())
_PID_ANTI_WINDUP, _PID_KP, _PID_KI, _PID_KD, _PID_N, _PID_LOWER, _PID_UPPER, _PID_KB, _PID_T = range(9)
