"""The shipped DRL diagrams run their shipped policies inside the compiled schedule and hold the
DC link: after the start-up (pulses released at ~0.05 s, the load ramping in) u_dc stays within
the ±5 % band of 3600 V, and the agent acts (its actions are not the held zeros)."""
from __future__ import annotations

import functools
import os

import numpy as np
import pytest
import yaml

import blocksim

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@functools.lru_cache(maxsize=None)
def shipped_run(name: str):
    """The first 2 s of the shipped diagram with its shipped policy (one run shared by the tests)."""
    sim = blocksim.load(os.path.join(ROOT, "diagrams", f"{name}.yaml")).compile()
    return sim.run(stop_time=2.0, log=None)


@pytest.mark.parametrize("name", ["dual_rectifier_drl", "single_rectifier_drl"])
def test_shipped_policy_holds_the_link(name):
    r = shipped_run(name)
    t, udc, act = r.time, r["dc.udc"], r["agent.action"]
    after = (t >= 0.3) & (t <= 1.2)
    assert np.max(np.abs(udc[after] - 3600.0)) < 0.05 * 3600.0
    assert np.max(np.abs(act[after, 0])) > 1.0          # U_dRL in volts: the policy is acting
    held = t < 0.02                                     # pre-charge: pulses blocked, actions held at 0
    assert np.all(act[held] == 0.0)


@pytest.mark.parametrize("name", ["dual_rectifier_drl", "single_rectifier_drl"])
def test_integral_action_zeroes_the_true_mean_error(name):
    """A policy with an integral of e_udc among its inputs holds the time-mean of u_dc − U* at zero
    in steady state (the integral cannot rest otherwise). Measured over 1 s of flat running = 100
    whole periods of the 100 Hz ripple, from every base step. The agent samples at 1 kHz; without
    the 1 ms average in front of it (docs/training.md, "Anti-aliasing") the switching ripple's
    alias held the true mean 1.2 V off while the mean of the samples was zero."""
    r = shipped_run(name)
    t, udc = r.time, r["dc.udc"].ravel()
    window = (t >= 1.0 - 1e-9) & (t < 2.0 - 1e-9)
    assert abs(np.mean(udc[window]) - 3600.0) < 0.5


def check_notch(block: str, r_param: str, r_pole: float, f_notch_hz: float, f_pass_hz: float, pass_gain: float) -> None:
    """The dual diagram's notch ``block`` with its pole radius ``r_param`` = ``r_pole``, from the
    diagram's expressions at the 10 kHz rate: unit DC gain; r = 1 the identity (numerator =
    denominator); r < 1 a zero at ``f_notch_hz`` and |H| > ``pass_gain`` at ``f_pass_hz``."""
    path = os.path.join(ROOT, "diagrams", "dual_rectifier_drl.yaml")
    p = blocksim.load(path, {r_param: r_pole}).evaluate()[block]
    num, den = np.asarray(p["num"], float), np.asarray(p["den"], float)

    def h(f_hz: float) -> complex:
        z = np.exp(2j * np.pi * f_hz * 1e-4)
        return np.polyval(num, z) / np.polyval(den, z)
    assert abs(h(0.0) - 1.0) < 1e-12
    if r_pole == 1.0:
        np.testing.assert_allclose(num, den, rtol=0, atol=1e-15)
    else:
        assert abs(h(f_notch_hz)) < 1e-9 and abs(h(f_pass_hz)) > pass_gain


def test_iq_notch_takes_the_aliased_switching_ripple_out_of_the_agents_q_observations():
    """The dual diagram's ``iq_notch`` (docs/training.md, "The q-current notch"): its coefficients,
    from the diagram's expressions, have a zero at ``iq_notch_hz`` and unit DC gain, and
    ``iq_notch_r: 1`` makes it the identity. In the closed loop, the 1 kHz samples of the
    unfiltered q-current error e_iq = -(i_q + k (i_d - i_d1) averaged over 1 ms), computed here from
    the logged currents at the agent's instants, carry the carrier's sidebands (400 and 600 Hz in the
    dq frame) aliased onto 400 Hz; what the agent observes carries a tenth of that or less."""
    path = os.path.join(ROOT, "diagrams", "dual_rectifier_drl.yaml")
    with open(path, encoding="utf-8") as fh:
        params = yaml.safe_load(fh)["parameters"]
    f_notch_hz, k_balance = float(params["iq_notch_hz"]), float(params["iq_balance_a_a"])
    assert float(params["iq_notch_r"]) < 1.0
    for r_pole in (float(params["iq_notch_r"]), 1.0):
        check_notch("iq_notch", "iq_notch_r", r_pole, f_notch_hz, 5.0, 0.99)
    r = shipped_run("dual_rectifier_drl")
    per_ctrl = int(round(1e-4 / (r.time[1] - r.time[0])))
    t = r.time[::per_ctrl]                                          # the 10 kHz instants
    id_diff = (r["ca.id"] - r["cb.id"]).ravel()[::per_ctrl]
    e_iq = -(r["ca.iq"].ravel()[::per_ctrl] + k_balance * np.convolve(id_diff, np.ones(10) / 10)[:t.size])
    seen = r["agent.obs"][::per_ctrl, 1]
    at_agent = (np.arange(t.size) % 10 == 0) & (t >= 1.0 - 1e-9) & (t < 2.0 - 1e-9)   # every 1 ms, 1-2 s
    t1 = t[at_agent]

    def amplitude(x: np.ndarray, f_hz: float) -> float:
        return float(2 * abs(np.mean((x - x.mean()) * np.exp(-2j * np.pi * f_hz * t1))))
    unfiltered, observed = amplitude(e_iq[at_agent], 400.0), amplitude(seen[at_agent], 400.0)
    assert unfiltered > 5.0 and observed < 0.1 * unfiltered      # 15.5 and 1.0 A
    assert np.std(seen[at_agent]) < 0.5 * np.std(e_iq[at_agent])  # 3.4 and 12.2 A rms


def test_iq_balance_evens_out_the_two_converters_d_currents():
    """The shared d-axis action leaves the split of the power between the two converters to the
    switching model's asymmetries; ``iq_balance_a_a: k`` sets the q references to -/+k (i_d − i_d1),
    which move i_d through the wL coupling (docs/training.md, "The power split"). The steady
    state of L di_d/dt = e_d − u_d − R i_d + wL i_q with i_q = i_q* makes the difference
    (R + 2 k wL) / R = 3.3 times smaller at k = 0.1 for a fixed asymmetry; the test asks for 2.
    The q currents it adds are opposite, so that their sum, the line's reactive current, stays
    near zero."""
    path = os.path.join(ROOT, "diagrams", "dual_rectifier_drl.yaml")
    split = {}
    for k in (0.0, 0.1):
        r = blocksim.load(path, {"iq_balance_a_a": k}).compile().run(stop_time=2.0, log=None)
        window = (r.time >= 1.0) & (r.time < 2.0)
        id_a, id_b = (np.mean(r[s].ravel()[window]) for s in ("ca.id", "cb.id"))
        iq_a, iq_b = (np.mean(r[s].ravel()[window]) for s in ("ca.iq", "cb.iq"))
        split[k] = (id_a - id_b, iq_a, iq_b)
    assert abs(split[0.0][0]) > 20.0                     # the imbalance the option is for
    assert abs(split[0.1][0]) < abs(split[0.0][0]) / 2
    # what the balance adds to the q currents is opposite in the two converters
    dq_a, dq_b = split[0.1][1] - split[0.0][1], split[0.1][2] - split[0.0][2]
    assert dq_a * dq_b < 0 and abs(dq_a + dq_b) < 0.25 * (abs(dq_a) + abs(dq_b))
    assert np.sign(dq_a) == -np.sign(split[0.0][0])      # the converter that carried more gets -i_q


def test_notch_takes_the_100_hz_ripple_out_of_the_agents_voltage_observation():
    """The dual diagram's ``notch`` (docs/training.md, "The 100 Hz notch"): its coefficients, from
    the diagram's expressions, have a zero at 100 Hz and unit DC gain, and ``notch_r: 1`` makes it
    the identity; in the closed loop the 100 Hz component of the voltage error the agent observes
    is a fifth or less of that in the 1 ms average of U* − u_dc (computed here from the log), which
    the reward sees."""
    for r_pole in (0.9, 1.0):
        check_notch("notch", "notch_r", r_pole, 100.0, 20.0, 0.9)
    r = shipped_run("dual_rectifier_drl")
    window = (r.time >= 1.0 - 1e-9) & (r.time < 2.0 - 1e-9)
    t = r.time[window]

    def amplitude_100hz(x: np.ndarray) -> float:
        return float(2 * abs(np.mean((x - x.mean()) * np.exp(-2j * np.pi * 100.0 * t))))
    error = (r["seq.udc_ref_v"] - r["dc.udc"]).ravel()
    per_ms = int(round(1e-3 / (r.time[1] - r.time[0])))
    averaged = np.convolve(error, np.ones(per_ms) / per_ms)[:error.size]   # the 1 ms average, causal
    seen, unfiltered = amplitude_100hz(r["agent.obs"][window, 0]), amplitude_100hz(averaged[window])
    assert unfiltered > 1.0 and seen < 0.2 * unfiltered      # 0.08 (the rest: 0.9 and 1.1 kHz ripple aliased by the 1 kHz samples)
