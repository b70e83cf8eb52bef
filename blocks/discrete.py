"""Discrete blocks: unit delay, zero-order hold, rate transition, discrete-time integrator,
discrete transfer function, discrete state space and discrete PID controller.

Every block here has ``discrete_states = True`` and an inherited sample time by default; the
engine runs ``output`` at the block's sample hits (holding ``y`` in between) and ``update``
after every output of that hit is known.
"""
from __future__ import annotations

import math

import numpy as np

from blocksim.block import INHERITED, Block, In, Out, Param, ParamError, WidthError
from blocksim.registry import register

# -- shared Python-side helpers (never called from a kernel) -------------------------------


def _per_element(name: str, values, width: int, port: str = "u") -> np.ndarray:
    """A scalar or one value per element, expanded to ``width`` elements."""
    v = np.atleast_1d(np.asarray(values, dtype=float)).ravel()
    if v.size == 1:
        return np.full(width, float(v[0]))
    if v.size != width:
        raise WidthError(port, f"parameter '{name}' has {v.size} elements but input '{port}' has width {width}")
    return v.copy()


def _check_len(name: str, values, width: int | None, port: str = "u") -> None:
    n = np.atleast_1d(np.asarray(values)).size
    if width is not None and n not in (1, width):
        raise WidthError(port, f"parameter '{name}' has {n} elements but input '{port}' has width {width}")


def _vector_width(values) -> int | None:
    """The width a vector parameter implies (None for a scalar, which fits any width)."""
    n = np.atleast_1d(np.asarray(values)).size
    return n if n > 1 else None


def _limits(values: dict) -> tuple[float, float]:
    lo, hi = float(values["lower"]), float(values["upper"])
    if lo > hi:
        raise ParamError(f"parameter 'lower' = {lo:g} must not exceed 'upper' = {hi:g}")
    return lo, hi


def _period(block: Block) -> float:
    ts = float(block.period_s)
    if not (ts > 0.0 and math.isfinite(ts)):
        raise ParamError(f"block type '{block.type_name}' needs a discrete sample period, got {ts:g} s "
                         "(set 'sample_time' or drive it from a discrete block)")
    return ts


def tf_coefficients(num, den, variable: str) -> tuple[np.ndarray, np.ndarray, bool]:
    """Check a proper transfer function given in descending powers of ``variable`` and return
    ``(b, a, feedthrough)``: ``b`` the numerator padded to ``len(den)`` and both divided by
    ``den[0]``, ``a`` the normalised denominator (``a[0] == 1``), ``feedthrough`` whether
    ``b[0] != 0`` (numerator of the same degree as the denominator)."""
    num = np.atleast_1d(np.asarray(num, dtype=float)).ravel()
    den = np.atleast_1d(np.asarray(den, dtype=float)).ravel()
    if den.size == 0:
        raise ParamError("parameter 'den' must have at least one coefficient")
    if num.size == 0:
        raise ParamError("parameter 'num' must have at least one coefficient")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ParamError("parameters 'num' and 'den' must be finite numbers")
    if den[0] == 0.0:
        raise ParamError(f"parameter 'den': the leading coefficient (highest power of {variable}) must be nonzero")
    if num.size > den.size:
        raise ParamError(f"parameters 'num'/'den': the transfer function must be proper "
                         f"(len(num) = {num.size} > len(den) = {den.size})")
    b = np.concatenate([np.zeros(den.size - num.size), num]) / den[0]
    a = den / den[0]
    return b, a, bool(b[0] != 0.0)


def ss_matrices(values: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Check the A, B, C, D parameters of a state-space block; returns float copies.
    A scalar ``D = 0`` stands for a zero matrix of the right size."""
    A, B, C, D = (np.asarray(values[k], dtype=float) for k in ("A", "B", "C", "D"))
    n = A.shape[0]
    if A.shape != (n, n) or n == 0:
        raise ParamError(f"parameter 'A' must be a square matrix, got shape {A.shape[0]}x{A.shape[1]}")
    if B.shape[0] != n:
        raise ParamError(f"parameter 'B' must have {n} rows (one per state), got {B.shape[0]}")
    if C.shape[1] != n:
        raise ParamError(f"parameter 'C' must have {n} columns (one per state), got {C.shape[1]}")
    m, q = B.shape[1], C.shape[0]
    if D.shape == (1, 1) and D[0, 0] == 0.0 and (q, m) != (1, 1):
        D = np.zeros((q, m))
    if D.shape != (q, m):
        raise ParamError(f"parameter 'D' must be {q}x{m} (outputs x inputs), got {D.shape[0]}x{D.shape[1]}")
    for k, M in zip("ABCD", (A, B, C, D)):
        if not np.all(np.isfinite(M)):
            raise ParamError(f"parameter '{k}' must contain finite numbers")
    x0 = np.atleast_1d(np.asarray(values["x0"], dtype=float)).ravel()
    if x0.size not in (1, n):
        raise ParamError(f"parameter 'x0' must be a scalar or have {n} elements (one per state), got {x0.size}")
    return A.copy(), B.copy(), C.copy(), D.copy()


def ss_pack(A, B, C, D) -> np.ndarray:
    """``[n, m, q, feedthrough, A, B, C, D]`` (matrices row-major) as the state-space kernels read it."""
    n, m, q = A.shape[0], B.shape[1], C.shape[0]
    ft = 1.0 if np.any(D != 0.0) else 0.0
    return np.concatenate([[n, m, q, ft], A.ravel(), B.ravel(), C.ravel(), D.ravel()]).astype(float)


def ss_output(t, x, z, u, p, y):
    """Output kernel of the discrete state-space block: y = C z + D u."""
    n = int(p[0])
    m = int(p[1])
    q = int(p[2])
    oc = 4 + n * n + n * m
    od = oc + q * n
    for i in range(q):
        acc = 0.0
        for j in range(n):
            acc += p[oc + i * n + j] * z[j]
        if p[3] != 0.0:
            for j in range(m):
                acc += p[od + i * m + j] * u[j]
        y[i] = acc


# -- blocks -------------------------------------------------------------------------------


@register
class UnitDelay(Block):
    """One-sample delay (Simulink's Unit Delay, 1/z).

    | port | direction | width | feedthrough | description |
    |---|---|---|---|---|
    | u | in | any (n) | no | input |
    | y | out | n | | the input of the previous sample hit |

    Equations: y(k) = z(k); z(k+1) = u(k); z(0) = x0 (a scalar, or one value per element).
    """

    type_name = "discrete.UnitDelay"
    params = {"x0": Param("vector", 0.0, doc="initial output, scalar or one per element")}
    inputs = {"u": In(feedthrough=False, doc="input")}
    outputs = {"y": Out(width="u", doc="delayed input")}
    discrete_states = True
    sample_time = INHERITED

    def configure(self, in_widths):
        w = in_widths.get("u")
        _check_len("x0", self.values["x0"], w)
        if w is None:
            w = _vector_width(self.values["x0"])
        if w is not None:
            self.n_z = w
        return {"y": w}

    def pack(self):
        return np.zeros(0)

    def initial_z(self, seed):
        return _per_element("x0", self.values["x0"], self.n_z)

    @staticmethod
    def output(t, x, z, u, p, y):
        for i in range(y.size):
            y[i] = z[i]

    @staticmethod
    def update(t, x, z, u, p, y):
        for i in range(z.size):
            z[i] = u[i]


@register
class ZeroOrderHold(Block):
    """Zero-order hold: samples the input at the block's sample hits and holds it in between.

    | port | direction | width | feedthrough | description |
    |---|---|---|---|---|
    | u | in | any (n) | yes | input |
    | y | out | n | | input sampled at the last hit |

    Equations: y(k) = u(k) at each sample hit k; the engine holds y between hits. No states.
    """

    type_name = "discrete.ZeroOrderHold"
    params = {}
    inputs = {"u": In(doc="input")}
    outputs = {"y": Out(width="u", doc="held input")}
    discrete_states = True
    sample_time = INHERITED

    def configure(self, in_widths):
        return {"y": in_widths.get("u")}

    def pack(self):
        return np.zeros(0)

    @staticmethod
    def output(t, x, z, u, p, y):
        for i in range(y.size):
            y[i] = u[i]


@register
class RateTransition(Block):
    """Explicit rate transition between blocks of different sample times.

    | port | direction | width | feedthrough | description |
    |---|---|---|---|---|
    | u | in | any (n) | yes for ``mode: zoh``, no for ``mode: delay`` | input at the source rate |
    | y | out | n | | input transferred at the block's rate |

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
    outputs = {"y": Out(width="u", doc="transferred input")}
    discrete_states = True
    sample_time = INHERITED

    def input_ports(self):
        return {"u": In(feedthrough=self.values["mode"] == "zoh", doc="input")}

    def configure(self, in_widths):
        w = in_widths.get("u")
        delay = self.values["mode"] == "delay"
        if delay:
            _check_len("x0", self.values["x0"], w)
            if w is None:
                w = _vector_width(self.values["x0"])
        if w is not None:
            self.n_z = w if delay else 0
        return {"y": w}

    def pack(self):
        return np.array([1.0 if self.values["mode"] == "delay" else 0.0])

    def initial_z(self, seed):
        return _per_element("x0", self.values["x0"], self.n_z)

    @staticmethod
    def output(t, x, z, u, p, y):
        if p[0] != 0.0:
            for i in range(y.size):
                y[i] = z[i]
        else:
            for i in range(y.size):
                y[i] = u[i]

    @staticmethod
    def update(t, x, z, u, p, y):
        for i in range(z.size):
            z[i] = u[i]


_INT_METHODS = ("forward", "backward", "trapezoidal")
_RESETS = ("none", "rising", "level")


@register
class Integrator(Block):
    """Discrete-time integrator (Simulink's Discrete-Time Integrator) with limits and reset.

    | port | direction | width | feedthrough | description |
    |---|---|---|---|---|
    | u | in | any (n) | no for ``forward``, yes for ``backward`` and ``trapezoidal`` | integrand |
    | reset | in | 1 or n | yes | only when ``reset`` is not 'none': resets the state to ``initial`` |
    | y | out | n | | integral |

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
        _limits(values)

    def input_ports(self):
        ports = {"u": In(feedthrough=self.values["method"] != "forward", doc="integrand")}
        if self.values["reset"] != "none":
            ports["reset"] = In(feedthrough=True, doc="reset signal")
        return ports

    def configure(self, in_widths):
        w = in_widths.get("u")
        _check_len("initial", self.values["initial"], w)
        if w is None:
            w = _vector_width(self.values["initial"])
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
        lo, hi = _limits(self.values)
        n, nr = self._widths()
        kt = float(self.values["K"]) * _period(self)
        init = _per_element("initial", self.values["initial"], n)
        head = [float(_INT_METHODS.index(self.values["method"])), float(_RESETS.index(self.values["reset"])),
                float(n), float(nr), kt, lo, hi]
        return np.concatenate([head, init])

    def initial_z(self, seed):
        n, nr = self._widths()
        z = np.zeros(n + (nr if self.values["reset"] == "rising" else 0))
        z[:n] = _per_element("initial", self.values["initial"], n)
        return z

    # p = [method, reset mode, n, n_reset, K*T, lower, upper, initial[n]]
    # z = [state[n], previous reset signal[n_reset] (rising only)]
    @staticmethod
    def output(t, x, z, u, p, y):
        method = p[0]
        rmode = p[1]
        n = int(p[2])
        nr = int(p[3])
        kt = p[4]
        lo = p[5]
        hi = p[6]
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
                v = p[7 + i]
            elif method == 0.0:
                v = z[i]
            elif method == 1.0:
                v = z[i] + kt * u[i]
            else:
                v = z[i] + 0.5 * kt * u[i]
            y[i] = min(max(v, lo), hi)

    @staticmethod
    def update(t, x, z, u, p, y):
        method = p[0]
        rmode = p[1]
        n = int(p[2])
        nr = int(p[3])
        kt = p[4]
        lo = p[5]
        hi = p[6]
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


@register
class TransferFunction(Block):
    """Discrete transfer function (Simulink's Discrete Transfer Fcn), one filter per element.

    | port | direction | width | feedthrough | description |
    |---|---|---|---|---|
    | u | in | any (w) | yes iff num has a term of the degree of den (b0 != 0 after padding) | input |
    | y | out | w | | filtered input |

    Equations: H(z) = (b_0 z^n + … + b_n) / (a_0 z^n + … + a_n), coefficients in descending
    powers of z (``num`` is left-padded with zeros to the length of ``den``; proper:
    len(num) <= len(den); everything is divided by a_0). Realised per element as a direct
    form II transposed filter with n states s_1…s_n (initially zero):
    y(k) = b_0 u(k) + s_1(k); s_i(k+1) = s_{i+1}(k) + b_i u(k) - a_i y(k) (s_{n+1} = 0),
    i.e. y(k) = Σ b_i u(k-i) - Σ_{i>=1} a_i y(k-i) (scipy.signal.lfilter(b, a)).
    The lengths of ``num``/``den`` fix the number of states; their values can change at run time.
    """

    type_name = "discrete.TransferFunction"
    params = {
        "num": Param("vector", [1.0], doc="numerator coefficients, descending powers of z"),
        "den": Param("vector", [1.0, 0.5], doc="denominator coefficients, descending powers of z"),
    }
    outputs = {"y": Out(width="u", doc="output")}
    discrete_states = True
    sample_time = INHERITED

    def __init__(self, name, values):
        super().__init__(name, values)
        tf_coefficients(values["num"], values["den"], "z")

    def _order(self) -> int:
        return np.atleast_1d(self.values["den"]).size - 1

    def input_ports(self):
        _, _, ft = tf_coefficients(self.values["num"], self.values["den"], "z")
        return {"u": In(feedthrough=ft, doc="input")}

    def configure(self, in_widths):
        w = in_widths.get("u")
        if w is not None:
            self.n_z = w * self._order()
        return {"y": w}

    def pack(self):
        b, a, _ = tf_coefficients(self.values["num"], self.values["den"], "z")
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
class StateSpace(Block):
    """Discrete state-space model (Simulink's Discrete State-Space).

    | port | direction | width | feedthrough | description |
    |---|---|---|---|---|
    | u | in | m (columns of B) | yes iff D has a nonzero entry | input |
    | y | out | q (rows of C) | | output |

    Equations: y(k) = C s(k) + D u(k); s(k+1) = A s(k) + B u(k); s(0) = x0.
    A is n×n, B n×m, C q×n, D q×m (a scalar D = 0 means zeros). The block keeps 2n discrete
    states: s, then n scratch entries the update uses to avoid allocating.
    """

    type_name = "discrete.StateSpace"
    params = {
        "A": Param("matrix", required=True, doc="state matrix, n x n"),
        "B": Param("matrix", required=True, doc="input matrix, n x m"),
        "C": Param("matrix", required=True, doc="output matrix, q x n"),
        "D": Param("matrix", 0.0, doc="feedthrough matrix, q x m (scalar 0: zeros)"),
        "x0": Param("vector", 0.0, doc="initial state, scalar or one per state"),
    }
    outputs = {"y": Out(width=1, doc="output")}
    discrete_states = True
    sample_time = INHERITED

    def __init__(self, name, values):
        super().__init__(name, values)
        A, _, _, _ = ss_matrices(values)
        self.n_z = 2 * A.shape[0]

    def input_ports(self):
        _, _, _, D = ss_matrices(self.values)
        return {"u": In(width=int(np.asarray(self.values["B"]).shape[1]), feedthrough=bool(np.any(D != 0.0)),
                        doc="input")}

    def output_ports(self):
        return {"y": Out(width=int(np.asarray(self.values["C"]).shape[0]), doc="output")}

    def configure(self, in_widths):
        A, B, C, _ = ss_matrices(self.values)
        w = in_widths.get("u")
        if w is not None and w != B.shape[1]:
            raise WidthError("u", f"input 'u' must have width {B.shape[1]} (columns of B), got {w}")
        self.n_z = 2 * A.shape[0]
        return {"y": C.shape[0]}

    def pack(self):
        return ss_pack(*ss_matrices(self.values))

    def initial_z(self, seed):
        n = np.asarray(self.values["A"]).shape[0]
        z = np.zeros(2 * n)
        z[:n] = _per_element("x0", self.values["x0"], n)
        return z

    output = staticmethod(ss_output)

    # p = [n, m, q, feedthrough, A, B, C, D]; z = [s[n], scratch[n]]
    @staticmethod
    def update(t, x, z, u, p, y):
        n = int(p[0])
        m = int(p[1])
        oa = 4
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

    | port | direction | width | feedthrough | description |
    |---|---|---|---|---|
    | e | in | any (n) | yes | error (setpoint - measurement), one controller per element |
    | reset | in | 1 | yes | only with ``external_reset: level``: states held at zero while > 0.5 |
    | u | out | n | | control signal |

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
    inputs = {"e": In(doc="error")}
    outputs = {"u": Out(width="e", doc="control signal")}
    discrete_states = True
    sample_time = INHERITED

    def __init__(self, name, values):
        super().__init__(name, values)
        _limits(values)

    def input_ports(self):
        ports = {"e": In(doc="error")}
        if self.values["external_reset"] == "level":
            ports["reset"] = In(width=1, doc="reset the states while > 0.5")
        return ports

    def configure(self, in_widths):
        w = in_widths.get("e")
        _check_len("initial", self.values["initial"], w, "e")
        if w is None:
            w = _vector_width(self.values["initial"])
        if w is not None:
            self.n_z = 2 * w
        return {"u": w}

    def pack(self):
        lo, hi = _limits(self.values)
        v = self.values
        return np.array([float(_ANTI_WINDUP.index(v["anti_windup"])), v["kp"], v["ki"], v["kd"], v["N"],
                         lo, hi, v["kb"], _period(self)], dtype=float)

    def initial_z(self, seed):
        n = self.n_z // 2
        z = np.zeros(2 * n)
        z[:n] = _per_element("initial", self.values["initial"], n, "e")
        return z

    # p = [anti-windup, kp, ki, kd, N, lower, upper, kb, T]; z = [I[n], F[n]]; u = [e[n], (reset)]
    # The derivative and the limits sit behind branches: with kd = 0 or no limit hit they cost
    # nothing on the step's critical path (a PI in a tight loop runs about twice as fast).
    # With an external reset u has one more element than y (a constant in the schedule).
    @staticmethod
    def output(t, x, z, u, p, y):
        n = y.size
        kp = p[1]
        kd = p[3]
        lo = p[5]
        hi = p[6]
        live = 1.0
        if u.size > n and u[n] > 0.5:
            live = 0.0
        for i in range(n):
            e = u[i]
            v = kp * e + live * z[i]
            if kd != 0.0:
                v += p[4] * (kd * e - live * z[n + i])
            if v > hi:
                v = hi
            elif v < lo:
                v = lo
            y[i] = v

    @staticmethod
    def update(t, x, z, u, p, y):
        n = y.size
        aw = p[0]
        ki = p[2]
        kd = p[3]
        ts = p[8]
        if u.size > n and u[n] > 0.5:
            for i in range(2 * n):
                z[i] = 0.0
        for i in range(n):
            e = u[i]
            g = ki * e
            d = 0.0
            if kd != 0.0:
                d = p[4] * (kd * e - z[n + i])
            if aw != 0.0:       # anti-windup needs the output before the limits
                v = p[1] * e + z[i] + d
                if aw == 1.0:
                    if (v - y[i]) * g > 0.0:
                        g = 0.0
                else:
                    g += p[7] * (y[i] - v)
            z[i] += ts * g
            if kd != 0.0:
                z[n + i] += ts * d
