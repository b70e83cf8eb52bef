"""The shaped reward's weights against the study's equations (4) and (5) at chosen points."""
from __future__ import annotations

import math

import pytest

from controllers.reward import X_MAX, quadratic_reward, shaped_reward, shaped_weights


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
