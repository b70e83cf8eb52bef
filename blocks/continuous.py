"""Continuous blocks: integrator (with limits), transfer function and state space.

Their states are integrated by the engine's fixed-step solver; at each solver stage the
engine evaluates ``output`` and then ``derivative``.
"""
from __future__ import annotations

import math

import numpy as np

from blocksim.block import CONTINUOUS, Block, In, Out, Param
from blocksim.registry import register

from .helpers import SS_A, SS_FEEDTHROUGH, SS_M, SS_N, SS_Q, input_width, limits, per_element
from .linear import StateSpaceBase, TransferFunctionBase


@register
class Integrator(Block):
    """Continuous integrator 1/s, with optional saturation limits.

    Equations: dx/dt = u, except dx/dt = 0 where x >= upper and u > 0 or x <= lower and
    u < 0 (at a limit and pushing outward); y = min(max(x, lower), upper);
    x(0) = initial clipped to the limits. With a fixed step the state may pass a limit by at
    most one step's increment; the output is always within the limits.
    """

    type_name = "continuous.Integrator"
    params = {
        "initial": Param("vector", 0.0, doc="initial state, scalar or one per element"),
        "upper": Param("float", math.inf, doc="upper limit of the state"),
        "lower": Param("float", -math.inf, doc="lower limit of the state"),
    }
    inputs = {"u": In(feedthrough=False, doc="integrand")}
    outputs = {"y": Out(width="u", doc="integral")}
    sample_time = CONTINUOUS

    def __init__(self, name, values):
        super().__init__(name, values)
        limits(values)

    def configure(self, in_widths):
        w = input_width("initial", self.values["initial"], in_widths.get("u"))
        if w is not None:
            self.n_x = w
        return {"y": w}

    def pack(self):
        lo, hi = limits(self.values)
        return np.array([lo, hi])

    def initial_x(self, seed):
        lo, hi = limits(self.values)
        return np.clip(per_element("initial", self.values["initial"], self.n_x), lo, hi)

    # p = [lower, upper]
    @staticmethod
    def output(t, x, z, u, p, y):
        lo = p[0]
        hi = p[1]
        for i in range(y.size):
            y[i] = min(max(x[i], lo), hi)

    @staticmethod
    def derivative(t, x, z, u, p, dx):
        lo = p[0]
        hi = p[1]
        for i in range(dx.size):
            ui = u[i]
            if (x[i] >= hi and ui > 0.0) or (x[i] <= lo and ui < 0.0):
                dx[i] = 0.0
            else:
                dx[i] = ui


@register
class TransferFunction(TransferFunctionBase):
    """Continuous transfer function (Simulink's Transfer Fcn), one system per element.

    Equations: H(s) = (b_0 s^n + … + b_n) / (a_0 s^n + … + a_n), coefficients in descending
    powers of s (``num`` left-padded to the length of ``den``; proper: len(num) <= len(den);
    everything divided by a_0). Realised per element in controllable canonical form with
    n states (initially zero), as scipy.signal.tf2ss:
    dx_1/dt = u - Σ_i a_i x_i, dx_i/dt = x_{i-1} (i >= 2);
    y = Σ_i (b_i - b_0 a_i) x_i + b_0 u. The input feeds through iff the transfer function is
    not strictly proper (b_0 != 0 after padding).
    The lengths of ``num``/``den`` fix the number of states; their values can change at run time.
    """

    type_name = "continuous.TransferFunction"
    variable = "s"
    params = {
        "num": Param("vector", [1.0], doc="numerator coefficients, descending powers of s"),
        "den": Param("vector", [1.0, 1.0], doc="denominator coefficients, descending powers of s"),
    }
    sample_time = CONTINUOUS

    def pack(self):
        b, a, _ = self.coefficients()
        c = b[1:] - b[0] * a[1:]
        return np.concatenate([[float(a.size - 1), b[0]], a[1:], c])

    # p = [n, D, a_1 … a_n, c_1 … c_n]; x = n states per element
    # The order comes from the state count (a constant in the compiled schedule), not from
    # p[0], so the loops unroll; p[0] still records it for readers of the packed array.
    @staticmethod
    def output(t, x, z, u, p, y):
        m = x.size // y.size
        d = p[_TF_D]
        for k in range(y.size):
            acc = 0.0
            base = k * m
            for i in range(m):
                acc += p[_TF_A + m + i] * x[base + i]
            if d != 0.0:
                acc += d * u[k]
            y[k] = acc

    @staticmethod
    def derivative(t, x, z, u, p, dx):
        if x.size == 0:
            return
        m = x.size // u.size
        for k in range(u.size):
            base = k * m
            acc = u[k]
            for i in range(m):
                acc -= p[_TF_A + i] * x[base + i]
            for i in range(m - 1, 0, -1):
                dx[base + i] = x[base + i - 1]
            dx[base] = acc


_TF_N, _TF_D, _TF_A = range(3)     # p: the order, D, then a_1 … a_n (c_1 … c_n after them)


@register
class StateSpace(StateSpaceBase):
    """Continuous state-space model (Simulink's State-Space).

    Equations: dx/dt = A x + B u; y = C x + D u; x(0) = x0. A is n×n, B n×m, C q×n,
    D q×m (a scalar D = 0 means zeros). ``u`` has width m (the columns of B) and feeds
    through iff D has a nonzero entry; ``y`` has width q (the rows of C).
    """

    type_name = "continuous.StateSpace"
    sample_time = CONTINUOUS

    def initial_x(self, seed):
        return per_element("x0", self.values["x0"], np.asarray(self.values["A"]).shape[0])

    # p = [n, m, q, feedthrough, A, B, C, D] (row-major)
    @staticmethod
    def output(t, x, z, u, p, y):
        n = int(p[SS_N])
        m = int(p[SS_M])
        q = int(p[SS_Q])
        oc = SS_A + n * n + n * m
        od = oc + q * n
        for i in range(q):
            acc = 0.0
            for j in range(n):
                acc += p[oc + i * n + j] * x[j]
            if p[SS_FEEDTHROUGH] != 0.0:
                for j in range(m):
                    acc += p[od + i * m + j] * u[j]
            y[i] = acc

    @staticmethod
    def derivative(t, x, z, u, p, dx):
        n = int(p[SS_N])
        m = int(p[SS_M])
        ob = SS_A + n * n
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += p[SS_A + i * n + j] * x[j]
            for j in range(m):
                acc += p[ob + i * m + j] * u[j]
            dx[i] = acc
