"""Math blocks: gain, sum, product/divide, elementwise functions, saturation, rate limiter."""
from __future__ import annotations

import math

import numpy as np

from blocksim.block import Block, In, Out, Param, ParamError, WidthError
from blocksim.registry import register


@register
class Gain(Block):
    """Elementwise gain.

    Equations: y_i = k · u_i (``k`` a scalar, or one gain per element).
    """

    type_name = "math.Gain"
    params = {"k": Param("vector", 1.0, doc="gain, scalar or one per element")}
    inputs = {"u": In(doc="input")}
    outputs = {"y": Out(width="u", doc="output")}

    def configure(self, in_widths):
        w = in_widths.get("u")
        k = self.values["k"].size
        if w is not None and k not in (1, w):
            raise WidthError("u", f"gain 'k' has {k} elements but input 'u' has width {w}")
        return {"y": w}

    def pack(self):
        w = self.in_widths.get("u", 1)
        return np.broadcast_to(self.values["k"], (w,)).astype(float).copy()

    @staticmethod
    def output(t, x, z, u, p, y):
        for i in range(y.size):
            y[i] = p[i] * u[i]


@register
class Sum(Block):
    """Sum of inputs with signs (Simulink's Sum with a list of signs such as ``"+-"``).

    Equations: y = Σ_j s_j · u_j with s_j = +1 for '+' and -1 for '-'.
    """

    type_name = "math.Sum"
    params = {"signs": Param("str", "++", structural=True, doc="one '+' or '-' per input port")}
    outputs = {"y": Out(width="u1", doc="signed sum")}

    def input_ports(self):
        signs = self.values["signs"]
        if not signs or any(c not in "+-" for c in signs):
            raise ParamError(f"parameter 'signs' must be a string of '+' and '-', got {signs!r}")
        return {f"u{j + 1}": In(width="u1", doc=f"term {j + 1}, sign '{signs[j]}' (one port per character of "
                                                "``signs``)") for j in range(len(signs))}

    def pack(self):
        return np.array([1.0 if c == "+" else -1.0 for c in self.values["signs"]])

    @staticmethod
    def output(t, x, z, u, p, y):
        n = y.size
        for i in range(n):
            acc = 0.0
            for j in range(p.size):
                acc += p[j] * u[j * n + i]
            y[i] = acc


@register
class Product(Block):
    """Elementwise product and quotient of inputs (Simulink's Product/Divide with ``ops`` such as ``"*/"``).

    Equations: y_i = Π_j u_j,i^(e_j) with e_j = +1 for '*' and -1 for '/' (a single '/' gives
    1/u). The product starts from 1 and multiplies or divides in port order; division follows
    IEEE 754 (x/0 = ±inf, 0/0 = NaN), it never raises.
    """

    type_name = "math.Product"
    params = {"ops": Param("str", "**", structural=True, doc="one '*' or '/' per input port")}
    outputs = {"y": Out(width="u1", doc="elementwise product")}

    def input_ports(self):
        ops = self.values["ops"]
        if not ops or any(c not in "*/" for c in ops):
            raise ParamError(f"parameter 'ops' must be a string of '*' and '/', got {ops!r}")
        return {f"u{j + 1}": In(width="u1", doc=f"operand {j + 1}, '{ops[j]}' (one port per character of ``ops``)")
                for j in range(len(ops))}

    def pack(self):
        return np.array([1.0 if c == "*" else -1.0 for c in self.values["ops"]])

    @staticmethod
    def output(t, x, z, u, p, y):
        n = y.size
        for i in range(n):
            acc = 1.0
            for j in range(p.size):
                v = u[j * n + i]
                if p[j] > 0.0:
                    acc = acc * v
                elif v != 0.0:
                    acc = acc / v
                else:
                    acc = acc * math.copysign(math.inf, v)
            y[i] = acc


#: MathFunction's choices; the packed code is the index in this tuple.
MATH_FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "log10", "sqrt", "abs", "square", "reciprocal",
                  "tanh", "sign", "floor", "ceil", "atan")


@register
class MathFunction(Block):
    """Elementwise mathematical function chosen by name.

    Equations: y_i = f(u_i) with f one of sin, cos, tan, exp, log (natural), log10, sqrt, abs,
    square (u²), reciprocal (1/u), tanh, sign (−1, 0 or +1; NaN stays NaN), floor, ceil, atan.
    Out-of-domain inputs give IEEE results (log 0 = −inf, log(−1) = NaN, sqrt(−1) = NaN,
    1/0 = ±inf); nothing raises.
    """

    type_name = "math.MathFunction"
    params = {"function": Param("choice", "sin", choices=MATH_FUNCTIONS, structural=True, doc="the function applied")}
    inputs = {"u": In(doc="input")}
    outputs = {"y": Out(width="u", doc="f(u), element by element")}

    def pack(self):
        return np.array([float(MATH_FUNCTIONS.index(self.values["function"]))])

    @staticmethod
    def output(t, x, z, u, p, y):
        code = int(p[0])
        for i in range(y.size):
            v = u[i]
            if code == 0:
                r = math.sin(v)
            elif code == 1:
                r = math.cos(v)
            elif code == 2:
                r = math.tan(v)
            elif code == 3:
                r = math.exp(v)
            elif code == 4:
                if v > 0.0:
                    r = math.log(v)
                elif v == 0.0:
                    r = -math.inf
                else:
                    r = math.nan
            elif code == 5:
                if v > 0.0:
                    r = math.log10(v)
                elif v == 0.0:
                    r = -math.inf
                else:
                    r = math.nan
            elif code == 6:
                r = math.sqrt(v) if v >= 0.0 else math.nan
            elif code == 7:
                r = abs(v)
            elif code == 8:
                r = v * v
            elif code == 9:
                r = 1.0 / v if v != 0.0 else math.copysign(math.inf, v)
            elif code == 10:
                r = math.tanh(v)
            elif code == 11:
                if v > 0.0:
                    r = 1.0
                elif v < 0.0:
                    r = -1.0
                elif v == 0.0:
                    r = 0.0
                else:
                    r = v
            elif code == 12:
                r = float(math.floor(v)) if math.isfinite(v) else v
            elif code == 13:
                r = float(math.ceil(v)) if math.isfinite(v) else v
            else:
                r = math.atan(v)
            y[i] = r


@register
class Saturation(Block):
    """Clamp the input between a lower and an upper limit.

    Equations: y_i = min(max(u_i, lower), upper) (NaN passes through).
    """

    type_name = "math.Saturation"
    params = {"lower": Param("float", -0.5, doc="lower limit"),
              "upper": Param("float", 0.5, doc="upper limit, >= lower")}
    inputs = {"u": In(doc="input")}
    outputs = {"y": Out(width="u", doc="clamped input")}

    def __init__(self, name, values):
        super().__init__(name, values)
        self._check()

    def _check(self):
        lo, hi = self.values["lower"], self.values["upper"]
        if lo > hi:
            raise ParamError(f"parameter 'lower' = {lo:g} must be <= 'upper' = {hi:g}")

    def pack(self):
        self._check()
        return np.array([self.values["lower"], self.values["upper"]], dtype=float)

    @staticmethod
    def output(t, x, z, u, p, y):
        lo = p[0]
        hi = p[1]
        for i in range(y.size):
            v = u[i]
            if v > hi:
                y[i] = hi
            elif v < lo:
                y[i] = lo
            else:
                y[i] = v


@register
class RateLimiter(Block):
    """Limit the rate of change of a signal (discrete: the step is the block's sample period).

    Equations: at each hit, with T = the sample period and z the previous output
    (z = initial before the first hit):
    y = z + clamp(u − z, falling_per_s · T, rising_per_s · T); then z ← y.
    """

    type_name = "math.RateLimiter"
    params = {"rising_per_s": Param("float", 1.0, min=0.0, unit="1/s", doc="largest rise per second, >= 0"),
              "falling_per_s": Param("float", -1.0, max=0.0, unit="1/s", doc="largest fall per second, <= 0"),
              "initial": Param("float", 0.0, doc="previous output before the first hit")}
    inputs = {"u": In(doc="input")}
    outputs = {"y": Out(width="u", doc="rate-limited output")}
    discrete_states = True

    def configure(self, in_widths):
        out = super().configure(in_widths)
        w = in_widths.get("u")
        if w is not None:
            self.n_z = w
        return out

    def pack(self):
        v = self.values
        return np.array([v["rising_per_s"], v["falling_per_s"], v["initial"], self.period_s], dtype=float)

    def initial_z(self, seed):
        return np.full(self.n_z, self.values["initial"], dtype=float)

    @staticmethod
    def output(t, x, z, u, p, y):
        up = p[0] * p[3]
        down = p[1] * p[3]
        for i in range(y.size):
            d = u[i] - z[i]
            if d > up:
                d = up
            elif d < down:
                d = down
            y[i] = z[i] + d

    @staticmethod
    def update(t, x, z, u, p, y):
        for i in range(z.size):
            z[i] = y[i]        # the previous output is this hit's output
