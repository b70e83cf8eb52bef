"""Grid-synchronisation blocks: SOGI quadrature-signal generator, single-phase SOGI-PLL and the
amplitude-invariant Park / inverse-Park transforms.

Sign and angle conventions (those of docs/crh5.md, section 'PLL'): a grid voltage
v = V cos(φ) gives the SOGI outputs v' = V cos φ and qv' = V sin φ (qv' lags v' by 90°), the
PLL locks θ̂ to φ, and the Park transform at θ = φ then gives d = V, q = 0.

Discretisation of the SOGI (used alone and inside the PLL). The continuous SOGI
dx/dt = A x + B v, x = (v', qv'), A = ω[[−k, −1], [1, 0]], B = ω[k, 0]ᵀ, is integrated with the
trapezoidal (Tustin) rule, the 2x2 implicit system solved in closed form. The outputs at hit k
are the states x(k) (no direct feedthrough, so a block fed by the loop it synchronises never
closes an algebraic loop). The trapezoid needs v(k+1), which is not known at hit k; it is
extrapolated linearly, v(k+1) ≈ 2 v(k) − v(k−1), so the input term is (3 v(k) − v(k−1))/2 and
v(k−1) is kept as a third state. Compared with the exact Tustin map H(s_w), s_w = (2/T)(z−1)/(z+1),
this multiplies the response by r(z) = (3 − z⁻¹)/(1 + z); at z = e^{jθ}, θ = ωT:
r = 1 + θ²/2 − jθ³/4 + O(θ⁴), i.e. a gain error of θ²/2 and a phase error of −θ³/4. Tustin's
frequency warping adds a phase error of about θ²/(6k) at the centre frequency. At 50 Hz with
T = 10 µs (θ = 3.1e-3) the gain is off by 5e-6 and the phase by ~1e-6 rad; at T = 100 µs by 5e-4
and ~1e-4 rad. (Feeding v(k) alone to the trapezoid — x(k+1) = (I − AT/2)⁻¹[(I + AT/2)x(k) + BT v(k)]
— would instead lag by half a sample, ωT/2: 0.09° at 10 µs, 0.9° at 100 µs, which a PLL turns
directly into an angle error.)
"""
from __future__ import annotations

import math

import numpy as np

from blocksim.block import INHERITED, Block, In, Out, Param, ParamError
from blocksim.registry import register

from .helpers import copy_state, port_offsets, sample_period

_TWO_PI = 2.0 * math.pi


@register
class SOGI(Block):
    """Second-order generalized integrator (SOGI) quadrature-signal generator at a fixed frequency.

    Equations (continuous model): dv'/dt = ω[k(v − v') − qv'], dqv'/dt = ω v', i.e.
    D(s) = v'/v = kωs/(s² + kωs + ω²), Q(s) = qv'/v = kω²/(s² + kωs + ω²); at s = jω, D = 1 and
    Q = −j. Settling time constant 2/(kω) (4.5 ms at 50 Hz, k = √2).
    Discrete realisation (T the sample period, a = ωT/2, Δ = 1 + k·a + a², x = (v', qv')):
    outputs alpha(k) = v'(k), beta(k) = qv'(k) (the states; no feedthrough);
    ū = (3 v(k) − v(k−1))/2 (the trapezoid's mean input with v(k+1) extrapolated linearly);
    g1 = 2a[k(ū − v') − qv'], g2 = 2a·v'; v'(k+1) = v' + (g1 − a·g2)/Δ,
    qv'(k+1) = qv' + (a·g1 + (1 + k·a)·g2)/Δ; v(k−1) ← v(k). All states start at 0.
    The response is H(s_w)·(3 − z⁻¹)/(1 + z) with s_w = (2/T)(z − 1)/(z + 1): gain error θ²/2 and
    phase error below θ²/(6k) + θ³/4 at θ = ωT (see the module docstring).
    """

    type_name = "grid.SOGI"
    params = {
        "k": Param("float", math.sqrt(2.0), min=0.0, doc="damping gain (√2: the usual speed/selectivity compromise)"),
        "omega_rad_s": Param("float", 100.0 * math.pi, min=0.0, unit="rad/s", doc="centre frequency ω"),
    }
    inputs = {"v": In(feedthrough=False, doc="input signal, one SOGI per element")}
    outputs = {
        "alpha": Out(width="v", doc="v', the band-passed input, in phase with v at ω"),
        "beta": Out(width="v", doc="qv', the low-passed input, lagging v' by 90° at ω"),
    }
    discrete_states = True
    sample_time = INHERITED

    def configure(self, in_widths):
        w = in_widths.get("v")
        if w is not None:
            self.n_z = 3 * w
        return {"alpha": w, "beta": w}

    def pack(self):
        return np.array([float(self.values["k"]), float(self.values["omega_rad_s"]), sample_period(self)])

    # p = [k, ω, T]; z = [v'[n], qv'[n], v(k−1)[n]]; y = [alpha[n], beta[n]]
    output = staticmethod(copy_state)      # y = [v', qv']: the leading 2n states

    @staticmethod
    def update(t, x, z, u, p, y):
        n = u.size
        k = p[_SOGI_K]
        a = 0.5 * p[_SOGI_OMEGA] * p[_SOGI_T]
        ka = k * a
        inv = 1.0 / (1.0 + ka + a * a)
        for i in range(n):
            vp = z[i]
            qv = z[n + i]
            ubar = 1.5 * u[i] - 0.5 * z[2 * n + i]
            # increments of the trapezoid, M·(x(k+1) − x(k)) = T·(A x(k) + B ū), M = I − A·T/2
            # solved by hand: the delta form keeps the rounding of a small step small
            g1 = 2.0 * a * (k * (ubar - vp) - qv)
            g2 = 2.0 * a * vp
            z[i] = vp + (g1 - a * g2) * inv
            z[n + i] = qv + (a * g1 + (1.0 + ka) * g2) * inv
            z[2 * n + i] = u[i]


_SOGI_K, _SOGI_OMEGA, _SOGI_T = range(3)      # p, the order of SOGI.pack()


@register
class SOGIPLL(Block):
    """Single-phase SOGI-PLL: grid angle, frequency and dq components of one voltage.

    Equations (continuous model): a SOGI at the estimated frequency ω̂ gives v', qv' (see
    grid.SOGI); ε = vq/√(v'² + qv'²); ω̂ = ω0 + kp ε + ki ∫ε dt; θ̂ = ∫ω̂ dt. With ε ≈ φ − θ̂
    (unit gain, thanks to the normalisation), the small-signal loop is
    θ̂/φ = ω̂/ω_grid = (kp s + ki)/(s² + kp s + ki): ω_n = √ki, ζ = kp/(2ω_n); the defaults
    kp = 92, ki = 4232 give ω_n = 65 rad/s, ζ = 0.707 and t_s ≈ 4.6/(ζω_n) = 0.1 s.
    Discrete realisation at hit k (T the sample period, I the integrator state in rad/s, I(0) = 0,
    θ̂(0) = theta0_rad wrapped): outputs from the states only (no feedthrough):
    ε(k) = vq/amplitude if amplitude ≥ min_amplitude_v else 0 (the PLL then free-runs at
    ω0 + I, its integrator's frequency, e.g. through a railway neutral section; the SOGI
    amplitude decays with τ = 2/(kω) after the voltage vanishes and the normalised ε of the
    decaying SOGI pulls ω̂ until the threshold is crossed, so a threshold well above the noise,
    a sizeable fraction of the nominal amplitude, holds a frequency closer to the grid's);
    ω_u = ω0 + kp ε(k) + I(k); ω̂(k) = min(max(ω_u, omega_min_rad_s), omega_max_rad_s).
    Update: the SOGI states advance one step at ω̂(k) (the grid.SOGI update);
    θ̂(k+1) = (θ̂(k) + T ω̂(k)) mod 2π; I(k+1) = I(k) + T ki ε(k), except that it holds when the
    frequency is clamped and ε drives further into the limit, (ω_u − ω̂)·ki·ε > 0 (anti-windup).
    """

    type_name = "grid.SOGIPLL"
    params = {
        "k": Param("float", math.sqrt(2.0), min=0.0, doc="SOGI damping gain"),
        "kp": Param("float", 92.0, unit="1/s", doc="proportional gain on the normalised error (2ζω_n)"),
        "ki": Param("float", 4232.0, unit="1/s²", doc="integral gain on the normalised error (ω_n²)"),
        "omega0_rad_s": Param("float", 100.0 * math.pi, unit="rad/s", doc="nominal (feed-forward) frequency ω0"),
        "omega_min_rad_s": Param("float", 2.0 * math.pi * 40.0, min=0.0, unit="rad/s",
                                 doc="lower limit of ω̂"),
        "omega_max_rad_s": Param("float", 2.0 * math.pi * 60.0, min=0.0, unit="rad/s",
                                 doc="upper limit of ω̂"),
        "min_amplitude_v": Param("float", 1.0, min=0.0, unit="V",
                                 doc="below this SOGI amplitude ε = 0 and the PLL free-runs"),
        "theta0_rad": Param("float", 0.0, unit="rad", doc="initial angle θ̂(0)"),
        "external_hold": Param("choice", "none", choices=("none", "level"), structural=True,
                               doc="'level': a 'hold' input; while it is > 0.5, ε = 0 and the integrator holds "
                                   "(the PLL free-runs at its last frequency, e.g. with the breaker open)"),
    }
    inputs = {"v": In(width=1, feedthrough=False, doc="grid voltage, v = V cos φ")}

    def input_ports(self):
        ports = dict(self.inputs)
        if self.values["external_hold"] == "level":
            ports["hold"] = In(width=1, doc="ε = 0 while > 0.5 (free-run)")
        return ports
    outputs = {
        "theta": Out(width=1, unit="rad", doc="angle θ̂ in [0, 2π)"),
        "omega": Out(width=1, unit="rad/s", doc="estimated angular frequency ω̂ (rad/s), within the limits"),
        "vd": Out(width=1, unit="V", doc="v' cos θ̂ + qv' sin θ̂ (= V when locked)"),
        "vq": Out(width=1, unit="V", doc="−v' sin θ̂ + qv' cos θ̂ (= V sin(φ − θ̂), 0 when locked)"),
        "amplitude": Out(width=1, unit="V", doc="√(v'² + qv'²), the amplitude V"),
        "eps": Out(width=1, doc="normalised phase error vq/amplitude ≈ φ − θ̂ (0 below min_amplitude_v)"),
    }
    discrete_states = True
    sample_time = INHERITED

    def __init__(self, name, values):
        super().__init__(name, values)
        self._check(values)
        self.n_z = 5

    @staticmethod
    def _check(values):
        lo, hi = float(values["omega_min_rad_s"]), float(values["omega_max_rad_s"])
        if lo > hi:
            raise ParamError(f"parameter 'omega_min_rad_s' = {lo:g} must not exceed 'omega_max_rad_s' = {hi:g}")

    def pack(self):
        v = self.values
        self._check(v)
        return np.array([v["k"], v["kp"], v["ki"], v["omega0_rad_s"], v["omega_min_rad_s"], v["omega_max_rad_s"],
                         v["min_amplitude_v"], sample_period(self)], dtype=float)

    def initial_z(self, seed):
        th = float(self.values["theta0_rad"]) % _TWO_PI
        if th >= _TWO_PI:          # a tiny negative angle rounds up to 2π
            th = 0.0
        return np.array([0.0, 0.0, 0.0, th, 0.0])

    # p = [k, kp, ki, ω0, ω_min, ω_max, min amplitude, T]
    # z = [v', qv', v(k−1), θ̂, I]; y = [theta, omega, vd, vq, amplitude, eps]
    @staticmethod
    def output(t, x, z, u, p, y):
        vp = z[_PLL_VP]
        qv = z[_PLL_QV]
        th = z[_PLL_THETA]
        c = math.cos(th)
        s = math.sin(th)
        vd = vp * c + qv * s
        vq = -vp * s + qv * c
        amp = math.sqrt(vp * vp + qv * qv)
        eps = 0.0
        held = u.size > 1 and u[_PLL_U_HOLD] > 0.5
        if amp >= p[_PLL_MIN_AMPLITUDE] and amp > 0.0 and not held:
            eps = vq / amp
        w = p[_PLL_OMEGA0] + p[_PLL_KP] * eps + z[_PLL_I]
        if w > p[_PLL_OMEGA_MAX]:
            w = p[_PLL_OMEGA_MAX]
        elif w < p[_PLL_OMEGA_MIN]:
            w = p[_PLL_OMEGA_MIN]
        y[_PLL_Y_THETA] = th
        y[_PLL_Y_OMEGA] = w
        y[_PLL_Y_VD] = vd
        y[_PLL_Y_VQ] = vq
        y[_PLL_Y_AMPLITUDE] = amp
        y[_PLL_Y_EPS] = eps

    @staticmethod
    def update(t, x, z, u, p, y):
        k = p[_PLL_K]
        ts = p[_PLL_T]
        w = y[_PLL_Y_OMEGA]
        eps = y[_PLL_Y_EPS]
        # SOGI step at the estimated frequency (same closed-form trapezoid as grid.SOGI)
        a = 0.5 * w * ts
        ka = k * a
        inv = 1.0 / (1.0 + ka + a * a)
        vp = z[_PLL_VP]
        qv = z[_PLL_QV]
        ubar = 1.5 * u[_PLL_U_V] - 0.5 * z[_PLL_V_PREV]
        g1 = 2.0 * a * (k * (ubar - vp) - qv)
        g2 = 2.0 * a * vp
        z[_PLL_VP] = vp + (g1 - a * g2) * inv
        z[_PLL_QV] = qv + (a * g1 + (1.0 + ka) * g2) * inv
        z[_PLL_V_PREV] = u[_PLL_U_V]
        # angle: forward Euler of ω̂, kept in [0, 2π) so its rounding does not grow with time
        th = z[_PLL_THETA] + ts * w
        th -= _TWO_PI * math.floor(th / _TWO_PI)
        if th >= _TWO_PI:
            th = 0.0
        z[_PLL_THETA] = th
        # integrator with clamping anti-windup (the unclamped frequency recomputed from the output)
        g = p[_PLL_KI] * eps
        wu = p[_PLL_OMEGA0] + p[_PLL_KP] * eps + z[_PLL_I]
        if (wu - w) * g > 0.0:
            g = 0.0
        z[_PLL_I] += ts * g


# positions in SOGIPLL's p (the order of its pack()), z, u and y
(_PLL_K, _PLL_KP, _PLL_KI, _PLL_OMEGA0, _PLL_OMEGA_MIN, _PLL_OMEGA_MAX, _PLL_MIN_AMPLITUDE,
 _PLL_T) = range(8)
_PLL_VP, _PLL_QV, _PLL_V_PREV, _PLL_THETA, _PLL_I = range(5)
_PLL_U_V, _PLL_U_HOLD = 0, 1        # hold: only with external_hold: level
(_PLL_Y_THETA, _PLL_Y_OMEGA, _PLL_Y_VD, _PLL_Y_VQ, _PLL_Y_AMPLITUDE,
 _PLL_Y_EPS) = port_offsets(SOGIPLL.outputs, "theta", "omega", "vd", "vq", "amplitude", "eps")


@register
class Park(Block):
    """Amplitude-invariant Park transform, αβ to dq (rotating frame at θ).

    Equations: d = α cos θ + β sin θ, q = −α sin θ + β cos θ. For α = V cos φ, β = V sin φ:
    d = V cos(φ − θ), q = V sin(φ − θ). Stateless.
    """

    type_name = "grid.Park"
    params = {}
    inputs = {
        "alpha": In(doc="α components"),
        "beta": In(width="alpha", doc="β components (lagging α by 90° for a cosine α)"),
        "theta": In(width=1, doc="frame angle (rad), shared by every element"),
    }
    outputs = {"d": Out(width="alpha", doc="d components"), "q": Out(width="alpha", doc="q components")}
    sample_time = INHERITED

    def configure(self, in_widths):
        out = super().configure(in_widths)
        w = in_widths.get("alpha") or in_widths.get("beta")
        return {"d": w, "q": w} if w is not None else out

    # u = [alpha[n], beta[n], theta]; y = [d[n], q[n]]
    @staticmethod
    def output(t, x, z, u, p, y):
        n = y.size // 2
        th = u[2 * n]
        c = math.cos(th)
        s = math.sin(th)
        for i in range(n):
            al = u[i]
            be = u[n + i]
            y[i] = al * c + be * s
            y[n + i] = -al * s + be * c


@register
class InversePark(Block):
    """Inverse amplitude-invariant Park transform, dq to αβ.

    Equations: α = d cos θ − q sin θ, β = d sin θ + q cos θ (the inverse of grid.Park).
    Stateless.
    """

    type_name = "grid.InversePark"
    params = {}
    inputs = {"d": In(doc="d components"), "q": In(width="d", doc="q components"),
              "theta": In(width=1, doc="frame angle (rad), shared by every element")}
    outputs = {"alpha": Out(width="d", doc="α components"), "beta": Out(width="d", doc="β components")}
    sample_time = INHERITED

    def configure(self, in_widths):
        out = super().configure(in_widths)
        w = in_widths.get("d") or in_widths.get("q")
        return {"alpha": w, "beta": w} if w is not None else out

    # u = [d[n], q[n], theta]; y = [alpha[n], beta[n]]
    @staticmethod
    def output(t, x, z, u, p, y):
        n = y.size // 2
        th = u[2 * n]
        c = math.cos(th)
        s = math.sin(th)
        for i in range(n):
            d = u[i]
            q = u[n + i]
            y[i] = d * c - q * s
            y[n + i] = d * s + q * c
