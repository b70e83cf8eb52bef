"""Whole-engine tests of discrete and multi-rate diagrams.

References: scipy.signal.dlsim of a closed loop whose transfer function is derived by hand
(numpy.polymul / polyadd), numpy evaluations of sampled-and-held signals with hit times
worked out in integer step counts, and hand-derived same-step values of algebraic chains.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

import blocksim

# ----------------------------------------------------------------------------------------------
# Discrete PI loop around a first-order discrete plant
# ----------------------------------------------------------------------------------------------
TS = 0.01
KP = 0.8
KI = 5.0
PI_STOP = 3.0

PI_YAML = f"""
blocksim: 1
name: pi_loop
solver: {{method: ode4, dt: {TS}, stop_time: {PI_STOP}}}
blocks:
  ref: {{type: sources.Step, params: {{step_time: 0.0, initial: 0.0, final: 1.0}}}}
  err: {{type: math.Sum, params: {{signs: "+-"}}}}
  pi: {{type: discrete.PID, params: {{kp: {KP}, ki: {KI}}}, sample_time: {TS}}}
  plant: {{type: discrete.TransferFunction, params: {{num: [0.1], den: [1.0, -0.9]}}, sample_time: {TS}}}
connections:
  - ref.y -> err.u1
  - plant.y -> err.u2
  - err.y -> pi.e
  - pi.u -> plant.u
log: {{signals: [ref.y, err.y, pi.u, plant.y]}}
"""


@pytest.fixture(scope="module")
def pi_result():
    sim = blocksim.load_string(PI_YAML, name="pi_loop.yaml").compile()
    return sim.run()


def closed_loop():
    """C(z) = kp + ki Ts/(z - 1) = (kp z - kp + ki Ts)/(z - 1), G(z) = 0.1/(z - 0.9);
    y/r = C G / (1 + C G) = Nc Ng / (Dc Dg + Nc Ng), u/r = C / (1 + C G) = Nc Dg / (Dc Dg + Nc Ng)."""
    Nc, Dc = np.array([KP, -KP + KI * TS]), np.array([1.0, -1.0])
    Ng, Dg = np.array([0.1]), np.array([1.0, -0.9])
    den = np.polyadd(np.polymul(Dc, Dg), np.polymul(Nc, Ng))
    return (np.polymul(Nc, Ng), den), (np.polymul(Nc, Dg), den)


def test_pi_closed_loop_matches_dlsim(pi_result):
    res = pi_result
    n = int(round(PI_STOP / TS)) + 1
    assert res.time.shape == (n,)
    t = np.arange(n) * TS
    np.testing.assert_allclose(res.time, t, rtol=1e-15, atol=1e-15)
    r = np.ones(n)
    np.testing.assert_array_equal(res["ref.y"], r)
    (ny, dy), (nu, du) = closed_loop()
    # the closed loop is stable (poles inside the unit circle): the comparison is meaningful
    assert np.all(np.abs(np.roots(dy)) < 1.0)
    _, y_ref = signal.dlsim((ny, dy, TS), r, t=t)
    _, u_ref = signal.dlsim((nu, du, TS), r, t=t)
    np.testing.assert_allclose(res["plant.y"], y_ref[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["pi.u"], u_ref[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["err.y"], 1.0 - y_ref[:, 0], rtol=0, atol=1e-12)


def test_pi_closed_loop_hand_values(pi_result):
    """The first samples by hand: y0 = 0, u0 = kp + 0 = 0.8; y1 = 0.1 u0 = 0.08,
    I1 = ki Ts e0 = 0.05, u1 = kp e1 + I1 = 0.8*0.92 + 0.05 = 0.786; and integral action drives y to 1."""
    y, u = pi_result["plant.y"], pi_result["pi.u"]
    assert y[0] == 0.0 and u[0] == pytest.approx(0.8, abs=1e-15)
    assert y[1] == pytest.approx(0.08, abs=1e-15)
    assert u[1] == pytest.approx(0.786, abs=1e-15)
    assert y[2] == pytest.approx(0.9 * 0.08 + 0.1 * 0.786, abs=1e-15)
    assert y[-1] == pytest.approx(1.0, abs=2e-3)


# ----------------------------------------------------------------------------------------------
# Multi-rate: fast continuous source, slow holds, offsets, slow-to-fast reads
# ----------------------------------------------------------------------------------------------
DT = 1.0e-3
F_HZ = 7.0
PHASE = 0.3
MR_STOP = 0.2
K_FAST = 2.5

MR_YAML = f"""
blocksim: 1
name: multirate
solver: {{method: ode4, dt: {DT}, stop_time: {MR_STOP}}}
seed: 42
blocks:
  sine: {{type: sources.Sine, params: {{frequency_hz: {F_HZ}, phase_rad: {PHASE}}}}}
  zoh: {{type: discrete.ZeroOrderHold, sample_time: 0.01}}
  zoh_off: {{type: discrete.ZeroOrderHold, sample_time: [0.01, 0.003]}}
  delay: {{type: discrete.UnitDelay, params: {{x0: -5.0}}, sample_time: 0.01}}
  noise: {{type: sources.Random, params: {{min: -1.0, max: 1.0}}, sample_time: 0.005}}
  fast: {{type: math.Gain, params: {{k: {K_FAST}}}, sample_time: {DT}}}
  mix: {{type: math.Sum, params: {{signs: "+-"}}}}
connections:
  - sine.y -> [zoh.u, zoh_off.u, mix.u2]
  - zoh.y -> [delay.u, mix.u1]
  - noise.y -> fast.u
log: {{signals: [sine.y, zoh.y, zoh_off.y, delay.y, noise.y, fast.y, mix.y]}}
"""


@pytest.fixture(scope="module")
def mr():
    sim = blocksim.load_string(MR_YAML, name="multirate.yaml").compile()
    res = sim.run()
    n = int(round(MR_STOP / DT)) + 1
    assert res.time.shape == (n,)
    return sim, res, np.arange(n)


def wave(k: np.ndarray) -> np.ndarray:
    return np.sin(2 * np.pi * F_HZ * (k * DT) + PHASE)


def test_rates_resolved(mr):
    sim, _, _ = mr
    rate = {n.path: n.rate for n in sim.layout.nodes}
    assert rate["sine"].kind == "continuous" and rate["mix"].kind == "continuous"
    assert (rate["zoh"].kind, rate["zoh"].period_ticks, rate["zoh"].offset_ticks) == ("discrete", 10, 0)
    assert (rate["zoh_off"].period_ticks, rate["zoh_off"].offset_ticks) == (10, 3)
    assert (rate["noise"].period_ticks, rate["fast"].period_ticks) == (5, 1)


def test_fast_sine_is_sampled_and_held_by_slow_zoh(mr):
    _, res, k = mr
    np.testing.assert_allclose(res["sine.y"], wave(k), rtol=0, atol=1e-13)
    hit = (k // 10) * 10                       # t_j = floor(t / 10 ms) * 10 ms, in steps
    np.testing.assert_allclose(res["zoh.y"], wave(hit), rtol=0, atol=1e-13)
    # held exactly between hits, and it changes at the hits
    z = res["zoh.y"]
    for j in range(0, k.size - 1, 10):
        assert np.all(z[j:j + 10] == z[j])
    assert np.all(np.diff(z[::10]) != 0.0)


def test_sample_time_offset_hits_at_the_right_steps(mr):
    _, res, k = mr
    y = res["zoh_off.y"]
    # hits at k = 3, 13, 23, ...; before the first hit the output is 0 (its initial value)
    before = k < 3
    np.testing.assert_array_equal(y[before], 0.0)
    last_hit = 3 + ((k - 3) // 10) * 10
    np.testing.assert_allclose(y[~before], wave(last_hit[~before]), rtol=0, atol=1e-13)
    changes = np.nonzero(np.diff(y))[0] + 1
    np.testing.assert_array_equal(changes, np.arange(3, k.size, 10))


def test_slow_unit_delay(mr):
    """A UnitDelay at 10 ms outputs the previous slow sample: x0 during the first period."""
    _, res, k = mr
    j = k // 10
    expected = np.where(j == 0, -5.0, wave(np.maximum(j - 1, 0) * 10))
    np.testing.assert_allclose(res["delay.y"], expected, rtol=0, atol=1e-13)


def test_slow_signal_read_by_fast_blocks(mr):
    _, res, k = mr
    noise, fast = res["noise.y"], res["fast.y"]
    # the 5 ms random source is held for 5 base steps and draws a new value at each hit
    blocks = noise[: (k.size // 5) * 5].reshape(-1, 5)
    assert np.all(blocks == blocks[:, :1])
    assert np.all(np.diff(noise[::5]) != 0.0)
    assert np.all((noise >= -1.0) & (noise < 1.0))
    # the base-rate gain sees the held value at every base step, same step
    np.testing.assert_array_equal(fast, K_FAST * noise)
    # a continuous Sum reading the slow hold and the fast sine, at every step
    np.testing.assert_array_equal(res["mix.y"], res["zoh.y"] - res["sine.y"])
    np.testing.assert_allclose(res["mix.y"], wave((k // 10) * 10) - wave(k), rtol=0, atol=1e-13)


def test_advance_and_signal_between_slow_hits(mr):
    """Stepping by hand: after advance(n) the held values are those of the last hit."""
    sim, _, _ = mr
    sim.reset()
    for n in (1, 6, 9, 10, 11, 27):
        sim.reset()
        sim.advance(n)
        assert sim.t == pytest.approx(n * DT, abs=1e-15)
        assert sim.signal("zoh.y")[0] == pytest.approx(wave(np.array((n // 10) * 10)), abs=1e-13)
        exp_off = 0.0 if n < 3 else wave(np.array(3 + ((n - 3) // 10) * 10))
        assert sim.signal("zoh_off.y")[0] == pytest.approx(exp_off, abs=1e-13)


# ----------------------------------------------------------------------------------------------
# Algebraic order: blocks and connections declared in reverse still compute in the same step
# ----------------------------------------------------------------------------------------------
ORDER_YAML = """
blocksim: 1
name: reverse_order
solver: {method: ode4, dt: 0.001, stop_time: 0.05}
blocks:
  out3: {type: math.Gain, params: {k: 5.0}}
  out2: {type: math.Sum, params: {signs: "+-"}}
  out1: {type: math.Gain, params: {k: 3.0}}
  clk: {type: sources.Clock}
  mem: {type: discrete.UnitDelay, params: {x0: 0.0}}
  acc: {type: math.Sum, params: {signs: "++"}}
  twice: {type: math.Gain, params: {k: 2.0}}
  one: {type: sources.Constant, params: {value: 1.0}}
connections:
  - twice.y -> mem.u
  - acc.y -> twice.u
  - mem.y -> acc.u2
  - one.y -> acc.u1
  - out2.y -> out3.u
  - clk.y -> out2.u2
  - out1.y -> out2.u1
  - clk.y -> out1.u
log: {signals: [out3.y, out2.y, out1.y, clk.y, acc.y, twice.y, mem.y]}
"""


def test_chain_declared_in_reverse_gives_same_step_results():
    sim = blocksim.load_string(ORDER_YAML, name="reverse_order.yaml").compile()
    res = sim.run()
    n = 51
    t = np.arange(n) * 0.001
    np.testing.assert_array_equal(res["clk.y"], t)
    np.testing.assert_array_equal(res["out1.y"], 3.0 * t)
    np.testing.assert_array_equal(res["out2.y"], 3.0 * t - t)
    np.testing.assert_array_equal(res["out3.y"], 5.0 * (3.0 * t - t))
    # feedback through a unit delay: acc(k) = 1 + 2 acc(k-1), acc(0) = 1 -> 2^(k+1) - 1
    k = np.arange(n, dtype=float)
    np.testing.assert_array_equal(res["acc.y"], 2.0 ** (k + 1) - 1.0)
    np.testing.assert_array_equal(res["twice.y"], 2.0 * (2.0 ** (k + 1) - 1.0))
    np.testing.assert_array_equal(res["mem.y"], np.concatenate([[0.0], 2.0 * (2.0 ** k[1:] - 1.0)]))
    # the sort put every reader after its driver
    pos = {nd.path: i for i, nd in enumerate(sim.layout.nodes)}
    assert pos["clk"] < pos["out1"] < pos["out2"] < pos["out3"]
    assert pos["one"] < pos["acc"] and pos["mem"] < pos["acc"] < pos["twice"]
