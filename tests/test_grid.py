"""Tests of the grid blocks (SOGI, SOGI-PLL, Park, InversePark).

References, all independent of the blocks' code:
- SOGI: the continuous transfer functions D(s) = kωs/(s² + kωs + ω²), Q(s) = kω²/(s² + kωs + ω²)
  evaluated at s = jω, and the exact frequency response of the discretisation documented in
  blocks/grid.py, H(s_w)·(3 − z⁻¹)/(1 + z) with s_w = (2/T)(z − 1)/(z + 1), evaluated at z = e^{jωT};
  gain and phase of the simulated outputs come from a least-squares sinusoid fit over whole cycles.
- SOGI-PLL: the grid phase ωt + φ0 the source is built from; the linearised loop derived by hand
  (below, test_pll_frequency_step) simulated with scipy.signal.lsim; θ̂ = θ0 + ω0 t when free-running.
- Park / InversePark: numpy rotation matrices and the identities cos² + sin² = 1.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

import blocksim
from blocksim.block import ParamError
from blocksim.testing import BlockHarness

DT = 1.0e-5
K = math.sqrt(2.0)
W0 = 100.0 * math.pi
V_GRID = 2503.0            # peak secondary voltage of the CRH5 model (√2 · 1770 V)
KP, KI = 92.0, 4232.0      # ζ = 0.707, ω_n = 65 rad/s (docs/crh5.md, section 'PLL')


def run_yaml(tmp_path, text: str, stop: float, name: str = "d.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return blocksim.load(str(path)).compile().run(stop_time=stop, log=None)


def fit_sine(t: np.ndarray, y: np.ndarray, w: float) -> tuple[float, float]:
    """Least-squares fit y ≈ g·sin(wt + φ) (+ offset); returns (g, φ)."""
    X = np.c_[np.sin(w * t), np.cos(w * t), np.ones_like(t)]
    a, b, _ = np.linalg.lstsq(X, y, rcond=None)[0]
    return float(np.hypot(a, b)), float(np.arctan2(b, a))


def wrap_pi(a: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * a))


def sogi_tf(s, w0=W0, k=K):
    den = s * s + k * w0 * s + w0 * w0
    return k * w0 * s / den, k * w0 * w0 / den


# ----------------------------------------------------------------------------------------------
# SOGI
# ----------------------------------------------------------------------------------------------

SOGI_YAML = """
blocksim: 1
solver: {{method: ode4, dt: {dt}, stop_time: 0.3}}
blocks:
  src: {{type: sources.Sine, params: {{frequency_hz: {f}}}}}
  sogi: {{type: grid.SOGI, sample_time: {dt}}}
connections: ["src.y -> sogi.v"]
log: {{signals: [src.y, sogi.alpha, sogi.beta]}}
"""


@pytest.mark.parametrize("f_hz", [50.0, 45.0])
def test_sogi_frequency_response(tmp_path, f_hz):
    res = run_yaml(tmp_path, SOGI_YAML.format(dt=DT, f=f_hz), 0.3)
    t = res.time
    w = 2 * math.pi * f_hz
    # settled: the transient decays as exp(-kω0 t/2), e^-22 after 0.1 s; fit over 9 whole cycles
    n_cyc = 9
    m = (t >= 0.1 - 1e-12) & (t < 0.1 + n_cyc / f_hz - 1e-9)
    assert np.count_nonzero(m) == round(n_cyc / f_hz / DT)
    D, Q = sogi_tf(1j * w)
    # the discrete response the block's docstring states: Tustin-warped H times (3 − z⁻¹)/(1 + z)
    z = np.exp(1j * w * DT)
    Dd, Qd = (H * (3 - 1 / z) / (1 + z) for H in sogi_tf(2 / DT * (z - 1) / (z + 1)))
    for port, H, Hd in (("alpha", D, Dd), ("beta", Q, Qd)):
        g, ph = fit_sine(t[m], res[f"sogi.{port}"][m], w)
        # against the continuous SOGI: the documented errors are θ²/2 in gain (4.9e-6 at 50 Hz)
        # and about θ²/(6k) ≈ 1.2e-6 rad in phase, θ = ωT; the brief asked for 0.2 % and 0.2°
        assert g == pytest.approx(abs(H), rel=2e-5), port
        assert ph == pytest.approx(np.angle(H), abs=1e-5), port
        # against the exact discrete-time response: only the fit's rounding remains
        assert g == pytest.approx(abs(Hd), rel=1e-8), port
        assert ph == pytest.approx(np.angle(Hd), abs=1e-8), port
    if f_hz == 50.0:        # at the centre frequency: unit gain, 0° and −90°
        g, ph = fit_sine(t[m], res["sogi.alpha"][m], w)
        assert g == pytest.approx(1.0, rel=2e-5) and ph == pytest.approx(0.0, abs=1e-5)
        g, ph = fit_sine(t[m], res["sogi.beta"][m], w)
        assert g == pytest.approx(1.0, rel=2e-5) and ph == pytest.approx(-math.pi / 2, abs=1e-5)


def test_sogi_dc_and_widths():
    """D(0) = 0 and Q(0) = kω²/ω² = k (exact for the discretisation, r(1) = 1); one SOGI per element."""
    h = BlockHarness("grid.SOGI", {"omega_rad_s": 2 * math.pi * 60}, in_widths={"v": 2}, period_s=1e-4)
    assert h.z.size == 6
    h1 = BlockHarness("grid.SOGI", {"omega_rad_s": 2 * math.pi * 60}, period_s=1e-4)
    h2 = BlockHarness("grid.SOGI", {"omega_rad_s": 2 * math.pi * 60}, period_s=1e-4)
    rng = np.random.default_rng(1)
    for i in range(3000):
        u = np.array([3.0, -2.0]) if i >= 1000 else rng.normal(size=2)
        y, y1, y2 = h.output(i * 1e-4, u), h1.output(i * 1e-4, u[0]), h2.output(i * 1e-4, u[1])
        np.testing.assert_array_equal(y, [y1[0], y2[0], y1[1], y2[1]])
        h.update(i * 1e-4, u), h1.update(i * 1e-4, u[0]), h2.update(i * 1e-4, u[1])
    # 2000 steps (0.2 s) of a constant after the noise: transient e^(-kω·0.2/2) ~ 1e-23
    y = h.output(0.3, [3.0, -2.0])
    np.testing.assert_allclose(y, [0.0, 0.0, 3.0 * K, -2.0 * K], rtol=1e-12, atol=1e-12)


def test_sogi_has_no_feedthrough():
    h = BlockHarness("grid.SOGI", period_s=DT)
    assert not h.block.input_ports()["v"].feedthrough
    np.testing.assert_array_equal(h.output(0.0, 1.0e3), [0.0, 0.0])   # outputs are the states


# ----------------------------------------------------------------------------------------------
# SOGI-PLL
# ----------------------------------------------------------------------------------------------

PHI0 = 1.0
LOCK_STOP = 0.4
# v = V cos(ω0 t + 1) as a sine: sin(x + π/2) = cos x
LOCK_YAML = f"""
blocksim: 1
solver: {{method: ode4, dt: {DT}, stop_time: {LOCK_STOP}}}
blocks:
  src: {{type: sources.Sine, params: {{amplitude: {V_GRID}, frequency_hz: 50.0, phase_rad: {PHI0 + math.pi / 2}}}}}
  pll: {{type: grid.SOGIPLL, sample_time: {DT}}}
connections: ["src.y -> pll.v"]
log: {{signals: [src.y, pll.theta, pll.omega, pll.vd, pll.vq, pll.amplitude, pll.eps]}}
"""


@pytest.fixture(scope="module")
def lock(tmp_path_factory):
    return run_yaml(tmp_path_factory.mktemp("lock"), LOCK_YAML, LOCK_STOP)


def test_pll_locks_to_grid_phase(lock):
    t = lock.time
    theta = lock["pll.theta"]
    assert theta.min() >= 0.0 and theta.max() < 2 * math.pi
    err = wrap_pi(W0 * t + PHI0 - theta)
    assert abs(err[0]) == pytest.approx(PHI0)            # starts from θ̂(0) = 0
    # lock time: the last instant the error is 0.01 rad or more (1 % of the initial 1 rad).
    # The linear loop's t_s ≈ 4.6/(ζω_n) = 0.1 s; measured 0.088 s.
    t_lock = t[np.nonzero(np.abs(err) >= 0.01)[0][-1]]
    assert 0.05 < t_lock < 0.15
    late = t >= 0.2
    assert np.abs(err[late]).max() < 0.01
    # locked, the only error left is the SOGI's discretisation phase error (~1.2e-6 rad at 10 µs)
    assert np.abs(err[late]).max() < 1e-4
    # frequency, dq and amplitude when locked: ω̂ = ω, vd = V, vq = 0, ε = 0
    # (ω̂ still moves 1e-3 rad/s at 0.2 s: the loop's e^(−ζω_n t) tail; 1e-4 by 0.25 s)
    assert np.abs(lock["pll.omega"][t >= 0.25] - W0).max() < 1e-3
    np.testing.assert_allclose(lock["pll.vd"][late], V_GRID, rtol=1e-4)
    np.testing.assert_allclose(lock["pll.amplitude"][late], V_GRID, rtol=1e-4)
    assert np.abs(lock["pll.vq"][late]).max() < 1e-4 * V_GRID
    assert np.abs(lock["pll.eps"][late]).max() < 1e-4


def test_pll_outputs_are_consistent(lock):
    """eps = vq/amplitude, amplitude = √(vd² + vq²) (Park preserves the vector length), ω̂ in its limits."""
    vd, vq, amp, eps = (lock[f"pll.{p}"] for p in ("vd", "vq", "amplitude", "eps"))
    i = amp >= 1.0
    np.testing.assert_allclose(amp, np.hypot(vd, vq), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(eps[i], vq[i] / amp[i], rtol=1e-12, atol=1e-15)
    assert np.all(eps[~i] == 0.0)
    om = lock["pll.omega"]
    assert om.min() >= 2 * math.pi * 40 and om.max() <= 2 * math.pi * 60


@pytest.mark.parametrize("ts", [1.0e-4])
def test_pll_at_a_slower_rate(tmp_path, ts):
    """At the control rate of 100 µs the locked angle error stays ~θ²/(6k) = 1.2e-4 rad (θ = ω·Ts)
    thanks to the extrapolated trapezoid (a half-sample lag would be ωTs/2 = 1.6e-2 rad)."""
    res = run_yaml(tmp_path, LOCK_YAML.replace(f"sample_time: {DT}", f"sample_time: {ts}"), LOCK_STOP)
    n = int(round(ts / DT))
    t, theta = res.time[::n], res["pll.theta"][::n]     # at the PLL's hits
    err = wrap_pi(W0 * t + PHI0 - theta)
    late = t >= 0.25
    bound = (W0 * ts) ** 2 / (6 * K)
    assert np.abs(err[late]).max() < 2 * bound
    assert np.abs(err[late]).max() < 0.01


def test_pll_frequency_step(tmp_path):
    """Grid frequency 50 → 51 Hz (phase-continuous) at t1, after lock.

    Linearised loop, derived by hand: with the normalisation ε ≈ φ − θ̂ (unit gain), and
    sθ̂ = Ω̂, Ω̂ = (kp + ki/s)·E, E = Φ − θ̂, Φ = Ω_grid/s:
    Ω̂ = (kp s + ki)/s² · (Ω_grid − Ω̂), so Ω̂/Ω_grid = (kp s + ki)/(s² + kp s + ki).
    The SOGI adds its own dynamics: on the phase it acts as a first-order lag of
    τ = 2/(kω) = 4.5 ms (its poles' real part, −kω/2), E = (Φ − θ̂)/(τs + 1), giving
    Ω̂/Ω_grid = (kp s + ki)/(τs³ + s² + kp s + ki). With ω_c ≈ 100 rad/s that lag costs ~24° of
    phase margin, so ω̂ overshoots more than the 2nd-order model (peak 9.1 vs 7.6 rad/s): the
    2nd-order reference is off by about 8.5 % RMS of the step, the 3rd-order one by about 3 %
    (the rest is the 100 Hz ripple of the SOGI's D/Q imbalance while ω̂ ≠ ω_grid)."""
    t1, t_end = 0.3, 0.7
    phase = [PHI0, PHI0 + 2 * math.pi * 50 * t1, PHI0 + 2 * math.pi * 50 * t1 + 2 * math.pi * 51 * (t_end - t1)]
    text = f"""
blocksim: 1
solver: {{method: ode4, dt: {DT}, stop_time: {t_end}}}
blocks:
  phase: {{type: sources.PiecewiseLinear, params: {{times: [0.0, {t1}, {t_end}], values: {phase}}}}}
  cos: {{type: math.MathFunction, params: {{function: cos}}}}
  amp: {{type: math.Gain, params: {{k: {V_GRID}}}}}
  pll: {{type: grid.SOGIPLL, sample_time: {DT}}}
connections: ["phase.y -> cos.u", "cos.y -> amp.u", "amp.y -> pll.v"]
log: {{signals: [phase.y, pll.theta, pll.omega]}}
"""
    res = run_yaml(tmp_path, text, t_end)
    t, om = res.time, res["pll.omega"]
    step = 2 * math.pi * 1.0
    assert np.abs(om[(t > 0.25) & (t < t1)] - W0).max() < 1e-3          # locked before the step
    m = (t >= t1 - 1e-12) & (t <= t1 + 0.2 + 1e-9)
    tr = t[m] - t1
    u = np.full(tr.size, step)
    _, ref2, _ = signal.lsim(([KP, KI], [1.0, KP, KI]), u, tr)
    tau = 2.0 / (K * W0)
    _, ref3, _ = signal.lsim(([KP, KI], [tau, 1.0, KP, KI]), u, tr)
    rms2 = np.sqrt(np.mean((om[m] - W0 - ref2) ** 2)) / step
    rms3 = np.sqrt(np.mean((om[m] - W0 - ref3) ** 2)) / step
    assert rms2 < 0.10      # measured 0.085: the SOGI's lag (see the docstring)
    assert rms3 < 0.04      # measured 0.030
    assert rms3 < 0.5 * rms2
    # overshoot: more than the 2nd-order loop's, as the SOGI lag predicts
    assert (om[m] - W0).max() > ref2.max()
    assert om[-1] == pytest.approx(2 * math.pi * 51, abs=0.05)
    err = wrap_pi(res["phase.y"] - res["pll.theta"])
    assert np.abs(err[t > t_end - 0.1]).max() < 1e-3


def test_pll_free_runs_without_voltage(tmp_path):
    """v = 0 from the start: ε = 0 always, so ω̂ = ω0 and θ̂ = (θ0 + ω0 t) mod 2π."""
    theta0 = 5.9
    text = f"""
blocksim: 1
solver: {{method: ode4, dt: {DT}, stop_time: 0.1}}
blocks:
  zero: {{type: sources.Constant, params: {{value: 0.0}}}}
  pll: {{type: grid.SOGIPLL, params: {{theta0_rad: {theta0}, omega0_rad_s: 300.0}}, sample_time: {DT}}}
connections: ["zero.y -> pll.v"]
log: {{signals: [pll.theta, pll.omega, pll.eps]}}
"""
    res = run_yaml(tmp_path, text, 0.1)
    t = res.time
    assert np.all(res["pll.eps"] == 0.0)
    assert np.all(res["pll.omega"] == 300.0)
    np.testing.assert_allclose(wrap_pi(res["pll.theta"] - (theta0 + 300.0 * t)), 0.0, atol=1e-9)


def test_pll_holds_frequency_in_a_dead_section(tmp_path):
    """After lock the voltage vanishes: once the SOGI amplitude falls below min_amplitude_v
    (it decays as e^(−kω t/2), τ = 4.5 ms: from 2503 V to 1 V in about τ·ln 2503 = 35 ms),
    ε is exactly 0, the integrator holds and θ̂ advances at a constant ω̂ (free-running)."""
    t_off = 0.3
    text = f"""
blocksim: 1
solver: {{method: ode4, dt: {DT}, stop_time: 0.5}}
blocks:
  src: {{type: sources.Sine, params: {{amplitude: 1.0, frequency_hz: 50.0, phase_rad: {PHI0 + math.pi / 2}}}}}
  env: {{type: sources.Step, params: {{step_time: {t_off}, initial: {V_GRID}, final: 0.0}}}}
  mul: {{type: math.Product}}
  pll: {{type: grid.SOGIPLL, sample_time: {DT}}}
connections: ["src.y -> mul.u1", "env.y -> mul.u2", "mul.y -> pll.v"]
log: {{signals: [pll.theta, pll.omega, pll.amplitude, pll.eps]}}
"""
    res = run_yaml(tmp_path, text, 0.5)
    t, om, th, eps = res.time, res["pll.omega"], res["pll.theta"], res["pll.eps"]
    live = np.nonzero(eps != 0.0)[0][-1]
    t_dead = t[live + 1]
    assert t_off + 0.02 < t_dead < t_off + 0.06
    dead = t >= t_dead
    assert np.all(res["pll.amplitude"][dead] < 1.0)
    assert np.all(om[dead] == om[live + 1])                      # held frequency
    assert 2 * math.pi * 40 <= om[live + 1] <= 2 * math.pi * 60
    steps = wrap_pi(np.diff(th[dead]))
    np.testing.assert_allclose(steps, DT * om[live + 1], rtol=0, atol=1e-12)


def test_pll_anti_windup_and_wrap():
    """Clamping anti-windup, by hand on the kernels: at the upper limit with ε > 0 the integrator
    holds; with ε < 0 it integrates; θ̂ wraps into [0, 2π)."""
    ts = 1.0e-4
    h = BlockHarness("grid.SOGIPLL", {}, period_s=ts)
    w_max = 2 * math.pi * 60
    phi = 0.3
    # z = [v', qv', v(k−1), θ̂, I]: a locked-in-amplitude vector at angle φ, θ̂ = 0, I = 100 rad/s
    h.z[:] = [V_GRID * math.cos(phi), V_GRID * math.sin(phi), 0.0, 0.0, 100.0]
    y = h.output(0.0, 0.0)
    assert y[5] == pytest.approx(math.sin(phi), rel=1e-12)               # ε = sin(φ − θ̂)
    assert W0 + KP * y[5] + 100.0 > w_max and y[1] == w_max              # clamped
    h.update(0.0, 0.0)
    assert h.z[4] == 100.0                                                # held
    assert h.z[3] == pytest.approx(ts * w_max, rel=1e-12)
    h.z[:] = [V_GRID * math.cos(-phi), V_GRID * math.sin(-phi), 0.0, 2 * math.pi - 1e-3, 100.0]
    y = h.output(0.0, 0.0)
    assert y[5] == pytest.approx(math.sin(-phi - (2 * math.pi - 1e-3)), rel=1e-9)     # ε = sin(φ − θ̂) < 0
    assert y[1] == w_max                      # still clamped: 314.16 − 27.2 + 100 > 377
    h.update(0.0, 0.0)
    assert h.z[4] == pytest.approx(100.0 + ts * KI * y[5], rel=1e-12)    # integrates back out
    assert 0.0 <= h.z[3] < 2 * math.pi
    assert h.z[3] == pytest.approx(ts * w_max - 1e-3, rel=1e-9)          # wrapped past 2π


def test_pll_output_formulas():
    """vd, vq, amplitude, eps against the Park formulas for random states."""
    h = BlockHarness("grid.SOGIPLL", {"min_amplitude_v": 0.5}, period_s=DT)
    rng = np.random.default_rng(7)
    for _ in range(50):
        vp, qv, th = rng.normal(), rng.normal(), rng.uniform(0, 2 * math.pi)
        h.z[:] = [vp, qv, 0.0, th, 0.0]
        y = h.output(0.0, 0.0)
        R = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
        vd, vq = R @ [vp, qv]
        amp = math.hypot(vp, qv)
        eps = vq / amp if amp >= 0.5 else 0.0
        np.testing.assert_allclose(y, [th, min(max(W0 + KP * eps, 2 * math.pi * 40), 2 * math.pi * 60),
                                       vd, vq, amp, eps], rtol=1e-12, atol=1e-14)


def test_pll_rejects_inverted_limits():
    with pytest.raises(ParamError, match="omega_min_rad_s"):
        BlockHarness("grid.SOGIPLL", {"omega_min_rad_s": 400.0, "omega_max_rad_s": 300.0}, period_s=DT)


# ----------------------------------------------------------------------------------------------
# Park / InversePark
# ----------------------------------------------------------------------------------------------


def test_park_of_balanced_pair(tmp_path):
    """α = cos ωt, β = sin ωt at θ = ωt gives d = 1, q = 0; at θ = ωt − 0.4, d = cos 0.4, q = sin 0.4."""
    w = 2 * math.pi * 50
    text = f"""
blocksim: 1
solver: {{method: ode4, dt: {DT}, stop_time: 0.05}}
blocks:
  clock: {{type: sources.Clock}}
  wt: {{type: math.Gain, params: {{k: {w}}}}}
  cos: {{type: math.MathFunction, params: {{function: cos}}}}
  sin: {{type: math.MathFunction, params: {{function: sin}}}}
  lag: {{type: math.Sum, params: {{signs: "+-"}}}}
  offset: {{type: sources.Constant, params: {{value: 0.4}}}}
  park: {{type: grid.Park}}
  park2: {{type: grid.Park}}
connections:
  - clock.y -> wt.u
  - wt.y -> [cos.u, sin.u, park.theta, lag.u1]
  - offset.y -> lag.u2
  - cos.y -> [park.alpha, park2.alpha]
  - sin.y -> [park.beta, park2.beta]
  - lag.y -> park2.theta
log: {{signals: [park.d, park.q, park2.d, park2.q]}}
"""
    res = run_yaml(tmp_path, text, 0.05)
    np.testing.assert_allclose(res["park.d"], 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["park.q"], 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["park2.d"], math.cos(0.4), rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["park2.q"], math.sin(0.4), rtol=0, atol=1e-12)


def test_park_inverse_park_round_trip(tmp_path):
    text = f"""
blocksim: 1
solver: {{method: ode4, dt: {DT}, stop_time: 0.05}}
blocks:
  a: {{type: sources.Sine, params: {{amplitude: 2.0, frequency_hz: 7.0}}}}
  b: {{type: sources.Sine, params: {{amplitude: 0.5, frequency_hz: 3.0, phase_rad: 0.4, bias: 0.1}}}}
  th: {{type: sources.Ramp, params: {{slope: 300.0, initial_output: -1.0}}}}
  park: {{type: grid.Park}}
  ipark: {{type: grid.InversePark}}
connections:
  - a.y -> park.alpha
  - b.y -> park.beta
  - th.y -> [park.theta, ipark.theta]
  - park.d -> ipark.d
  - park.q -> ipark.q
log: {{signals: [a.y, b.y, th.y, park.d, park.q, ipark.alpha, ipark.beta]}}
"""
    res = run_yaml(tmp_path, text, 0.05)
    al, be, th = res["a.y"], res["b.y"], res["th.y"]
    np.testing.assert_allclose(res["ipark.alpha"], al, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["ipark.beta"], be, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["park.d"], al * np.cos(th) + be * np.sin(th), rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["park.q"], -al * np.sin(th) + be * np.cos(th), rtol=0, atol=1e-12)


def test_park_vector_width():
    """Width-n α/β with one shared θ, against numpy rotation matrices; the inverse undoes it."""
    rng = np.random.default_rng(3)
    park = BlockHarness("grid.Park", in_widths={"alpha": 3, "beta": 3, "theta": 1})
    ipark = BlockHarness("grid.InversePark", in_widths={"d": 3, "q": 3, "theta": 1})
    assert park.n_y == 6 and ipark.n_y == 6
    for _ in range(20):
        al, be, th = rng.normal(size=3), rng.normal(size=3), rng.uniform(-10, 10)
        dq = park.output(0.0, np.r_[al, be, th])
        R = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
        ref = R @ np.vstack([al, be])
        np.testing.assert_allclose(dq, ref.ravel(), rtol=0, atol=1e-13)
        ab = ipark.output(0.0, np.r_[dq, th])
        np.testing.assert_allclose(ab, np.r_[al, be], rtol=0, atol=1e-13)
        np.testing.assert_allclose(ab, (R.T @ ref).ravel(), rtol=0, atol=1e-13)
