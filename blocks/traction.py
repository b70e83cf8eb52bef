"""Traction blocks: the longitudinal dynamics of an EMU giving the DC-link power of one power
unit, and three DC-side equivalents of the traction inverter/motor load.

``traction.TrainModel`` turns a speed demand, the track gradient, a power-enable fraction and
the catenary voltage into the train's speed and the DC-link power of one power unit (one motor
car: one 4QC pair on one DC link), following the traction calculation and with the CRH5
defaults of docs/crh5.md, section 'Train and load'. The three load blocks turn that power into
the current drawn from the DC link (the three DC-side load models of the same section):

| block | current drawn | small-signal behaviour at the operating point |
|---|---|---|
| ``traction.ConstantPowerLoad`` | i = P / u_dc | incremental conductance −P/u_dc² (destabilising in traction) |
| ``traction.CurrentSourceLoad`` | i = P / U_nom | zero incremental conductance |
| ``traction.ResistiveCurrentLoad`` | i = u_dc/R_eq + I_eq | the Energies 2022 inverter equivalent |

Sign convention everywhere: power and current are positive in traction (drawn from the DC
link) and negative in regenerative braking (returned to it).
"""
from __future__ import annotations

import math

import numba
import numpy as np

from blocksim.block import CONTINUOUS, INHERITED, Block, In, Out, Param, ParamError
from blocksim.registry import register

from .helpers import port_offsets

#: standard gravity used by the gradient resistance, m/s² (M·g/1000 = 4.905 kN per ‰ for 500 t)
G_M_S2 = 9.81

_SCALE_MODES = ("limit", "product")


@numba.njit(cache=True, nogil=True)
def _forces(v_state: float, speed_ref_kmh: float, gradient_permille: float, power_scale: float,
            line_kv: float, p: np.ndarray) -> tuple[float, float, float, float, float]:
    """(v, F_e, F_demand, R(v), F_grade) of TrainModel: the speed (m/s, ≥ 0), the applied electric
    force within the force and power limits, the driver's demand, the running resistance and
    the gradient force. ``p`` as TrainModel.pack()."""
    v = max(v_state, 0.0)
    v_ref = max(speed_ref_kmh, 0.0) / 3.6
    s = min(max(power_scale, 0.0), 1.0)
    d = min(max(line_kv, 0.0) / p[_TM_LINE_KV_FULL], 1.0)
    resist = p[_TM_DAVIS_A] + (p[_TM_DAVIS_B] + p[_TM_DAVIS_C] * v) * v
    grade = p[_TM_GRADE_PER_PERMILLE] * gradient_permille
    demand = p[_TM_INERTIA] * p[_TM_SPEED_GAIN] * (v_ref - v) + resist + grade
    sf = s
    if p[_TM_PRODUCT] != 0.0:
        sf = 1.0
    if demand >= 0.0:
        fe = min(demand, sf * p[_TM_F_MAX])
        plim = sf * d * p[_TM_P_MAX]
        if fe * v > plim:
            fe = plim / v
    else:
        fe = max(demand, -sf * p[_TM_FB_MAX])
        plim = sf * d * p[_TM_PB_MAX]
        if -fe * v > plim:
            fe = -plim / v
    if p[_TM_PRODUCT] != 0.0:
        fe = s * fe
    return v, fe, demand, resist, grade


@register
class TrainModel(Block):
    """Longitudinal train dynamics (CRH5-like EMU) giving the DC-link power of one power unit.

    Equations. One continuous state, the speed v in m/s (v(0) = v0_kmh/3.6); v⁺ = max(v, 0).
    The longitudinal dynamics of a point mass on a gradient, in the Chinese traction-calculation
    convention (TB/T 1407): the unit gradient resistance in N per kN of train weight equals the
    gradient in ‰, so the gradient force is M·g·i/1000 (small angles: sin θ ≈ tan θ = i/1000):

        M(1+γ) dv/dt = F_e + F_f − R(v⁺) − M·g·i/1000
        R(v) = 1000·(a + b·V + c·V²) N,  V = 3.6·v km/h   (Davis running resistance, a, b, c in kN)

    The rotating masses (wheelsets, gears, rotors) add γ·M of inertia but no weight, so γ enters
    only the left side. R acts against motion; backward motion is not modelled (a stopped train
    is held by its brakes): dv/dt = 0 whenever v ≤ 0 and the net force is negative, and every
    output uses v⁺. At standstill R(0) = 1000·a, so a train at rest with no force stays at rest
    on any uphill and on a downhill gentler than 1000·R(0)/(M·g) ‰ (0.90 ‰ for the defaults:
    rolling resistance holds it), and starts rolling forward on a steeper one; R and every
    output are continuous in v.

    Force demand (a proportional speed controller with feed-forward of the resistances, so that
    the train holds v_ref with F = R + M g i/1000 whenever the limits allow):

        F_d = M(1+γ)·k_v·(v_ref − v⁺) + R(v⁺) + M·g·i/1000,   v_ref = max(speed_ref_kmh, 0)/3.6

    Limits. With the line derating d = min(max(line_kv, 0)/line_kv_full, 1) (the 4QC current
    limit makes the available power proportional to the voltage below 22.5 kV) and the enable
    fraction s = min(max(power_scale, 0), 1):

        traction (F_d ≥ 0): F_e = min(F_d, s_F·F_max, s_F·d·P_max/v⁺)
        braking  (F_d < 0): F_e = max(F_d, −s_F·F_b,max, −s_F·d·P_b,max/v⁺)

    (the power bound is skipped at v⁺ = 0, where it is infinite). In ``scale_mode: limit``
    (default) s_F = s: the fraction scales the force and power limits, so P_dc only falls once
    s·P_max drops below the demanded power; in ``scale_mode: product`` the limits use s_F = 1
    and the result is multiplied by s (F_e ← s·F_e), so P_dc ramps in proportion to s.
    F_e is continuous in v and in every input (a min/max of continuous functions, 0 at F_d = 0).
    The electric braking force is not faded at low speed.

    Friction brake (blending, off by default): the part of a braking demand the electric brake
    cannot take, F_f = max(min(F_d − F_e, 0), −F_f,max) with F_f,max = friction_force_max_n; it
    dissipates and never reaches the DC link. F_f = 0 in traction (there F_e ≤ F_d).

    Powers. P_wheel = F_e·v⁺ (whole train); the drive efficiency η applies from the DC link to
    the wheel in traction and from the wheel to the DC link in braking, and the train has N
    identical power units:

        P_dc = P_wheel/(N·η)  if P_wheel ≥ 0,    P_dc = P_wheel·η/N  if P_wheel < 0

    Both branches are 0 at P_wheel = 0, so P_dc is continuous when traction turns into braking.
    Steady states with the defaults (v = v_ref = 200 km/h, 25 kV): flat R = 40.0 kN, P_wheel
    2.22 MW, P_dc +0.48 MW; +20 ‰ F_d = 138 kN, power-limited to 99 kN (5.5 MW), P_dc +1.20 MW,
    dv/dt = −0.072 m/s²; −20 ‰ F_d = −58.1 kN, P_wheel −3.23 MW, P_dc −0.59 MW.

    Defaults: M = 500 t (451 t empty + 622 seats × 80 kg), γ = 0.08, Davis 4.4 + 0.040·V +
    0.00069·V² kN (fitted to the verified 0.11 m/s² residual acceleration at 200 km/h; not an
    official CRH5 formula), P_max = 5.5 MW (10 × 550 kW), η = 0.92, N = 5 motor cars.
    F_max = F_b,max = 300 kN is chosen here: it gives (300 − 4.4)/540 = 0.55 m/s² at start,
    consistent with the verified ≥ 0.5 m/s², and the constant-force region ends where
    F_max·v = P_max, at 66 km/h. k_v = 0.1 1/s makes a 10 s speed-tracking time constant.
    """

    type_name = "traction.TrainModel"
    params = {
        "mass_kg": Param("float", 500e3, unit="kg", min=1.0, doc="train mass M (CRH5: 451 t empty + payload)"),
        "rotating_mass_factor": Param("float", 0.08, min=0.0, doc="rotating-mass factor γ: inertia M(1+γ)"),
        "davis_a_kn": Param("float", 4.4, unit="kN", min=0.0, doc="Davis constant term a"),
        "davis_b_kn_per_kmh": Param("float", 0.040, unit="kN/(km/h)", min=0.0, doc="Davis linear term b"),
        "davis_c_kn_per_kmh2": Param("float", 0.00069, unit="kN/(km/h)^2", min=0.0,
                                     doc="Davis quadratic (aerodynamic) term c"),
        "p_wheel_max_w": Param("float", 5.5e6, unit="W", min=0.0,
                               doc="traction wheel-power limit of the whole train at full line voltage"),
        "p_brake_max_w": Param("float", 5.5e6, unit="W", min=0.0,
                               doc="electric-braking wheel-power limit of the whole train at full line voltage"),
        "max_force_n": Param("float", 300e3, unit="N", min=0.0, doc="starting tractive effort F_max"),
        "max_brake_force_n": Param("float", 300e3, unit="N", min=0.0, doc="largest electric braking force F_b,max"),
        "friction_force_max_n": Param("float", 0.0, unit="N", min=0.0,
                                      doc="friction brake taking the braking demand beyond the electric limit "
                                          "(0: no friction brake)"),
        "eta": Param("float", 0.92, min=1e-6, max=1.0, doc="drive efficiency η between DC link and wheel"),
        "n_power_units": Param("int", 5, min=1, doc="number of power units (motor cars) N sharing the wheel power"),
        "speed_gain": Param("float", 0.1, unit="1/s", min=0.0, doc="speed-tracking gain k_v of the driver/ATO"),
        "line_kv_full": Param("float", 22.5, unit="kV", min=1e-6,
                              doc="catenary voltage down to which the full power is available (∝ voltage below)"),
        "v0_kmh": Param("float", 0.0, unit="km/h", min=0.0, doc="initial speed"),
        "scale_mode": Param("choice", "limit", choices=_SCALE_MODES,
                            doc="'limit': power_scale scales the force and power limits; "
                                "'product': it multiplies the applied force"),
    }
    inputs = {
        "speed_ref_kmh": In(width=1, doc="speed demand of the driver/ATO, km/h (negative values are taken as 0)"),
        "gradient_permille": In(width=1, doc="track gradient i, ‰, + uphill"),
        "power_scale": In(width=1, doc="fraction of traction/braking allowed, 0..1 "
                                       "(1 normally, 0 in a neutral section)"),
        "line_kv": In(width=1, doc="catenary rms voltage, kV (derates the power limit below ``line_kv_full``)"),
    }
    outputs = {
        "p_dc_w": Out(width=1, unit="W", doc="DC-link power of ONE power unit (+ traction, − regeneration)"),
        "speed_kmh": Out(width=1, unit="km/h", doc="train speed"),
        "force_n": Out(width=1, unit="N",
                       doc="applied electric tractive (+) / braking (−) force at the wheels (no friction)"),
        "p_wheel_w": Out(width=1, unit="W", doc="wheel power of the whole train: force_n · v"),
    }
    sample_time = CONTINUOUS

    def __init__(self, name, values):
        super().__init__(name, values)
        self.n_x = 1

    def pack(self):
        v = self.values
        m = float(v["mass_kg"])
        return np.array([
            m * (1.0 + float(v["rotating_mass_factor"])),        # 0  M(1+γ), kg
            m * G_M_S2 / 1000.0,                                  # 1  gradient force per ‰, N
            1000.0 * float(v["davis_a_kn"]),                      # 2  a, N
            1000.0 * 3.6 * float(v["davis_b_kn_per_kmh"]),        # 3  b, N/(m/s)
            1000.0 * 3.6 * 3.6 * float(v["davis_c_kn_per_kmh2"]),  # 4  c, N/(m/s)²
            float(v["max_force_n"]),                              # 5  F_max
            float(v["max_brake_force_n"]),                        # 6  F_b,max
            float(v["p_wheel_max_w"]),                            # 7  P_max
            float(v["p_brake_max_w"]),                            # 8  P_b,max
            float(v["eta"]),                                      # 9  η
            float(v["n_power_units"]),                            # 10 N
            float(v["speed_gain"]),                               # 11 k_v, 1/s
            float(v["line_kv_full"]),                             # 12 kV
            float(v["friction_force_max_n"]),                     # 13 F_f,max
            1.0 if v["scale_mode"] == "product" else 0.0,         # 14 scale mode
        ])

    def initial_x(self, seed):
        return np.array([float(self.values["v0_kmh"]) / 3.6])

    # p: see pack(); u = [speed_ref_kmh, gradient_permille, power_scale, line_kv]; x = [v (m/s)]
    # output and derivative share the force computation (_forces, a jitted helper).
    @staticmethod
    def output(t, x, z, u, p, y):
        v, fe, demand, resist, grade = _forces(x[0], u[_TM_SPEED_REF], u[_TM_GRADIENT], u[_TM_POWER_SCALE],
                                               u[_TM_LINE_KV], p)
        pw = fe * v
        if pw >= 0.0:
            y[_TM_P_DC] = pw / (p[_TM_N_UNITS] * p[_TM_ETA])
        else:
            y[_TM_P_DC] = pw * p[_TM_ETA] / p[_TM_N_UNITS]
        y[_TM_SPEED] = 3.6 * v
        y[_TM_FORCE] = fe
        y[_TM_P_WHEEL] = pw

    @staticmethod
    def derivative(t, x, z, u, p, dx):
        v, fe, demand, resist, grade = _forces(x[0], u[_TM_SPEED_REF], u[_TM_GRADIENT], u[_TM_POWER_SCALE],
                                               u[_TM_LINE_KV], p)
        ff = max(min(demand - fe, 0.0), -p[_TM_FF_MAX])
        net = fe + ff - resist - grade
        if x[0] <= 0.0 and net < 0.0:
            dx[0] = 0.0
        else:
            dx[0] = net / p[_TM_INERTIA]


# positions in TrainModel's p (the order of its pack()), u and y
(_TM_INERTIA, _TM_GRADE_PER_PERMILLE, _TM_DAVIS_A, _TM_DAVIS_B, _TM_DAVIS_C, _TM_F_MAX, _TM_FB_MAX, _TM_P_MAX,
 _TM_PB_MAX, _TM_ETA, _TM_N_UNITS, _TM_SPEED_GAIN, _TM_LINE_KV_FULL, _TM_FF_MAX, _TM_PRODUCT) = range(15)
_TM_SPEED_REF, _TM_GRADIENT, _TM_POWER_SCALE, _TM_LINE_KV = port_offsets(
    TrainModel.inputs, "speed_ref_kmh", "gradient_permille", "power_scale", "line_kv")
_TM_P_DC, _TM_SPEED, _TM_FORCE, _TM_P_WHEEL = port_offsets(TrainModel.outputs, "p_dc_w", "speed_kmh", "force_n",
                                                           "p_wheel_w")


@register
class ConstantPowerLoad(Block):
    """Constant-power load on a DC link (load option 1): the current that draws the power P.

    Equations: i = P / max(u_dc, udc_min_v). Above udc_min_v the load draws exactly P
    (u_dc·i = P), with the negative incremental conductance −P/u_dc² that makes a CPL
    destabilising in traction; below it (precharge, a collapsed link) the current is capped at
    P/udc_min_v instead of diverging as u_dc → 0.
    """

    type_name = "traction.ConstantPowerLoad"
    params = {"udc_min_v": Param("float", 100.0, unit="V", min=1e-9,
                                 doc="voltage below which the current no longer grows (avoids i → ∞ at u_dc = 0)")}
    inputs = {
        "udc": In(width=1, doc="DC-link voltage, V"),
        "p_w": In(width=1, doc="load power, W (+ traction, − regeneration)"),
    }
    outputs = {"i": Out(width=1, unit="A", doc="current drawn from the DC link")}
    sample_time = INHERITED

    @staticmethod
    def output(t, x, z, u, p, y):
        y[0] = u[_CPL_P] / max(u[_CPL_UDC], p[0])


_CPL_UDC, _CPL_P = port_offsets(ConstantPowerLoad.inputs, "udc", "p_w")


@register
class CurrentSourceLoad(Block):
    """Current-source load on a DC link (load option 2): the current that draws P at the nominal voltage.

    Equations: i = P / U_nom with U_nom = udc_nom_v. The current does not depend on the actual
    DC-link voltage, so the power drawn is P·u_dc/U_nom (exactly P at u_dc = U_nom).
    """

    type_name = "traction.CurrentSourceLoad"
    params = {"udc_nom_v": Param("float", 3600.0, unit="V", min=1e-9, doc="nominal DC-link voltage U_nom")}
    inputs = {"p_w": In(width=1, doc="load power, W (+ traction, − regeneration)")}
    outputs = {"i": Out(width=1, unit="A", doc="current drawn from the DC link")}
    sample_time = INHERITED

    @staticmethod
    def output(t, x, z, u, p, y):
        y[0] = u[0] / p[0]


@register
class ResistiveCurrentLoad(Block):
    """Resistance in parallel with a current source (load option 3, the Energies 2022 inverter equivalent).

    Equations: i = u_dc/R_eq + I_eq, with the equivalent chosen from the power P and the
    fraction f = resistive_fraction of it that the resistance takes at the nominal voltage
    U_nom = udc_nom_v:

        1/R_eq = f·P/U_nom²,   I_eq = (1 − f)·P/U_nom
        i = f·P·u_dc/U_nom² + (1 − f)·P/U_nom

    so u_dc·i = P exactly at u_dc = U_nom for every f, and the incremental conductance is
    di/du_dc = f·P/U_nom². f = 1 is a pure resistor (R_eq = U_nom²/P), f = 0 the
    ``CurrentSourceLoad``; f = −1 gives R_eq = −U_nom²/P and I_eq = 2P/U_nom, the tangent of
    the constant-power load at U_nom (the linearised CPL). The conductance is written as f·P
    rather than through R_eq, so P = 0 gives i = 0 without an infinite resistance, and R_eq,
    I_eq follow P as it changes. The Energies 2022 paper (CRH5, "inverter system = load
    resistance in parallel with a current source", verified by impedance measurement) does not
    give the split in its abstract; the default f = 0.5 is a placeholder.
    """

    type_name = "traction.ResistiveCurrentLoad"
    params = {"udc_nom_v": Param("float", 3600.0, unit="V", min=1e-9, doc="nominal DC-link voltage U_nom"),
              "resistive_fraction": Param("float", 0.5, min=-1.0, max=1.0,
                                          doc="fraction f of P taken by the resistance at U_nom "
                                              "(1: resistor, 0: current source, -1: linearised CPL)")}
    inputs = {
        "udc": In(width=1, doc="DC-link voltage, V"),
        "p_w": In(width=1, doc="load power at the nominal voltage, W (+ traction, − regeneration)"),
    }
    outputs = {"i": Out(width=1, unit="A", doc="current drawn from the DC link")}
    sample_time = INHERITED

    def pack(self):
        un = float(self.values["udc_nom_v"])
        f = float(self.values["resistive_fraction"])
        if not math.isfinite(un):
            raise ParamError("parameter 'udc_nom_v' must be finite")
        return np.array([f / (un * un), (1.0 - f) / un])

    # p = [f/U_nom², (1 − f)/U_nom]
    @staticmethod
    def output(t, x, z, u, p, y):
        y[0] = u[_RCL_P] * (p[_RCL_G] * u[_RCL_UDC] + p[_RCL_I])


_RCL_UDC, _RCL_P = port_offsets(ResistiveCurrentLoad.inputs, "udc", "p_w")
_RCL_G, _RCL_I = range(2)
