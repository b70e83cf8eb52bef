"""Whole-engine tests of the fixed-step solvers (ode1, ode2, ode4) on continuous diagrams.

Every expected number comes from an independent reference: closed-form solutions of linear
ODEs, the exact one-step amplification factor of each Runge-Kutta method on a linear
system (derived by hand below), and scipy.integrate.solve_ivp at tight tolerances.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import blocksim

# ----------------------------------------------------------------------------------------------
# RC low-pass: 1/(RC s + 1) driven by a unit step at t = 0
# ----------------------------------------------------------------------------------------------
RC = 1.0e-3          # R*C = 1 ms
RC_STOP = 5.0e-3     # five time constants
RC_DT = 1.0e-5       # 10 us

RC_YAML = """
blocksim: 1
name: rc_step_{method}
solver: {{method: {method}, dt: {dt:.17g}, stop_time: {stop:.17g}}}
parameters:
  R: 1000.0
  C: 1.0e-6
blocks:
  step: {{type: sources.Step, params: {{step_time: 0.0, initial: 0.0, final: 1.0}}}}
  rc: {{type: continuous.TransferFunction, params: {{num: [1.0], den: [R * C, 1.0]}}}}
connections:
  - step.y -> rc.u
log: {{signals: [step.y, rc.y]}}
"""


@functools.lru_cache(maxsize=None)
def rc_run(method: str, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(time, capacitor voltage) of the RC step response. The schedule does not depend on dt
    (dt is an argument of the compiled chunk), so each method compiles once."""
    text = RC_YAML.format(method=method, dt=dt, stop=RC_STOP)
    sim = blocksim.load_string(text, name=f"rc_step_{method}.yaml").compile()
    res = sim.run()
    n = int(round(RC_STOP / dt)) + 1
    assert res.time.shape == (n,) and res["rc.y"].shape == (n,)
    np.testing.assert_array_equal(res["step.y"], np.ones(n))   # the step is on from t = 0
    return res.time.copy(), res["rc.y"].copy()


def rc_exact(t: np.ndarray) -> np.ndarray:
    return 1.0 - np.exp(-t / RC)


def rc_error(method: str, dt: float) -> float:
    t, y = rc_run(method, dt)
    return float(np.max(np.abs(y - rc_exact(t))))


def test_rc_step_time_axis():
    t, _ = rc_run("ode4", RC_DT)
    k = np.arange(t.size)
    np.testing.assert_allclose(t, k * RC_DT, rtol=0, atol=1e-18)
    assert t[0] == 0.0 and t[-1] == pytest.approx(RC_STOP, abs=1e-15)


def test_rc_step_ode4_matches_analytic():
    t, y = rc_run("ode4", RC_DT)
    assert y[0] == 0.0
    err = np.abs(y - rc_exact(t))
    assert err.max() < 1e-6
    # RK4's global error here is ~ (dt/RC)^4 / 120 ~ 1e-10: much tighter than the 1e-6 asked for
    assert err.max() < 1e-9
    # the final value is within exp(-5) of 1
    assert y[-1] == pytest.approx(1.0 - math.exp(-5.0), abs=1e-9)


# The exact per-step amplification of each method on e' = -e/RC (e = 1 - y, constant input),
# with z = -dt/RC: ode1 R = 1 + z; ode2 (Heun) R = 1 + z + z^2/2; ode4 R = 1 + z + z^2/2 + z^3/6 + z^4/24.
AMPLIFICATION = {
    "ode1": lambda z: 1.0 + z,
    "ode2": lambda z: 1.0 + z + z * z / 2.0,
    "ode4": lambda z: 1.0 + z + z * z / 2.0 + z ** 3 / 6.0 + z ** 4 / 24.0,
}


@pytest.mark.parametrize("method", ["ode1", "ode2", "ode4"])
def test_rc_step_equals_the_methods_discrete_recurrence(method):
    """Each solver applied to a linear ODE is an exact linear recurrence: y_k = 1 - R(-dt/RC)^k."""
    t, y = rc_run(method, RC_DT)
    k = np.arange(t.size)
    expected = 1.0 - AMPLIFICATION[method](-RC_DT / RC) ** k
    np.testing.assert_allclose(y, expected, rtol=0, atol=1e-13)


@pytest.mark.parametrize("method, order, band", [
    ("ode1", 1, (1.85, 2.15)),
    ("ode2", 2, (3.7, 4.3)),
    ("ode4", 4, (14.0, 18.0)),
])
def test_rc_convergence_order(method, order, band):
    """Halving dt divides the global error by about 2**order."""
    e1 = rc_error(method, RC_DT)
    e2 = rc_error(method, RC_DT / 2)
    ratio = e1 / e2
    assert band[0] < ratio < band[1], (method, e1, e2, ratio)
    # the leading error term for this problem: ode1 max error ~ dt/(2 e RC) (at t = RC)
    if method == "ode1":
        assert e1 == pytest.approx(RC_DT / (2.0 * math.e * RC), rel=0.02)


def test_rc_error_levels_are_ordered():
    errs = [rc_error(m, RC_DT) for m in ("ode1", "ode2", "ode4")]
    assert errs[0] > 1e-4 > errs[1] > 1e-7 > errs[2]


# ----------------------------------------------------------------------------------------------
# Undamped LC tank at 100 Hz for 10 s (1e6 steps): energy conservation
# ----------------------------------------------------------------------------------------------
LC_DT = 1.0e-5
LC_STOP = 10.0
LC_DEC = 100
V0 = 2.0
L_H = 0.84e-3
F0_HZ = 100.0
C_F = 1.0 / ((2.0 * math.pi * F0_HZ) ** 2 * L_H)     # about 3.0 mF: resonance exactly at 100 Hz

# L di/dt = v and C dv/dt = -i, as two integrators closed through gains 1/L and -1/C
LC_YAML = """
blocksim: 1
name: lc_tank_{method}
solver: {{method: {method}, dt: {dt:.17g}, stop_time: {stop:.17g}}}
parameters:
  L: {L:.17g}
  f0: {f0:.17g}
  C: 1 / ((2 * pi * f0) ** 2 * L)
  V0: {V0:.17g}
blocks:
  cur: {{type: continuous.Integrator, params: {{initial: 0.0}}}}
  volt: {{type: continuous.Integrator, params: {{initial: V0}}}}
  inv_L: {{type: math.Gain, params: {{k: 1 / L}}}}
  inv_C: {{type: math.Gain, params: {{k: -1 / C}}}}
connections:
  - volt.y -> inv_L.u
  - inv_L.y -> cur.u
  - cur.y -> inv_C.u
  - inv_C.y -> volt.u
log: {{signals: [cur.y, volt.y], decimation: {dec}}}
"""


@functools.lru_cache(maxsize=None)
def lc_run(method: str):
    text = LC_YAML.format(method=method, dt=LC_DT, stop=LC_STOP, L=L_H, f0=F0_HZ, V0=V0, dec=LC_DEC)
    sim = blocksim.load_string(text, name=f"lc_tank_{method}.yaml").compile()
    res = sim.run()
    return res.time.copy(), res["cur.y"].copy(), res["volt.y"].copy(), res.wall_s


def lc_energy(i: np.ndarray, v: np.ndarray) -> np.ndarray:
    return 0.5 * L_H * i ** 2 + 0.5 * C_F * v ** 2


def test_lc_tank_log_shape_and_speed():
    t, i, v, wall = lc_run("ode4")
    n_steps = int(round(LC_STOP / LC_DT))
    assert n_steps == 1_000_000
    assert t.shape == (n_steps // LC_DEC + 1,) == i.shape == v.shape
    np.testing.assert_allclose(t, np.arange(t.size) * LC_DEC * LC_DT, rtol=1e-15, atol=1e-15)
    assert t[-1] == pytest.approx(LC_STOP, abs=1e-12)
    assert wall < 3.0, f"1e6 RK4 steps took {wall:.2f} s"


def test_lc_tank_ode4_conserves_energy():
    t, i, v, _ = lc_run("ode4")
    E = lc_energy(i, v)
    E0 = 0.5 * C_F * V0 ** 2
    assert E[0] == pytest.approx(E0, rel=1e-15)
    assert np.max(np.abs(E / E0 - 1.0)) < 1e-3          # 0.1 % over 10 s (1000 periods)
    # RK4's energy factor per step is exactly |R(i th)|^2 = 1 - th^6/72 + th^8/576 (th = w dt,
    # R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24): a slow decay of ~8.5e-10 after 1e6 steps
    th = LC_DT / math.sqrt(L_H * C_F)
    steps = np.arange(t.size) * LC_DEC
    predicted_drift = np.expm1(steps * np.log1p(-th ** 6 / 72.0 + th ** 8 / 576.0))
    assert predicted_drift[-1] == pytest.approx(-8.55e-10, rel=0.01)
    assert (E[-1] / E0 - 1.0) == pytest.approx(predicted_drift[-1], rel=0.05)
    np.testing.assert_allclose(E / E0 - 1.0, predicted_drift, rtol=0, atol=5e-11)


def test_lc_tank_ode4_follows_the_analytic_oscillation():
    """v = V0 cos(w t), i = V0 sqrt(C/L) sin(w t) with w = 1/sqrt(LC) = 2 pi 100 Hz."""
    t, i, v, _ = lc_run("ode4")
    w = 1.0 / math.sqrt(L_H * C_F)
    assert w == pytest.approx(2 * math.pi * F0_HZ, rel=1e-14)
    # RK4's phase error is ~ (w dt)^5 / 120 per step ~ 1e-7 rad after 1e6 steps
    np.testing.assert_allclose(v, V0 * np.cos(w * t), rtol=0, atol=1e-6 * V0)
    np.testing.assert_allclose(i, V0 * math.sqrt(C_F / L_H) * np.sin(w * t), rtol=0,
                               atol=1e-6 * V0 * math.sqrt(C_F / L_H))


def test_lc_tank_ode1_energy_grows_as_explicit_euler_predicts():
    """Explicit Euler on a harmonic oscillator multiplies the energy by exactly 1 + (w dt)^2
    per step (|1 + i w dt|^2), so after k steps by (1 + (w dt)^2)^k."""
    t, i, v, _ = lc_run("ode1")
    E = lc_energy(i, v)
    E0 = 0.5 * C_F * V0 ** 2
    w2dt2 = LC_DT ** 2 / (L_H * C_F)
    steps = np.arange(t.size) * LC_DEC
    predicted = np.exp(steps * np.log1p(w2dt2))
    growth = E[-1] / E0
    assert growth > 1.10                        # it grows (by far more than 10 %)
    assert growth == pytest.approx(predicted[-1], rel=0.01)
    assert predicted[-1] == pytest.approx(math.exp(1e6 * math.log1p((2 * math.pi * F0_HZ * LC_DT) ** 2)),
                                          rel=1e-9)
    # and at every logged sample, not only at the end
    np.testing.assert_allclose(E / E0, predicted, rtol=1e-9)


# ----------------------------------------------------------------------------------------------
# Mass-spring-damper with a sine force, against solve_ivp
# ----------------------------------------------------------------------------------------------
MSD = dict(m=0.5, c=0.4, k=200.0, F0=3.0, f=2.0, x0=0.01, v0=-0.2)
MSD_DT = 1.0e-4
MSD_STOP = 2.0
MSD_DEC = 10

MSD_YAML = """
blocksim: 1
name: msd
solver: {{method: ode4, dt: {dt:.17g}, stop_time: {stop:.17g}}}
parameters:
  m: {m:.17g}
  c: {c:.17g}
  k: {k:.17g}
blocks:
  force: {{type: sources.Sine, params: {{amplitude: {F0:.17g}, frequency_hz: {f:.17g}}}}}
  msd:
    type: continuous.StateSpace
    params:
      A: [[0.0, 1.0], [-k / m, -c / m]]
      B: [[0.0], [1 / m]]
      C: [[1.0, 0.0], [0.0, 1.0]]
      x0: [{x0:.17g}, {v0:.17g}]
connections:
  - force.y -> msd.u
log: {{signals: [force.y, msd.y], decimation: {dec}}}
"""


@pytest.fixture(scope="module")
def msd_result():
    text = MSD_YAML.format(dt=MSD_DT, stop=MSD_STOP, dec=MSD_DEC, **MSD)
    sim = blocksim.load_string(text, name="msd.yaml").compile()
    res = sim.run()
    return res.time.copy(), res["msd.y"].copy(), res["force.y"].copy()


def test_mass_spring_damper_against_solve_ivp(msd_result):
    t, y, F = msd_result
    p = MSD
    assert y.shape == (int(round(MSD_STOP / MSD_DT)) // MSD_DEC + 1, 2)
    np.testing.assert_allclose(F, p["F0"] * np.sin(2 * np.pi * p["f"] * t), rtol=0, atol=1e-14)

    def rhs(tt, s):
        x, v = s
        force = p["F0"] * math.sin(2 * math.pi * p["f"] * tt)
        return [v, (force - p["c"] * v - p["k"] * x) / p["m"]]

    ref = solve_ivp(rhs, (0.0, t[-1]), [p["x0"], p["v0"]], method="DOP853", t_eval=t, rtol=1e-12, atol=1e-14)
    assert ref.success
    x_ref, v_ref = ref.y
    amp_x = np.max(np.abs(x_ref))
    amp_v = np.max(np.abs(v_ref))
    assert amp_x > 1e-3                       # a real oscillation, not a trivially small signal
    assert np.max(np.abs(y[:, 0] - x_ref)) < 1e-8 * amp_x
    assert np.max(np.abs(y[:, 1] - v_ref)) < 1e-8 * amp_v
    # RK4 at w dt = 2e-3 is in fact ~1e-11 away (the reference is tighter than that)
    assert np.max(np.abs(y[:, 0] - x_ref)) < 1e-10 * amp_x
    assert np.max(np.abs(y[:, 1] - v_ref)) < 1e-10 * amp_v
    # initial conditions are the logged first sample
    assert y[0, 0] == p["x0"] and y[0, 1] == p["v0"]
