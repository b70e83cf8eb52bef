"""The shipped DRL diagrams run their shipped policies inside the compiled schedule and hold the
DC link: after the start-up (pulses released at ~0.05 s, the load ramping in) u_dc stays within
the ±5 % band of 3600 V, and the agent acts (its actions are not the held zeros)."""
from __future__ import annotations

import functools
import os

import numpy as np
import pytest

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
