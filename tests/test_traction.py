"""Traction blocks (blocks/traction.py) against independent references.

- TrainModel in small YAML diagrams (ode4) against scipy's solve_ivp (rtol 1e-10) of the same
  ODE written out again below, independently of the block's kernels: an acceleration from
  standstill to 200 km/h, and a cruise over an uphill/downhill profile with a neutral section
  (power_scale ramped to 0 and back) and a catenary-voltage dip;
- the steady-state table of docs/crh5.md, section 'Train and load', worked out by hand from the
  formulas, and
  the table's rounded values as a sanity check;
- the three DC-side loads against their closed forms.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import blocksim
from blocksim.block import ParamError
from blocksim.testing import BlockHarness

# ----------------------------------------------------------------------------------------------
# Independent reference of the longitudinal model (docs/crh5.md, section 'Train and load')
# ----------------------------------------------------------------------------------------------
G = 9.81
DEFAULTS = dict(M=500e3, gamma=0.08, a_kn=4.4, b_kn=0.040, c_kn=0.00069, p_max=5.5e6, p_bmax=5.5e6,
                f_max=300e3, f_bmax=300e3, f_fric=0.0, eta=0.92, n_mc=5, kv=0.1, u_full=22.5)


def ref_forces(v, vref_kmh, grade, scale, line_kv, prm=DEFAULTS, product=False):
    """(electric force, friction force, running resistance, gradient force), all in N.
    Written with speeds in km/h for the Davis formula (the block converts the coefficients)."""
    v = max(v, 0.0)
    V = 3.6 * v                                            # km/h
    R = (prm["a_kn"] + prm["b_kn"] * V + prm["c_kn"] * V ** 2) * 1e3
    Fg = prm["M"] * G * grade / 1000.0                     # N/kN of weight = ‰
    meff = prm["M"] * (1.0 + prm["gamma"])
    Fd = meff * prm["kv"] * (max(vref_kmh, 0.0) / 3.6 - v) + R + Fg
    s = float(np.clip(scale, 0.0, 1.0))
    d = float(np.clip(line_kv / prm["u_full"], 0.0, 1.0))
    sl = 1.0 if product else s
    if Fd >= 0.0:
        bounds = [Fd, sl * prm["f_max"]] + ([sl * d * prm["p_max"] / v] if v > 0 else [])
        F = min(bounds)
    else:
        bounds = [Fd, -sl * prm["f_bmax"]] + ([-sl * d * prm["p_bmax"] / v] if v > 0 else [])
        F = max(bounds)
    if product:
        F *= s
    Ff = 0.0
    if Fd < F:                                             # braking demand the electric brake cannot take
        Ff = max(Fd - F, -prm["f_fric"])
    return F, Ff, R, Fg


def ref_accel(v, vref_kmh, grade, scale, line_kv, prm=DEFAULTS, product=False):
    F, Ff, R, Fg = ref_forces(v, vref_kmh, grade, scale, line_kv, prm, product)
    net = F + Ff - R - Fg
    if v <= 0.0 and net < 0.0:
        return 0.0
    return net / (prm["M"] * (1.0 + prm["gamma"]))


def ref_pdc(v, vref_kmh, grade, scale, line_kv, prm=DEFAULTS, product=False):
    F = ref_forces(v, vref_kmh, grade, scale, line_kv, prm, product)[0]
    pw = F * max(v, 0.0)
    return pw / (prm["n_mc"] * prm["eta"]) if pw > 0 else pw * prm["eta"] / prm["n_mc"]


def solve_reference(t_end, v0, inputs, breaks, t_eval, product=False):
    """solve_ivp (DOP853, rtol = atol = 1e-12: RK45 at rtol 1e-10 drifts by ~2e-6 km/h over 300 s,
    more than the fixed-step ode4 diagram at dt = 1 ms), restarted at every breakpoint of the
    input profiles, where the inputs have kinks."""
    edges = sorted({0.0, t_end, *[b for b in breaks if 0.0 < b < t_end]})
    ts, vs = [], []
    v = v0
    for t0, t1 in zip(edges[:-1], edges[1:]):
        sel = t_eval[(t_eval >= t0) & (t_eval <= t1)]
        sol = solve_ivp(lambda t, y: [ref_accel(y[0], *inputs(t), product=product)], (t0, t1), [v],
                        method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
        assert sol.success
        ts.append(sel)
        vs.append(sol.sol(sel)[0])
        v = sol.y[0, -1]
    t = np.concatenate(ts)
    t, idx = np.unique(t, return_index=True)
    return t, np.concatenate(vs)[idx]


TRAIN_YAML = """
blocksim: 1
name: {name}
solver: {{method: ode4, dt: {dt}, stop_time: {stop}}}
parameters: {{v0: {v0}}}
blocks:
  vref:  {{type: sources.PiecewiseLinear, params: {{times: {vref_t}, values: {vref_v}}}}}
  grade: {{type: sources.PiecewiseLinear, params: {{times: {grade_t}, values: {grade_v}}}}}
  scale: {{type: sources.PiecewiseLinear, params: {{times: {scale_t}, values: {scale_v}}}}}
  line:  {{type: sources.PiecewiseLinear, params: {{times: {line_t}, values: {line_v}}}}}
  train: {{type: traction.TrainModel, params: {{v0_kmh: v0{extra}}}}}
connections:
  - vref.y -> train.speed_ref_kmh
  - grade.y -> train.gradient_permille
  - scale.y -> train.power_scale
  - line.y -> train.line_kv
log: {{signals: [train.speed_kmh, train.p_dc_w, train.force_n, train.p_wheel_w], decimation: {dec}}}
"""


def train_diagram(tmp_path, name, stop, v0, vref, grade, scale, line, dt=1e-3, dec=100, extra=""):
    text = TRAIN_YAML.format(name=name, dt=dt, stop=stop, v0=v0, dec=dec, extra=extra,
                             vref_t=list(vref[0]), vref_v=list(vref[1]), grade_t=list(grade[0]),
                             grade_v=list(grade[1]), scale_t=list(scale[0]), scale_v=list(scale[1]),
                             line_t=list(line[0]), line_v=list(line[1]))
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return blocksim.load(path).compile()


def profiles(vref, grade, scale, line):
    def inputs(t):
        return tuple(float(np.interp(t, p[0], p[1])) for p in (vref, grade, scale, line))
    breaks = [b for p in (vref, grade, scale, line) for b in p[0]]
    return inputs, breaks


def compare(res, stop, v0_kmh, vref, grade, scale, line, tol_kmh, tol_w):
    inputs, breaks = profiles(vref, grade, scale, line)
    t = np.asarray(res.time)
    t_ref, v_ref = solve_reference(stop, v0_kmh / 3.6, inputs, breaks, t)
    np.testing.assert_allclose(t_ref, t, rtol=0, atol=1e-12)
    speed = res["train.speed_kmh"]
    err_v = np.max(np.abs(speed - 3.6 * v_ref))
    pdc_ref = np.array([ref_pdc(v, *inputs(tk)) for tk, v in zip(t, v_ref)])
    err_p = np.max(np.abs(res["train.p_dc_w"] - pdc_ref))
    assert err_v < tol_kmh, err_v
    assert err_p < tol_w, err_p
    # the outputs hang together: P_wheel = F·v, P_dc from P_wheel with η and N
    pw = res["train.p_wheel_w"]
    np.testing.assert_allclose(pw, res["train.force_n"] * speed / 3.6, rtol=1e-12, atol=1e-6)
    pdc = np.where(pw > 0, pw / (5 * 0.92), pw * 0.92 / 5)
    np.testing.assert_allclose(res["train.p_dc_w"], pdc, rtol=1e-12, atol=1e-6)
    return speed, pdc_ref


# ----------------------------------------------------------------------------------------------
# (a) whole diagrams against solve_ivp
# ----------------------------------------------------------------------------------------------

def test_acceleration_from_standstill_to_200_kmh(tmp_path):
    stop = 600.0
    vref = ([0.0, 1.0], [200.0, 200.0])
    grade = ([0.0, 1.0], [0.0, 0.0])
    scale = ([0.0, 1.0], [1.0, 1.0])
    line = ([0.0, 1.0], [25.0, 25.0])
    sim = train_diagram(tmp_path, "accel", stop, 0.0, vref, grade, scale, line)
    res = sim.run(stop_time=stop, log=None)
    speed, _ = compare(res, stop, 0.0, vref, grade, scale, line, tol_kmh=1e-7, tol_w=1e-2)
    t = np.asarray(res.time)
    # the three phases: constant force (300 kN) to 66 km/h, constant 5.5 MW, then tracking
    meff = 500e3 * 1.08
    a0 = (300e3 - 4.4e3) / meff
    assert (speed[1] - speed[0]) / 3.6 / (t[1] - t[0]) == pytest.approx(a0, rel=1e-3)
    assert res["train.force_n"][1] == pytest.approx(300e3, rel=1e-12)
    v_knee = 5.5e6 / 300e3 * 3.6                                    # 66 km/h
    mid = (speed > v_knee + 1.0) & (speed < 190.0)
    assert mid.sum() > 100
    np.testing.assert_allclose(res["train.p_wheel_w"][mid], 5.5e6, rtol=1e-12)
    np.testing.assert_allclose(res["train.p_dc_w"][mid], 5.5e6 / (5 * 0.92), rtol=1e-12)
    assert np.all(np.diff(speed) >= 0.0)
    assert 199.9 < speed[-1] <= 200.0
    # at the end the force is the one holding 200 km/h on the flat: R(200) = 40 kN, 0.48 MW per link
    assert res["train.force_n"][-1] == pytest.approx(40.0e3, rel=1e-3)


GRADE_PROFILE = ([0.0, 20.0, 40.0, 100.0, 140.0, 220.0, 250.0, 300.0],
                 [0.0, 0.0, 20.0, 20.0, -20.0, -20.0, 0.0, 0.0])
SCALE_PROFILE = ([0.0, 60.0, 62.0, 70.0, 72.0, 160.0, 162.0, 170.0, 172.0],   # two neutral sections
                 [1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0])
LINE_PROFILE = ([0.0, 80.0, 82.0, 92.0, 94.0], [25.0, 25.0, 19.0, 19.0, 25.0])


@pytest.mark.parametrize("mode", ["limit", "product"])
def test_uphill_downhill_sequence(tmp_path, mode):
    stop = 300.0
    vref = ([0.0, 250.0, 260.0, 300.0], [200.0, 200.0, 180.0, 180.0])
    extra = f", scale_mode: {mode}"
    sim = train_diagram(tmp_path, f"hills_{mode}", stop, 200.0, vref, GRADE_PROFILE, SCALE_PROFILE,
                        LINE_PROFILE, extra=extra)
    res = sim.run(stop_time=stop, log=None)
    product = mode == "product"
    inputs, breaks = profiles(vref, GRADE_PROFILE, SCALE_PROFILE, LINE_PROFILE)
    t = np.asarray(res.time)
    _, v_ref = solve_reference(stop, 200.0 / 3.6, inputs, breaks, t, product=product)
    speed = res["train.speed_kmh"]
    assert np.max(np.abs(speed - 3.6 * v_ref)) < 1e-7
    pdc_ref = np.array([ref_pdc(v, *inputs(tk), product=product) for tk, v in zip(t, v_ref)])
    assert np.max(np.abs(res["train.p_dc_w"] - pdc_ref)) < 1e-2
    pdc = res["train.p_dc_w"]
    # uphill at 20 ‰: power-limited, 1.20 MW per link, and 19 kV derates it to 19/22.5 of that
    up = (t > 45.0) & (t < 58.0)
    np.testing.assert_allclose(pdc[up], 5.5e6 / 4.6, rtol=1e-12)
    dip = (t > 84.0) & (t < 90.0)
    np.testing.assert_allclose(pdc[dip], 5.5e6 * 19.0 / 22.5 / 4.6, rtol=1e-12)
    # the neutral sections: no power at all
    for lo, hi in ((62.0, 70.0), (162.0, 170.0)):
        ns = (t >= lo) & (t <= hi)
        np.testing.assert_array_equal(pdc[ns], 0.0)
    # downhill: regeneration
    assert np.all(pdc[(t > 180.0) & (t < 220.0)] < -0.5e6)
    # P_dc is continuous: no sample-to-sample jump beyond what the ramps and the dynamics allow
    # (the fastest change is a neutral-section ramp, at most 1.2 MW over 2 s = 0.06 MW per 0.1 s)
    assert np.max(np.abs(np.diff(pdc))) < 0.07e6


def test_standstill_is_sane(tmp_path):
    """No rolling back, no resistance pushing backwards: with no force on an uphill the train
    stays at 0; on a downhill steeper than R(0)/(M g) it rolls forward."""
    const = lambda v: ([0.0, 1.0], [v, v])  # noqa: E731
    sim = train_diagram(tmp_path, "stand", 20.0, 0.0, const(0.0), const(10.0), const(0.0), const(25.0))
    res = sim.run(stop_time=20.0, log=None)
    np.testing.assert_array_equal(res["train.speed_kmh"], 0.0)
    np.testing.assert_array_equal(res["train.p_dc_w"], 0.0)
    # demanding 0 km/h with the drive on, on the flat: at rest, no power
    sim.set_param("grade.values", [0.0, 0.0])
    sim.set_param("scale.values", [1.0, 1.0])
    res = sim.run(stop_time=20.0, log=None)
    np.testing.assert_array_equal(res["train.speed_kmh"], 0.0)
    np.testing.assert_array_equal(res["train.p_dc_w"], 0.0)
    # -0.5 ‰ is gentler than 4.4 kN / 4.905 kN = 0.897 ‰: held by rolling resistance
    sim.set_param("grade.values", [-0.5, -0.5])
    sim.set_param("scale.values", [0.0, 0.0])
    res = sim.run(stop_time=20.0, log=None)
    np.testing.assert_array_equal(res["train.speed_kmh"], 0.0)
    # -5 ‰ with the drive off: rolls forward, a = (24.525 - 4.4) kN / 540 t at the start
    sim.set_param("grade.values", [-5.0, -5.0])
    res = sim.run(stop_time=20.0, log=None)
    t = np.asarray(res.time)
    a0 = (500e3 * G * 5.0 / 1000.0 - 4.4e3) / 540e3
    assert res["train.speed_kmh"][1] / 3.6 == pytest.approx(a0 * t[1], rel=1e-3)
    assert np.all(np.diff(res["train.speed_kmh"]) > 0.0)
    np.testing.assert_array_equal(res["train.p_dc_w"], 0.0)


# ----------------------------------------------------------------------------------------------
# (b) the steady-state table of docs/crh5.md, section 'Train and load'
# ----------------------------------------------------------------------------------------------

def _hand(v_kmh, grade):
    """Hand calculation, step by step as in the table: force to hold speed, wheel power to
    hold, clamped wheel power, P_dc per link, and the acceleration left over."""
    v = v_kmh / 3.6
    R = (4.4 + 0.040 * v_kmh + 0.00069 * v_kmh ** 2) * 1e3          # N
    Fg = 500e3 * 9.81 * grade / 1000.0                               # 4.905 kN per ‰
    F_hold = R + Fg
    P_hold = F_hold * v
    P = min(max(P_hold, -5.5e6), 5.5e6)
    P_dc = P / (5 * 0.92) if P > 0 else P * 0.92 / 5
    a = (P / v - F_hold) / (500e3 * 1.08)
    return F_hold, P_hold, P, P_dc, a


# (speed km/h, gradient ‰, table: force kN, wheel power to hold MW, applied MW, P_dc per link MW, a m/s²)
TABLE = [
    (200.0, 20.0, 138.0, 7.7, 5.5, 1.20, -0.07),
    (200.0, 0.0, 40.0, 2.2, 2.2, 0.48, 0.0),
    (200.0, -20.0, -58.0, -3.2, -3.2, -0.59, 0.0),
    (275.0, 30.0, 215.0, 16.4, 5.5, 1.20, -0.26),
    (275.0, -30.0, -80.0, -6.1, -5.5, -1.01, None),   # plus friction brake
]


@pytest.mark.parametrize("v_kmh, grade, f_kn, p_hold_mw, p_mw, pdc_mw, a", TABLE)
def test_steady_state_table(v_kmh, grade, f_kn, p_hold_mw, p_mw, pdc_mw, a):
    F_hold, P_hold, P, P_dc, acc = _hand(v_kmh, grade)
    # the table's rounded numbers
    assert F_hold / 1e3 == pytest.approx(f_kn, abs=0.6)
    assert P_hold / 1e6 == pytest.approx(p_hold_mw, abs=0.05)
    assert P / 1e6 == pytest.approx(p_mw, abs=0.05)
    assert P_dc / 1e6 == pytest.approx(pdc_mw, abs=0.005)
    assert P_dc / 2 / 1e6 == pytest.approx(pdc_mw / 2, abs=0.005)               # per 4QC
    if a is not None:
        assert acc == pytest.approx(a, abs=0.005)
    # the block at that speed with the demand equal to the speed (no tracking error)
    h = BlockHarness("traction.TrainModel", {"v0_kmh": v_kmh, "friction_force_max_n": 1e6})
    u = [v_kmh, grade, 1.0, 25.0]
    p_dc, speed, force, p_wheel = h.output(0.0, u)
    assert speed == pytest.approx(v_kmh, rel=1e-14)
    assert p_wheel == pytest.approx(P, rel=1e-12)
    assert p_dc == pytest.approx(P_dc, rel=1e-12)
    assert force == pytest.approx(P / (v_kmh / 3.6), rel=1e-12)
    dv = h.derivative(0.0, u)[0]
    if P == P_hold:                          # within the limits: the speed is held
        assert abs(dv) < 1e-15
    elif P > 0:                              # traction-limited: decelerates
        assert dv == pytest.approx(acc, rel=1e-12)
    else:                                    # electric brake saturated: the friction brake holds the speed
        assert abs(dv) < 1e-15
        h0 = BlockHarness("traction.TrainModel", {"v0_kmh": v_kmh})      # no friction brake: speeds up
        assert h0.derivative(0.0, u)[0] == pytest.approx(acc, rel=1e-12) and acc > 0


def test_steady_state_cruise_in_a_diagram(tmp_path):
    """200 km/h in a diagram: the flat holds speed at +0.48 MW per link; set to +20 ‰ it is
    power-limited at +1.20 MW and slows at 0.072 m/s²; at -20 ‰ it holds speed at -0.59 MW."""
    const = lambda v: ([0.0, 1.0], [v, v])  # noqa: E731
    sim = train_diagram(tmp_path, "cruise", 1.0, 200.0, const(200.0), const(0.0), const(1.0), const(25.0),
                        dec=10)
    for grade in (0.0, 20.0, -20.0):
        _, _, P, P_dc, acc = _hand(200.0, grade)
        sim.set_param("grade.values", [grade, grade])
        res = sim.run(stop_time=1.0, log=None)
        t = np.asarray(res.time)
        assert res["train.p_dc_w"][0] == pytest.approx(P_dc, rel=1e-12)
        dv = (res["train.speed_kmh"][1] - res["train.speed_kmh"][0]) / 3.6 / (t[1] - t[0])
        if grade == 20.0:
            assert dv == pytest.approx(acc, rel=1e-3)
            assert res["train.p_dc_w"][-1] == pytest.approx(5.5e6 / 4.6, rel=1e-12)
        else:
            np.testing.assert_allclose(res["train.speed_kmh"], 200.0, rtol=1e-12)
            np.testing.assert_allclose(res["train.p_dc_w"], P_dc, rtol=1e-9)


# ----------------------------------------------------------------------------------------------
# TrainModel kernel properties
# ----------------------------------------------------------------------------------------------

def test_kernels_match_the_reference_on_a_grid():
    rng = np.random.default_rng(1)
    for product in (False, True):
        params = {"friction_force_max_n": 50e3, "scale_mode": "product" if product else "limit"}
        prm = dict(DEFAULTS, f_fric=50e3)
        h = BlockHarness("traction.TrainModel", params)
        for _ in range(2000):
            v = float(rng.choice([0.0, rng.uniform(0, 90)]))
            u = [rng.uniform(-20, 300), rng.uniform(-35, 35), rng.uniform(-0.2, 1.2), rng.uniform(0, 30)]
            h.x[0] = v
            p_dc, speed, force, p_wheel = h.output(0.0, u)
            F, Ff, R, Fg = ref_forces(v, *u, prm=prm, product=product)
            assert force == pytest.approx(F, rel=1e-12, abs=1e-9)
            assert speed == pytest.approx(3.6 * v, rel=1e-15)
            assert p_wheel == pytest.approx(F * v, rel=1e-12, abs=1e-9)
            assert p_dc == pytest.approx(ref_pdc(v, *u, prm=prm, product=product), rel=1e-12, abs=1e-9)
            assert h.derivative(0.0, u)[0] == pytest.approx(ref_accel(v, *u, prm=prm, product=product),
                                                           rel=1e-12, abs=1e-15)


def test_pdc_is_continuous_through_the_traction_braking_change():
    """Sweeping the gradient at 200 km/h through -R/(Mg/1000) = -8.155 ‰, where the force
    changes sign, P_dc passes through 0 without a jump (the two efficiency branches meet at 0)."""
    h = BlockHarness("traction.TrainModel", {"v0_kmh": 200.0})
    grades = np.linspace(-8.2, -8.1, 2001)
    pdc = np.array([h.output(0.0, [200.0, g, 1.0, 25.0])[0] for g in grades])
    g0 = -40.0e3 / (500e3 * 9.81 / 1000.0)
    assert np.all(pdc[grades < g0] < 0) and np.all(pdc[grades > g0] > 0)
    step = np.max(np.abs(np.diff(pdc)))
    # away from 0 each slope is 4.905 kN/‰ · v / (N η) (traction) or · v η / N (braking)
    slope_t = 4.905e3 * (200 / 3.6) / (5 * 0.92)
    assert step <= slope_t * (grades[1] - grades[0]) * (1 + 1e-9)
    # also through the power limit, the force limit, and as the drive is switched off
    for sweep in ([200.0, 10.0, 1.0, 25.0], [60.0, 0.0, 1.0, 25.0]):
        vals = []
        for s in np.linspace(0.0, 1.0, 1001):
            u = list(sweep)
            u[2] = s
            vals.append(h.output(0.0, u)[0])
        assert np.max(np.abs(np.diff(vals))) < 5.5e6 / 4.6 / 1000 * 1.0001


def test_line_voltage_derating_and_power_scale_modes():
    h = BlockHarness("traction.TrainModel", {"v0_kmh": 200.0})
    up = [200.0, 20.0, 1.0, 19.0]
    assert h.output(0.0, up)[3] == pytest.approx(5.5e6 * 19.0 / 22.5, rel=1e-12)
    up[3] = 27.5                                        # above 22.5 kV: full power, not more
    assert h.output(0.0, up)[3] == pytest.approx(5.5e6, rel=1e-12)
    # cruise on the flat needs 2.22 MW; half the limit (2.75 MW) still allows it in 'limit' mode
    cruise = [200.0, 0.0, 0.5, 25.0]
    assert h.output(0.0, cruise)[3] == pytest.approx(40e3 * 200 / 3.6, rel=1e-12)
    cruise[2] = 0.3                                     # 1.65 MW allowed
    assert h.output(0.0, cruise)[3] == pytest.approx(0.3 * 5.5e6, rel=1e-12)
    hp = BlockHarness("traction.TrainModel", {"v0_kmh": 200.0, "scale_mode": "product"})
    cruise[2] = 0.5
    assert hp.output(0.0, cruise)[3] == pytest.approx(0.5 * 40e3 * 200 / 3.6, rel=1e-12)
    # regeneration is limited by p_brake_max_w and derated by the line voltage too
    hb = BlockHarness("traction.TrainModel", {"v0_kmh": 200.0, "p_brake_max_w": 2.0e6})
    assert hb.output(0.0, [200.0, -20.0, 1.0, 25.0])[3] == pytest.approx(-2.0e6, rel=1e-12)
    assert hb.output(0.0, [200.0, -20.0, 1.0, 18.0])[3] == pytest.approx(-2.0e6 * 0.8, rel=1e-12)
    # the structure: one state, every input direct feedthrough
    assert h.block.n_x == 1 and h.x[0] == pytest.approx(200.0 / 3.6)
    assert all(port.feedthrough for port in h.block.input_ports().values())


# ----------------------------------------------------------------------------------------------
# (c) the loads
# ----------------------------------------------------------------------------------------------

def test_constant_power_load():
    h = BlockHarness("traction.ConstantPowerLoad")
    for udc, p in [(3600.0, 1.2e6), (3000.0, -0.59e6), (3600.0, 0.0), (150.0, 1e5)]:
        i = h.output(0.0, [udc, p])[0]
        assert i == pytest.approx(p / udc, rel=1e-15)
        assert udc * i == pytest.approx(p, rel=1e-14, abs=1e-9)
    # below udc_min_v (default 100 V) the current stops growing; at 0 V it is finite
    assert h.output(0.0, [50.0, 1e5])[0] == pytest.approx(1e3, rel=1e-15)
    assert h.output(0.0, [0.0, 1e5])[0] == pytest.approx(1e3, rel=1e-15)
    assert h.output(0.0, [-10.0, 1e5])[0] == pytest.approx(1e3, rel=1e-15)
    h = BlockHarness("traction.ConstantPowerLoad", {"udc_min_v": 2000.0})
    assert h.output(0.0, [1000.0, 1.2e6])[0] == pytest.approx(600.0, rel=1e-15)


def test_current_source_load():
    h = BlockHarness("traction.CurrentSourceLoad")
    assert h.output(0.0, [1.2e6])[0] == pytest.approx(1.2e6 / 3600.0, rel=1e-15)
    assert h.output(0.0, [-0.59e6])[0] == pytest.approx(-0.59e6 / 3600.0, rel=1e-15)
    h = BlockHarness("traction.CurrentSourceLoad", {"udc_nom_v": 3000.0})
    assert h.output(0.0, [0.6e6])[0] == pytest.approx(200.0, rel=1e-15)


@pytest.mark.parametrize("f", [1.0, 0.5, 0.0, -1.0, 0.3])
def test_resistive_current_load(f):
    un = 3600.0
    h = BlockHarness("traction.ResistiveCurrentLoad", {"resistive_fraction": f})
    for p in (1.2e6, -0.59e6):
        R_eq = un ** 2 / (f * p) if f != 0 else math.inf
        I_eq = (1 - f) * p / un
        for udc in (3600.0, 3000.0, 3900.0, 0.0):
            i = h.output(0.0, [udc, p])[0]
            assert i == pytest.approx(udc / R_eq + I_eq, rel=1e-13, abs=1e-12)
        # exactly P at the nominal voltage, and a fraction f of it in the resistance
        assert un * h.output(0.0, [un, p])[0] == pytest.approx(p, rel=1e-14)
        if f != 0:
            assert un ** 2 / R_eq == pytest.approx(f * p, rel=1e-14)
        # incremental conductance f P / U²
        g = (h.output(0.0, [un + 1.0, p])[0] - h.output(0.0, [un - 1.0, p])[0]) / 2.0
        assert g == pytest.approx(f * p / un ** 2, rel=1e-9)
    assert h.output(0.0, [3600.0, 0.0])[0] == 0.0


def test_resistive_load_limits_and_cpl_tangent():
    # f = -1 is the constant-power load linearised at U_nom: value and slope match the CPL's
    p, un = 1.2e6, 3600.0
    lin = BlockHarness("traction.ResistiveCurrentLoad", {"resistive_fraction": -1.0})
    cpl = BlockHarness("traction.ConstantPowerLoad")
    assert lin.output(0.0, [un, p])[0] == pytest.approx(cpl.output(0.0, [un, p])[0], rel=1e-14)
    du = 1e-2
    g_cpl = (cpl.output(0.0, [un + du, p])[0] - cpl.output(0.0, [un - du, p])[0]) / (2 * du)
    g_lin = (lin.output(0.0, [un + du, p])[0] - lin.output(0.0, [un - du, p])[0]) / (2 * du)
    assert g_cpl == pytest.approx(-p / un ** 2, rel=1e-6)
    assert g_lin == pytest.approx(g_cpl, rel=1e-6)
    # f = 0 is the current source
    cs = BlockHarness("traction.ResistiveCurrentLoad", {"resistive_fraction": 0.0})
    src = BlockHarness("traction.CurrentSourceLoad")
    assert cs.output(0.0, [3000.0, p])[0] == pytest.approx(src.output(0.0, [p])[0], rel=1e-15)
    with pytest.raises(ParamError):
        BlockHarness("traction.ResistiveCurrentLoad", {"resistive_fraction": 1.5})


def test_loads_in_a_diagram(tmp_path):
    """The three loads compiled into one schedule, driven by a DC voltage and a power profile."""
    text = """
blocksim: 1
name: loads
solver: {method: ode4, dt: 1.0e-3, stop_time: 1.0}
blocks:
  udc: {type: sources.PiecewiseLinear, params: {times: [0, 1], values: [3000.0, 3900.0]}}
  p:   {type: sources.PiecewiseLinear, params: {times: [0, 0.5, 1], values: [1.2e6, 0.0, -0.6e6]}}
  cpl: {type: traction.ConstantPowerLoad}
  cs:  {type: traction.CurrentSourceLoad, params: {udc_nom_v: 3600}}
  rl:  {type: traction.ResistiveCurrentLoad, params: {resistive_fraction: 0.25}}
connections:
  - udc.y -> cpl.udc
  - p.y -> cpl.p_w
  - p.y -> cs.p_w
  - udc.y -> rl.udc
  - p.y -> rl.p_w
log: {signals: [udc.y, p.y, cpl.i, cs.i, rl.i]}
"""
    path = tmp_path / "loads.yaml"
    path.write_text(text)
    res = blocksim.load(path).compile().run(stop_time=1.0, log=None)
    t = np.asarray(res.time)
    u = 3000.0 + 900.0 * t
    p = np.interp(t, [0, 0.5, 1], [1.2e6, 0.0, -0.6e6])
    np.testing.assert_allclose(res["udc.y"], u, rtol=1e-12)
    np.testing.assert_allclose(res["cpl.i"], p / u, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(res["cs.i"], p / 3600.0, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(res["rl.i"], 0.25 * p * u / 3600.0 ** 2 + 0.75 * p / 3600.0, rtol=1e-10, atol=1e-9)
