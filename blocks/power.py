"""Power-electronics blocks of a single-phase traction rectifier: traction transformer with its
secondary windings, H-bridge (4-quadrant converter) that turns into a diode bridge when its
pulses are blocked, sinusoidal PWM, and the DC link with its support capacitor and the
optional 100 Hz series-resonant filter.

The equations are those of docs/crh5.md, sections 'Transformer', 'Rectifiers and SPWM' and
'DC link and filter' (the switching model). Signs: a
winding current is positive from the grid into the converter; ``u_ab`` is the converter's AC
terminal voltage; a DC current is positive into the DC link.

The switching model is integrated by the engine's fixed-step solver. The PWM block is
discrete (sampled at the base step, give it ``sample_time: dt``), so within one base step the
switching state is constant and the power stage is a smooth ODE: the solver's accuracy is
that of the step, and a reference solution integrates the same piecewise-smooth equations
interval by interval.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from blocksim.block import CONTINUOUS, INHERITED, Block, In, Out, Param, ParamError, WidthError
from blocksim.registry import register

from .helpers import port_offsets, sample_period


@register
class Transformer(Block):
    """Traction transformer: ideal ratio plus, per secondary winding, its leakage inductance
    and resistance (referred to the secondary); the winding currents are its states.

    Equations (winding k, ratio r = U_primary / U_secondary):
    e_k = vcb · u_grid / r;  L_n di_k/dt = e_k − R_n i_k − u_ab,k;  i_primary = Σ_k i_k / r.
    With the breaker open the secondary is an open circuit: i_k = 0. With its converter's
    pulses blocked, a current that changes sign within a base step is set to zero at the end of
    the step (a diode cannot conduct backwards; the H-bridge then holds it at zero while
    |e_k| ≤ u_dc, so there is no chatter). The number of windings is the width of ``u_ab``.
    """

    type_name = "power.Transformer"
    params = {
        "ratio": Param("float", 25000.0 / 1770.0, min=1e-9, doc="turns ratio primary/secondary (25 kV / 1770 V)"),
        "ln_h": Param("float", 5.4e-3, unit="H", min=1e-12, doc="leakage inductance per winding, referred to the secondary"),
        "rn_ohm": Param("float", 0.15, unit="ohm", min=0.0, doc="resistance per winding, referred to the secondary"),
        "i0_a": Param("vector", 0.0, unit="A", doc="initial winding currents, scalar or one per winding"),
    }
    inputs = {
        "u_grid": In(width=1, doc="catenary (primary) voltage, V"),
        "vcb": In(width=1, doc="main breaker closed (> 0.5) or open"),
        "u_ab": In(feedthrough=False, doc="converter AC voltage of each winding, V"),
        "diode": In(width="u_ab", feedthrough=False, doc="1 where that converter's pulses are blocked (diode bridge)"),
    }
    outputs = {
        "e": Out(width="u_ab", unit="V", doc="secondary emf of each winding"),
        "i": Out(width="u_ab", unit="A", doc="winding currents (into the converter)"),
        "i_primary": Out(width=1, unit="A", doc="primary (pantograph) current"),
    }
    sample_time = CONTINUOUS

    def configure(self, in_widths):
        out = super().configure(in_widths)
        w = in_widths.get("u_ab")
        if w is not None:
            n0 = np.atleast_1d(self.values["i0_a"]).size
            if n0 not in (1, w):
                raise WidthError("u_ab", f"parameter 'i0_a' has {n0} elements but there are {w} windings")
            self.n_x = w
        return out

    def initial_x(self, seed):
        return np.broadcast_to(np.atleast_1d(np.asarray(self.values["i0_a"], dtype=float)), (self.n_x,)).copy()

    def pack(self):
        v = self.values
        return np.array([v["ratio"], v["ln_h"], v["rn_ohm"]])

    # u = [u_grid, vcb, u_ab[n], diode[n]]; p = [ratio, L, R]; y = [e[n], i[n], i_primary]
    @staticmethod
    def output(t, x, z, u, p, y):
        n = x.size
        e = 0.0
        if u[_TR_VCB] > 0.5:
            e = u[_TR_U_GRID] / p[_TR_RATIO]
        acc = 0.0
        for k in range(n):
            y[k] = e
            y[n + k] = x[k]
            acc += x[k]
        y[2 * n] = acc / p[_TR_RATIO]

    @staticmethod
    def derivative(t, x, z, u, p, dx):
        n = x.size
        closed = u[_TR_VCB] > 0.5
        e = u[_TR_U_GRID] / p[_TR_RATIO]
        for k in range(n):
            if closed:
                dx[k] = (e - p[_TR_R] * x[k] - u[_TR_U_AB + k]) / p[_TR_L]
            else:
                dx[k] = 0.0

    @staticmethod
    def project(t, x, z, u, p, x0):
        n = x.size
        closed = u[_TR_VCB] > 0.5
        for k in range(n):
            if not closed:
                x[k] = 0.0
            elif u[_TR_U_AB + n + k] > 0.5 and x0[k] * x[k] < 0.0:
                x[k] = 0.0


# positions in the transformer's u (diode[k] is at _TR_U_AB + n + k) and p
_TR_U_GRID, _TR_VCB, _TR_U_AB = port_offsets(Transformer.inputs, "u_grid", "vcb", "u_ab")
_TR_RATIO, _TR_L, _TR_R = range(3)


@numba.njit(cache=True, nogil=True)
def _conduction(i: float, e: float, udc: float) -> float:
    """The diodes' conduction sign at the start of a base step: that of the current, or, at zero
    current, that of e when |e| exceeds u_dc (the bridge starts to conduct), else 0."""
    if i > 0.0:
        return 1.0
    if i < 0.0:
        return -1.0
    if e > udc:
        return 1.0
    if e < -udc:
        return -1.0
    return 0.0


@numba.njit(cache=True, nogil=True)
def _blocked(s: float, i: float, e: float, udc: float) -> tuple[float, float]:
    """(u_ab, i_dc) of a bridge with its pulses blocked and conduction sign ``s``: conducting while
    s·i > 0; otherwise off (not conducting, or the current reached zero within the step), the
    terminal voltage following e within ±u_dc."""
    if s * i > 0.0:
        return s * udc, s * i
    return min(max(e, -udc), udc), 0.0


@register
class HBridge(Block):
    """Single-phase H-bridge (4-quadrant converter) with antiparallel diodes, ideal switches.

    Equations. Pulses released: S = S_a − S_b ∈ {−1, 0, 1} (in [−1, 1], the step's mean, for
    ``power.SPWM`` with interpolated edges); u_ab = S·u_dc; i_dc = S·i.
    Pulses blocked (diodes only): the conduction sign s is decided once per base step, at its
    start (a mode state held through the solver's stages, so that an intermediate stage that
    crosses zero cannot flip the voltage): s = sign(i) if i ≠ 0, else sign(e) if |e| > u_dc,
    else 0. Then u_ab = s·u_dc, i_dc = s·i while s·i > 0 (conducting), and otherwise
    u_ab = min(max(e, −u_dc), u_dc), i_dc = 0 (off: a zero current stays zero while
    |e| ≤ u_dc, and one that reached zero within the step does not reverse). A current that
    crosses zero within the step is set to zero at its end by the transformer's clamp: diode
    rectification without chatter, and the DC link precharges to the peak of e.
    """

    type_name = "power.HBridge"
    params: dict = {}
    inputs = {
        "gates": In(width=2, doc="fraction of the step the upper switch of leg a, of leg b is on "
                                 "(0 or 1 from a sampled PWM)"),
        "enable": In(width=1, doc="pulses released (> 0.5); blocked: a diode bridge"),
        "i": In(width=1, doc="AC current into the bridge, A"),
        "e": In(width=1, doc="emf behind the winding, V (sets the voltage while blocked at i = 0)"),
        "udc": In(width=1, doc="DC-link voltage, V"),
    }
    outputs = {
        "u_ab": Out(width=1, unit="V", doc="AC terminal voltage"),
        "i_dc": Out(width=1, unit="A", doc="current into the DC link"),
        "diode": Out(width=1, doc="1 while the pulses are blocked"),
    }
    sample_time = INHERITED

    def __init__(self, name, values):
        super().__init__(name, values)
        self.n_z = 1          # the diodes' conduction state, held over each base step

    # u = [S_a, S_b, enable, i, e, udc]; z = [conduction sign while blocked: -1, 0, +1]
    @staticmethod
    def output(t, x, z, u, p, y):
        udc = u[_HB_UDC]
        i = u[_HB_I]
        if u[_HB_ENABLE] > 0.5:
            s = u[_HB_GATES] - u[_HB_GATES + 1]
            y[_BR_U_AB] = s * udc
            y[_BR_I_DC] = s * i
            y[_BR_DIODE] = 0.0
        else:
            y[_BR_U_AB], y[_BR_I_DC] = _blocked(z[0], i, u[_HB_E], udc)
            y[_BR_DIODE] = 1.0

    @staticmethod
    def update(t, x, z, u, p, y):
        z[0] = _conduction(u[_HB_I], u[_HB_E], u[_HB_UDC])


_HB_GATES, _HB_ENABLE, _HB_I, _HB_E, _HB_UDC = port_offsets(HBridge.inputs, "gates", "enable", "i", "e", "udc")
_BR_U_AB, _BR_I_DC, _BR_DIODE = port_offsets(HBridge.outputs, "u_ab", "i_dc", "diode")   # both bridges


@register
class AveragedHBridge(Block):
    """Averaged model of an H-bridge with its PWM: the switching function replaced by the
    modulating signal (docs/crh5.md, section 'Rectifiers and SPWM', "averaged model"); no carrier
    harmonics.

    Equations: released: u_ab = m·u_dc, i_dc = m·i (m clipped to [−1, 1]); blocked: as
    ``power.HBridge`` (conduction sign held over each base step). It has the same ports as the
    PWM and the bridge together (``m`` in place of the gates), so a diagram switches between the
    two models by swapping one subsystem.
    """

    type_name = "power.AveragedHBridge"
    params: dict = {}
    inputs = {
        "m": In(width=1, doc="modulating signal, clipped to −1…1"),
        "enable": In(width=1, doc="pulses released (> 0.5); blocked: a diode bridge"),
        "i": In(width=1, doc="AC current into the bridge, A"),
        "e": In(width=1, doc="emf behind the winding, V"),
        "udc": In(width=1, doc="DC-link voltage, V"),
    }
    outputs = HBridge.outputs
    sample_time = INHERITED

    def __init__(self, name, values):
        super().__init__(name, values)
        self.n_z = 1

    # u = [m, enable, i, e, udc]; z = [conduction sign while blocked]
    @staticmethod
    def output(t, x, z, u, p, y):
        udc = u[_AB_UDC]
        i = u[_AB_I]
        if u[_AB_ENABLE] > 0.5:
            m = min(max(u[_AB_M], -1.0), 1.0)
            y[_BR_U_AB] = m * udc
            y[_BR_I_DC] = m * i
            y[_BR_DIODE] = 0.0
        else:
            y[_BR_U_AB], y[_BR_I_DC] = _blocked(z[0], i, u[_AB_E], udc)
            y[_BR_DIODE] = 1.0

    @staticmethod
    def update(t, x, z, u, p, y):
        z[0] = _conduction(u[_AB_I], u[_AB_E], u[_AB_UDC])


_AB_M, _AB_ENABLE, _AB_I, _AB_E, _AB_UDC = port_offsets(AveragedHBridge.inputs, "m", "enable", "i", "e", "udc")


_PWM_MODES = ("unipolar", "bipolar")


@numba.njit(cache=True, nogil=True)
def _triangle(ph: float) -> float:
    """The carrier at phase ph (any real: taken modulo 1)."""
    ph -= math.floor(ph)
    return 1.0 - 4.0 * abs(ph - 0.5)


@numba.njit(cache=True, nogil=True)
def _fraction_below(m: float, ph0: float, dph: float) -> float:
    """Fraction of the phase interval [ph0, ph0 + dph) (0 ≤ ph0 < 1, 0 < dph < 1/2) in which the
    triangular carrier is below m: the interval is cut at the carrier's vertices (phases 1/2 and
    1), on each piece the carrier is linear and the crossing is found exactly."""
    ph1 = ph0 + dph
    below = 0.0
    a = ph0
    while a < ph1:
        b = ph1
        for vertex in (0.5, 1.0, 1.5):
            if a < vertex < b:
                b = vertex
        ca = _triangle(a)           # the carrier is continuous: its values at the piece's ends
        d = _triangle(b) - ca       # give the piece's line
        if d == 0.0:
            f = 1.0 if ca < m else 0.0
        else:
            x = (m - ca) / d
            x = min(max(x, 0.0), 1.0)
            f = x if d > 0.0 else 1.0 - x
        below += f * (b - a)
        a = b
    return below / dph


@register
class SPWM(Block):
    """Sinusoidal PWM of one H-bridge: the modulating signal compared with a triangular carrier.

    Equations: phase φ = frac(f_c·t + shift/360); triangle c = 1 − 4|φ − 1/2| ∈ [−1, 1]
    (−1 at φ = 0, +1 at φ = 1/2). Unipolar (3-level): S_a = [m > c], S_b = [−m > c],
    u_ab ∈ {−u_dc, 0, u_dc}, first carrier group at 2 f_c. Bipolar (2-level): S_a = [m > c],
    S_b = 1 − S_a, first group at f_c. For N parallel bridges shift the carriers by
    (k−1)·360/(2N) degrees (unipolar) or (k−1)·360/N (bipolar): two unipolar bridges at 90°
    cancel the 2 f_c group in the summed current. The block is sampled: give it
    ``sample_time: dt`` (the base step), so that the switching state is held over each step.

    ``interpolate: false`` (the default) compares m with c at the start of each step, so every
    edge falls on the step grid (an edge moves by a whole step, 10 µs of u_dc across the winding,
    when m changes by the carrier's slope times one step, 4 f_c·dt). ``interpolate: true`` places
    the edges inside the step: with m held over the step [t, t + T) and c linear in time between
    its vertices, S_a is the fraction of the step in which m > c (S_b likewise with −m), so
    ``power.HBridge`` applies the step's mean terminal voltage, as a converter whose edges fall
    anywhere in time does; the gates are then continuous in m. T is the block's sample period,
    and f_c·T must be below 1/2 (at most one carrier vertex inside a step).
    """

    type_name = "power.SPWM"
    params = {
        "f_carrier_hz": Param("float", 250.0, unit="Hz", min=0.0, doc="carrier frequency"),
        "shift_deg": Param("float", 0.0, unit="deg", doc="carrier phase shift, degrees of the carrier period"),
        "mode": Param("choice", "unipolar", choices=_PWM_MODES, doc="'unipolar' or 'bipolar'"),
        "interpolate": Param("bool", False,
                             doc="false: gates 0/1 from m and c at the step's start (edges on the step grid); "
                                 "true: the fraction of the step each gate is on (edges inside the step)"),
    }
    inputs = {"m": In(width=1, doc="modulating signal (modulation index times the reference waveform), −1…1")}
    outputs = {
        "gates": Out(width=2, doc="S_a, S_b for ``power.HBridge``"),
        "carrier": Out(width=1, doc="the carrier c(t)"),
    }
    sample_time = INHERITED

    def pack(self):
        v = self.values
        interpolated = bool(v["interpolate"])
        ts = sample_period(self) if interpolated else 0.0
        if interpolated and not v["f_carrier_hz"] * ts < 0.5:
            raise ParamError(f"parameter 'interpolate': edges inside the step need f_carrier_hz · sample period < 1/2, "
                             f"got {v['f_carrier_hz']:g} Hz · {ts:g} s")
        return np.array([v["f_carrier_hz"], v["shift_deg"] / 360.0, float(_PWM_MODES.index(v["mode"])),
                         float(interpolated), ts])

    # p = [f_c, shift as a fraction of the period, mode, interpolated, T]; y = [S_a, S_b, c]
    @staticmethod
    def output(t, x, z, u, p, y):
        ph = p[_PWM_F] * t + p[_PWM_SHIFT]
        ph -= math.floor(ph)
        c = _triangle(ph)
        m = u[0]
        unipolar = p[_PWM_MODE] == 0.0
        if p[_PWM_INTERPOLATED] != 0.0:
            dph = p[_PWM_F] * p[_PWM_T]
            sa = _fraction_below(m, ph, dph)
            sb = _fraction_below(-m, ph, dph) if unipolar else 1.0 - sa
        else:
            sa = 1.0 if m > c else 0.0
            sb = (1.0 if -m > c else 0.0) if unipolar else 1.0 - sa
        y[_PWM_GATES] = sa
        y[_PWM_GATES + 1] = sb
        y[_PWM_CARRIER] = c


_PWM_F, _PWM_SHIFT, _PWM_MODE, _PWM_INTERPOLATED, _PWM_T = range(5)
_PWM_GATES, _PWM_CARRIER = port_offsets(SPWM.outputs, "gates", "carrier")


@register
class DCLink(Block):
    """DC link: support capacitor and the optional series-resonant (100 Hz) filter branch.

    Equations: C_d du_dc/dt = Σ i_in − i_f − i_load − i_ch, where the braking chopper
    draws i_ch = u_dc/R_ch while u_dc > chopper_on_v (CRH5's CHF1/CHF2 dissipate braking energy
    in a rheostat; off with the default infinite threshold); with the filter
    L_2 di_f/dt = u_dc − u_C2 − R_2 i_f and C_2 du_C2/dt = i_f (resonance 1/(2π√(L_2 C_2)),
    100.3 Hz with the defaults). ``filter: false`` disconnects the branch: i_f = 0 is held and
    u_C2 follows u_dc, so switching it is a run-time change of one parameter, not a new
    schedule. Initial u_dc = u_C2 = ``udc0_v``, i_f = 0.
    """

    type_name = "power.DCLink"
    params = {
        "cd_f": Param("float", 6e-3, unit="F", min=1e-12, doc="support capacitance"),
        "filter": Param("bool", True, doc="with the series LC (100 Hz) branch"),
        "l2_h": Param("float", 0.84e-3, unit="H", min=1e-12, doc="filter inductance"),
        "c2_f": Param("float", 3e-3, unit="F", min=1e-12, doc="filter capacitance"),
        "r2_ohm": Param("float", 0.05, unit="ohm", min=0.0, doc="filter resistance"),
        "udc0_v": Param("float", 0.0, unit="V", doc="initial DC-link voltage"),
        "chopper_on_v": Param("float", math.inf, unit="V", doc="braking chopper conducts above this voltage"),
        "chopper_r_ohm": Param("float", 4.0, unit="ohm", min=1e-6, doc="braking chopper resistance"),
    }
    inputs = {"i_in": In(feedthrough=False, doc="currents into the link from the converters (summed), A"),
              "i_load": In(width=1, feedthrough=False, doc="load current drawn from the link, A")}
    outputs = {"udc": Out(width=1, unit="V", doc="DC-link voltage"),
               "i_filter": Out(width=1, unit="A", doc="current into the LC branch (0 without the filter)"),
               "u_c2": Out(width=1, unit="V", doc="voltage of the filter capacitor (= udc without the filter)")}
    sample_time = CONTINUOUS

    def __init__(self, name, values):
        super().__init__(name, values)
        self.n_x = 3      # with the filter off its two states are held (the branch is disconnected)

    def initial_x(self, seed):
        u0 = float(self.values["udc0_v"])
        return np.array([u0, 0.0, u0])

    def pack(self):
        v = self.values
        return np.array([v["cd_f"], v["l2_h"], v["c2_f"], v["r2_ohm"], v["chopper_on_v"], v["chopper_r_ohm"],
                         1.0 if v["filter"] else 0.0])

    # x = [udc, i_f, u_c2]; u = [i_in[n], i_load]; p = [C_d, L_2, C_2, R_2, U_ch, R_ch, filter]
    @staticmethod
    def output(t, x, z, u, p, y):
        y[_DC_UDC] = x[_DC_X_UDC]
        if p[_DC_FILTER] > 0.5:
            y[_DC_I_FILTER] = x[_DC_X_IF]
            y[_DC_U_C2] = x[_DC_X_UC2]
        else:
            y[_DC_I_FILTER] = 0.0
            y[_DC_U_C2] = x[_DC_X_UDC]

    @staticmethod
    def derivative(t, x, z, u, p, dx):
        s = -u[u.size - 1]
        for k in range(u.size - 1):
            s += u[k]
        if x[_DC_X_UDC] > p[_DC_CHOPPER_ON]:
            s -= x[_DC_X_UDC] / p[_DC_CHOPPER_R]
        if p[_DC_FILTER] > 0.5:
            dx[_DC_X_UDC] = (s - x[_DC_X_IF]) / p[_DC_CD]
            dx[_DC_X_IF] = (x[_DC_X_UDC] - x[_DC_X_UC2] - p[_DC_R2] * x[_DC_X_IF]) / p[_DC_L2]
            dx[_DC_X_UC2] = x[_DC_X_IF] / p[_DC_C2]
        else:
            dx[_DC_X_UDC] = s / p[_DC_CD]
            dx[_DC_X_IF] = 0.0
            dx[_DC_X_UC2] = dx[_DC_X_UDC]


_DC_CD, _DC_L2, _DC_C2, _DC_R2, _DC_CHOPPER_ON, _DC_CHOPPER_R, _DC_FILTER = range(7)
_DC_X_UDC, _DC_X_IF, _DC_X_UC2 = range(3)
_DC_UDC, _DC_I_FILTER, _DC_U_C2 = port_offsets(DCLink.outputs, "udc", "i_filter", "u_c2")
