"""The shaped reward's weights against the study's equations (4) and (5) at chosen points."""
from __future__ import annotations

import math

import pytest

from controllers.runtime.reward import X_MAX, quadratic_reward, shaped_reward, shaped_weights


@pytest.mark.parametrize("x, q1", [(0.0, 8.0), (0.6229, 9.0), (1.6229 ** 2 - 1, 10.0), (1.6229 ** 3 - 1, 11.0),
                                   (1.6229 ** 4 - 1, 12.0)])
def test_weights_at_chosen_points(x, q1):
    # equation (4): Q1 = log_1.6229(x + 1) + 8; equation (5): Q2 = Q3 = (12 - Q1) / 2
    for scale in (1.0, 10.0):
        w = shaped_weights(x * scale, scale)
        assert w[0] == pytest.approx(q1, abs=1e-12)
        assert w[1] == pytest.approx((12.0 - q1) / 2.0, abs=1e-12) and w[2] == w[1]
        assert sum(w) == pytest.approx(12.0, abs=1e-12)


def test_x_is_clipped_so_the_current_weights_stay_non_negative():
    assert X_MAX == pytest.approx(1.6229 ** 4 - 1.0, rel=1e-15)
    for err in (60.0, 100.0, 1000.0, -5000.0):
        q1, q2, q3 = shaped_weights(err, 10.0)
        assert q1 == pytest.approx(12.0, abs=1e-12) and q2 == pytest.approx(0.0, abs=1e-12) and q3 == q2
    # the sign of the error does not matter
    assert shaped_weights(-25.0, 10.0) == shaped_weights(25.0, 10.0)
    assert shaped_weights(25.0, 10.0)[0] == pytest.approx(math.log(3.5, 1.6229) + 8.0, abs=1e-12)


def test_rewards():
    assert quadratic_reward(0.1, 0.2, -0.3, 1.0, 2.0, 3.0) == pytest.approx(-(0.01 + 2 * 0.04 + 3 * 0.09))
    q1, q2, q3 = shaped_weights(15.0, 10.0)
    assert shaped_reward(15.0, 0.1, 0.2, 0.3, 10.0) == pytest.approx(-(q1 * 0.01 + q2 * 0.04 + q3 * 0.09))


REWARD_DIAGRAM = """
blocksim: 1
name: reward_block
solver: {method: ode4, dt: 1.0e-3, stop_time: 0.2}
blocks:
  eu:  {type: sources.Sine, params: {amplitude: 400, frequency_hz: 7}}
  ei:  {type: sources.Sine, params: {amplitude: 250, frequency_hz: 11, phase_rad: 0.5}}
  ei1: {type: sources.Sine, params: {amplitude: 120, frequency_hz: 3}}
  mux: {type: routing.Mux, params: {n_inputs: 2}}
  r:   {type: controllers.Reward, params: {shaped: SHAPED, udc_scale_v: 100, i_scale_a: 50, error_clip: 3}}
connections:
  - ei.y -> mux.u1
  - ei1.y -> mux.u2
  - eu.y -> r.e_udc
  - mux.y -> r.e_i
log:
  signals: [eu.y, ei.y, ei1.y, r.r]
"""


@pytest.mark.parametrize("shaped", [True, False])
def test_reward_block_in_a_diagram(shaped):
    import math
    import blocksim
    res = blocksim.load_string(REWARD_DIAGRAM.replace("SHAPED", "true" if shaped else "false")).compile().run(log=None)
    eu, ei, ei1, r = res["eu.y"], res["ei.y"], res["ei1.y"], res["r.r"]
    for k in range(0, eu.size, 7):
        x = min(abs(eu[k]) / 10.0, 1.6229 ** 4 - 1)
        q1 = math.log(x + 1) / math.log(1.6229) + 8 if shaped else 8.0      # equation (4) / unified
        q2 = (12 - q1) / 2 if shaped else 2.0                                # equation (5) / unified
        c = lambda v: min(max(v, -3.0), 3.0)                                  # noqa: E731
        want = -(q1 * c(eu[k] / 100) ** 2 + q2 * c(ei[k] / 50) ** 2 + q2 * c(ei1[k] / 50) ** 2)
        assert r[k] == pytest.approx(want, rel=1e-12, abs=1e-12)
