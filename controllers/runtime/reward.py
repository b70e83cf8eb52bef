"""Rewards of the DRL controller: the unified quadratic reward and the study's shaped one.

The study's reward is r = −(Q1·e_udc² + Q2·e_iq² + Q3·e_iq1²) over the three controlled errors
(the DC-link voltage and the two converters' q-axis currents). *Unified*: fixed weights.
*Shaped* (the study's equations (4) and (5)):

    Q1 = log_1.6229(x + 1) + 8,        Q2 = Q3 = (12 − Q1) / 2,

with x the size of the DC-voltage error, so the voltage term's weight grows with the voltage
error and the current terms give way to it; Q1 + Q2 + Q3 = 12 always.

Scaling of x (the study does not say; chosen here): x = |U_dc* − u_dc| / ``x_scale_v`` with
``x_scale_v`` = 10 V by default, and clipped to [0, x_max] with x_max = 1.6229⁴ − 1 ≈ 5.937, where
Q1 reaches 12 and Q2 = Q3 = 0 (beyond it they would turn negative and reward current errors).
With 10 V the weights move over the range that matters for a 3600 V link: Q1 = 8 at zero error,
≈ 10.6 at the ±25 V of the 100 Hz ripple, 12 from ≈ 59 V (1.6 %) up. With x in volts
(``x_scale_v`` = 1) Q1 would sit at 12 whenever the ripple alone is present, and the current
terms would vanish.

All functions are numba-compiled scalar kernels, so the training hook can evaluate them inside
the compiled loop; they take the errors already normalised (see the agent block).
"""
from __future__ import annotations

import math

import numba

LOG_BASE = 1.6229                 #: the base of the logarithm in Q1
Q1_AT_ZERO = 8.0                  #: Q1 at zero voltage error
Q_TOTAL = 12.0                    #: Q1 + Q2 + Q3
X_MAX = LOG_BASE ** (Q_TOTAL - Q1_AT_ZERO) - 1.0   #: x at which Q1 = 12 and Q2 = Q3 = 0


@numba.njit(cache=True, nogil=True)
def shaped_weights(udc_error_v: float, x_scale_v: float = 10.0) -> tuple[float, float, float]:
    """(Q1, Q2, Q3) of the shaped reward for a DC-voltage error in volts."""
    x = abs(udc_error_v) / x_scale_v
    if x > X_MAX:
        x = X_MAX
    q1 = math.log(x + 1.0) / math.log(LOG_BASE) + Q1_AT_ZERO
    q2 = 0.5 * (Q_TOTAL - q1)
    return q1, q2, q2


def shaped_weight_sum(q1: float, n_currents: int) -> float:
    """Q1 + n·Q_i of the shaped reward at voltage weight ``q1`` (Q_i = (12 − Q1)/2): the factor of
    clip² in the bound of |r| when every normalised error sits at its clip."""
    return q1 + n_currents * 0.5 * (Q_TOTAL - q1)


@numba.njit(cache=True, nogil=True)
def quadratic_reward(e_udc: float, e_iq: float, e_iq1: float, q1: float, q2: float, q3: float) -> float:
    """r = −(Q1·e_udc² + Q2·e_iq² + Q3·e_iq1²) for normalised errors."""
    return -(q1 * e_udc * e_udc + q2 * e_iq * e_iq + q3 * e_iq1 * e_iq1)


@numba.njit(cache=True, nogil=True)
def shaped_reward(udc_error_v: float, e_udc: float, e_iq: float, e_iq1: float, x_scale_v: float = 10.0) -> float:
    """The shaped reward: weights from the DC-voltage error in volts, applied to the normalised errors."""
    q1, q2, q3 = shaped_weights(udc_error_v, x_scale_v)
    return quadratic_reward(e_udc, e_iq, e_iq1, q1, q2, q3)
