"""Dynamic blocks (discrete, continuous, lookup) checked kernel by kernel through BlockHarness
against independently computed numbers (scipy.signal, numpy, hand-worked sequences)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal
from scipy.interpolate import RegularGridInterpolator

from blocksim.block import ParamError, WidthError
from blocksim.testing import BlockHarness

TS = 0.1


def run(h: BlockHarness, useq, ts: float = TS) -> np.ndarray:
    """Drive a discrete block as the engine does at each hit: output, then update."""
    ys = []
    for k, u in enumerate(useq):
        t = k * ts
        ys.append(h.output(t, u))
        h.update(t, u)
    return np.array(ys)


def feedthrough(h: BlockHarness) -> dict[str, bool]:
    return {name: port.feedthrough for name, port in h.block.input_ports().items()}


# -- UnitDelay, ZeroOrderHold, RateTransition -----------------------------------------------

def test_unit_delay_scalar():
    h = BlockHarness("discrete.UnitDelay", {"x0": 2.5}, period_s=TS)
    u = np.array([1.0, -2.0, 3.0, 4.5])
    y = run(h, u[:, None])
    np.testing.assert_array_equal(y[:, 0], [2.5, 1.0, -2.0, 3.0])
    assert feedthrough(h) == {"u": False}
    assert h.block.discrete_states


def test_unit_delay_vector_and_x0():
    h = BlockHarness("discrete.UnitDelay", {"x0": [1.0, 2.0, 3.0]}, in_widths={"u": 3}, period_s=TS)
    assert h.block.n_z == 3
    useq = np.arange(12.0).reshape(4, 3)
    y = run(h, useq)
    np.testing.assert_array_equal(y[0], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(y[1:], useq[:-1])
    # a scalar x0 fills every element
    h = BlockHarness("discrete.UnitDelay", {"x0": 7.0}, in_widths={"u": 2}, period_s=TS)
    np.testing.assert_array_equal(h.output(0.0, [0, 0]), [7.0, 7.0])


def test_unit_delay_x0_width_mismatch():
    with pytest.raises(WidthError) as info:
        BlockHarness("discrete.UnitDelay", {"x0": [1.0, 2.0]}, in_widths={"u": 3})
    assert info.value.port == "u" and "x0" in str(info.value)
    # the width of a vector x0 decides the output when the input width is still unknown
    h = BlockHarness("discrete.UnitDelay", {"x0": [1.0, 2.0]}, in_widths={"u": 2})
    assert h.block.configure({"u": None}) == {"y": 2}


def test_zero_order_hold():
    h = BlockHarness("discrete.ZeroOrderHold", in_widths={"u": 2}, period_s=TS)
    assert h.block.n_z == 0 and feedthrough(h) == {"u": True}
    useq = np.array([[1.0, 2.0], [3.0, -4.0]])
    np.testing.assert_array_equal(run(h, useq), useq)


def test_rate_transition_modes():
    h = BlockHarness("discrete.RateTransition", {"mode": "zoh"}, period_s=TS)
    assert feedthrough(h) == {"u": True} and h.block.n_z == 0
    np.testing.assert_array_equal(run(h, [[1.0], [2.0], [5.0]])[:, 0], [1.0, 2.0, 5.0])

    h = BlockHarness("discrete.RateTransition", {"mode": "delay", "x0": -1.0}, in_widths={"u": 2}, period_s=TS)
    assert feedthrough(h) == {"u": False} and h.block.n_z == 2
    useq = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    y = run(h, useq)
    np.testing.assert_array_equal(y, [[-1.0, -1.0], [1.0, 2.0], [3.0, 4.0]])


# -- discrete Integrator ---------------------------------------------------------------------

@pytest.mark.parametrize("method", ["forward", "backward", "trapezoidal"])
def test_discrete_integrator_methods(method):
    rng = np.random.default_rng(1)
    u = rng.normal(size=40)
    K, x0 = 2.5, 0.7
    h = BlockHarness("discrete.Integrator", {"method": method, "K": K, "initial": x0}, period_s=TS)
    y = run(h, u[:, None])[:, 0]
    kt = K * TS
    if method == "forward":      # y_k = y_{k-1} + K*Ts*u_{k-1}, y_0 = x0
        ref = x0 + kt * np.concatenate([[0.0], np.cumsum(u)[:-1]])
    elif method == "backward":   # y_k = y_{k-1} + K*Ts*u_k, y_{-1} = x0
        ref = x0 + kt * np.cumsum(u)
    else:                        # y_k = y_{k-1} + K*Ts/2*(u_k + u_{k-1}), u_{-1} = 0
        ref = x0 + np.cumsum(0.5 * kt * (u + np.concatenate([[0.0], u[:-1]])))
    np.testing.assert_allclose(y, ref, rtol=1e-12, atol=1e-12)
    assert feedthrough(h) == {"u": method != "forward"}


def test_discrete_integrator_vector_initial():
    h = BlockHarness("discrete.Integrator", {"initial": [1.0, -1.0]}, in_widths={"u": 2}, period_s=0.5)
    y = run(h, [[1.0, 2.0], [1.0, 2.0], [0.0, 0.0]], ts=0.5)
    np.testing.assert_allclose(y, [[1.0, -1.0], [1.5, 0.0], [2.0, 1.0]])


@pytest.mark.parametrize("method, expected", [
    # K = 1, Ts = 0.5, upper = 1.2, u = [1, 1, 1, 1, -1, -1]; worked by hand. The state is
    # saturated too, so the output leaves the limit at once when u reverses (no windup).
    ("forward", [0.0, 0.5, 1.0, 1.2, 1.2, 0.7]),
    ("backward", [0.5, 1.0, 1.2, 1.2, 0.7, 0.2]),
    ("trapezoidal", [0.25, 0.75, 1.2, 1.2, 0.95, 0.45]),
])
def test_discrete_integrator_limits(method, expected):
    h = BlockHarness("discrete.Integrator", {"method": method, "upper": 1.2, "lower": -5.0}, period_s=0.5)
    y = run(h, [[1.0]] * 4 + [[-1.0]] * 2, ts=0.5)[:, 0]
    np.testing.assert_allclose(y, expected, atol=1e-12)


def test_discrete_integrator_lower_limit_and_bad_limits():
    h = BlockHarness("discrete.Integrator", {"lower": -0.3}, period_s=0.1)
    y = run(h, [[-1.0]] * 6)[:, 0]
    np.testing.assert_allclose(y, [0.0, -0.1, -0.2, -0.3, -0.3, -0.3], atol=1e-12)
    with pytest.raises(ParamError, match="lower"):
        BlockHarness("discrete.Integrator", {"lower": 1.0, "upper": 0.0}, period_s=0.1)


@pytest.mark.parametrize("method, mode, expected", [
    # K = 1, Ts = 1, u = 1, initial = 0, reset signal r = [0, 0, 0, 1, 1, 0, 1]
    ("forward", "rising", [0, 1, 2, 0, 1, 2, 0]),
    ("forward", "level", [0, 1, 2, 0, 0, 1, 0]),
    ("backward", "rising", [1, 2, 3, 0, 1, 2, 0]),
    ("backward", "level", [1, 2, 3, 0, 0, 1, 0]),
    ("trapezoidal", "rising", [0.5, 1.5, 2.5, 0, 1, 2, 0]),
])
def test_discrete_integrator_reset(method, mode, expected):
    h = BlockHarness("discrete.Integrator", {"method": method, "reset": mode}, period_s=1.0)
    assert list(h.block.input_ports()) == ["u", "reset"]
    assert feedthrough(h)["reset"] is True
    r = [0, 0, 0, 1, 1, 0, 1]
    y = run(h, [[1.0, ri] for ri in r], ts=1.0)[:, 0]
    np.testing.assert_allclose(y, expected, atol=1e-12)


def test_discrete_integrator_reset_to_initial_vector():
    h = BlockHarness("discrete.Integrator", {"reset": "rising", "initial": [5.0, -5.0]},
                     in_widths={"u": 2, "reset": 1}, period_s=1.0)
    y = run(h, [[1.0, 1.0, 0.0], [1.0, 1.0, 1.0], [1.0, 1.0, 0.0]], ts=1.0)
    np.testing.assert_allclose(y, [[5.0, -5.0], [5.0, -5.0], [6.0, -4.0]])
    with pytest.raises(WidthError) as info:
        BlockHarness("discrete.Integrator", {"reset": "level"}, in_widths={"u": 2, "reset": 3}, period_s=1.0)
    assert info.value.port == "reset"
    assert list(BlockHarness("discrete.Integrator", period_s=1.0).block.input_ports()) == ["u"]


def test_discrete_integrator_needs_period():
    with pytest.raises(ParamError, match="sample"):
        BlockHarness("discrete.Integrator", period_s=0.0)


def test_discrete_integrator_gain_is_runtime_param():
    h = BlockHarness("discrete.Integrator", {"K": 1.0}, period_s=0.1)
    p1 = h.p.copy()
    h.block.values["K"] = 3.0
    p2 = h.block.pack()
    assert p1.size == p2.size and not np.array_equal(p1, p2)


# -- discrete TransferFunction ----------------------------------------------------------------

@pytest.mark.parametrize("num, den", [
    ([1.0], [1.0, -0.5]),                       # strictly proper: 1/(z - 0.5)
    ([2.0, -1.0, 0.3], [1.0, -1.2, 0.5]),       # biproper
    ([0.5, 0.1], [2.0, -1.0, 0.4, 0.1]),        # not normalised, order 3
    ([3.0], [1.5]),                             # pure gain
])
def test_discrete_tf_against_scipy(num, den):
    rng = np.random.default_rng(2)
    u = rng.normal(size=60)
    h = BlockHarness("discrete.TransferFunction", {"num": num, "den": den}, period_s=TS)
    y = run(h, u[:, None])[:, 0]
    _, ref = signal.dlsim((num, den, TS), u)
    np.testing.assert_allclose(y, ref[:, 0], rtol=1e-10, atol=1e-12)
    b = np.concatenate([np.zeros(len(den) - len(num)), num])
    np.testing.assert_allclose(y, signal.lfilter(b, den, u), rtol=1e-10, atol=1e-12)
    assert h.block.n_z == len(den) - 1
    assert feedthrough(h) == {"u": len(num) == len(den)}


def test_discrete_tf_feedthrough_rule():
    def ft(num, den):
        return BlockHarness("discrete.TransferFunction", {"num": num, "den": den}, period_s=TS) \
            .block.input_ports()["u"].feedthrough
    assert ft([1.0, 0.0], [1.0, 0.5]) is True      # z/(z+0.5)
    assert ft([0.0, 1.0], [1.0, 0.5]) is False     # leading zero: 1/(z+0.5)
    assert ft([1.0], [1.0, 0.5]) is False


def test_discrete_tf_vector_channels():
    rng = np.random.default_rng(3)
    u = rng.normal(size=(30, 2))
    num, den = [1.0, 0.2], [1.0, -0.3, 0.1]
    h = BlockHarness("discrete.TransferFunction", {"num": num, "den": den}, in_widths={"u": 2}, period_s=TS)
    assert h.block.n_z == 4
    y = run(h, u)
    for c in range(2):
        np.testing.assert_allclose(y[:, c], signal.lfilter([0.0] + num, den, u[:, c]), rtol=1e-10, atol=1e-12)


def test_discrete_tf_errors():
    with pytest.raises(ParamError, match="proper"):
        BlockHarness("discrete.TransferFunction", {"num": [1.0, 2.0, 3.0], "den": [1.0, 1.0]})
    with pytest.raises(ParamError, match="leading"):
        BlockHarness("discrete.TransferFunction", {"num": [1.0], "den": [0.0, 1.0]})


# -- discrete StateSpace ----------------------------------------------------------------------

A2 = [[0.5, 0.1, 0.0], [-0.2, 0.7, 0.3], [0.0, 0.1, 0.9]]
B2 = [[1.0, 0.0], [0.0, 0.5], [0.3, -0.2]]
C2 = [[1.0, 0.0, 1.0], [0.0, 2.0, -1.0]]


@pytest.mark.parametrize("D", [[[0.0, 0.0], [0.0, 0.0]], [[0.1, 0.0], [0.0, -0.4]]])
def test_discrete_ss_against_dlsim(D):
    rng = np.random.default_rng(4)
    u = rng.normal(size=(50, 2))
    x0 = [0.5, -1.0, 2.0]
    h = BlockHarness("discrete.StateSpace", {"A": A2, "B": B2, "C": C2, "D": D, "x0": x0},
                     in_widths={"u": 2}, period_s=TS)
    assert h.block.out_widths == {"y": 2}
    y = run(h, u)
    _, ref, _ = signal.dlsim((np.array(A2), np.array(B2), np.array(C2), np.array(D), TS), u, x0=x0)
    np.testing.assert_allclose(y, ref, rtol=1e-10, atol=1e-12)
    assert feedthrough(h) == {"u": bool(np.any(np.array(D) != 0))}


def test_discrete_ss_scalar_zero_d_and_errors():
    h = BlockHarness("discrete.StateSpace", {"A": 0.5, "B": 1.0, "C": 2.0}, period_s=TS)
    y = run(h, [[1.0], [1.0], [1.0]])[:, 0]
    np.testing.assert_allclose(y, [0.0, 2.0, 3.0])       # x: 0, 1, 1.5
    assert feedthrough(h) == {"u": False}
    with pytest.raises(ParamError, match="'A'"):
        BlockHarness("discrete.StateSpace", {"A": [[1.0, 0.0]], "B": 1.0, "C": 1.0})
    with pytest.raises(ParamError, match="'B'"):
        BlockHarness("discrete.StateSpace", {"A": A2, "B": [[1.0], [2.0]], "C": C2})
    with pytest.raises(ParamError, match="'C'"):
        BlockHarness("discrete.StateSpace", {"A": A2, "B": B2, "C": [[1.0, 2.0]]})
    with pytest.raises(ParamError, match="'D'"):
        BlockHarness("discrete.StateSpace", {"A": A2, "B": B2, "C": C2, "D": [[1.0, 2.0, 3.0]]})
    with pytest.raises(WidthError) as info:
        BlockHarness("discrete.StateSpace", {"A": A2, "B": B2, "C": C2}, in_widths={"u": 3})
    assert info.value.port == "u"


# -- discrete PID ----------------------------------------------------------------------------

def pid_reference(e, kp, ki, kd, N, T, lo=-math.inf, hi=math.inf, aw="none", kb=1.0, i0=0.0):
    """Textbook parallel discrete PID, written independently of the block: forward-Euler
    integral I_k = I_{k-1} + T*g_{k-1}; filtered derivative kd*N*(z-1)/(z-1+N*T) as the
    recursion D_k = (1 - N*T)*D_{k-1} + kd*N*(e_k - e_{k-1}) with e_{-1} = D_{-1} = 0."""
    out = np.zeros(len(e))
    integ, d_prev, e_prev = i0, 0.0, 0.0
    for k, ek in enumerate(e):
        d = (1.0 - N * T) * d_prev + kd * N * (ek - e_prev)
        v = kp * ek + integ + d
        u = float(np.clip(v, lo, hi))
        out[k] = u
        g = ki * ek
        if aw == "clamping" and u != v and np.sign(v - u) == np.sign(g):
            g = 0.0
        elif aw == "back-calculation":
            g = ki * ek + kb * (u - v)
        integ += T * g
        d_prev, e_prev = d, ek
    return out


def test_pid_linear_against_lfilter():
    kp, ki, kd, N, T = 1.5, 4.0, 0.2, 30.0, 0.01
    rng = np.random.default_rng(5)
    e = rng.normal(size=200)
    h = BlockHarness("discrete.PID", {"kp": kp, "ki": ki, "kd": kd, "N": N}, in_widths={"e": 1}, period_s=T)
    y = run(h, e[:, None], ts=T)[:, 0]
    # C(z) = kp + ki*T/(z-1) + kd*N*(z-1)/(z-1+N*T) over the common denominator (z-1)(z-1+N*T)
    zm1 = np.array([1.0, -1.0])
    zf = np.array([1.0, -1.0 + N * T])
    num = np.polyadd(np.polyadd(kp * np.polymul(zm1, zf), ki * T * zf), kd * N * np.polymul(zm1, zm1))
    den = np.polymul(zm1, zf)
    np.testing.assert_allclose(y, signal.lfilter(num, den, e), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(y, pid_reference(e, kp, ki, kd, N, T), rtol=1e-9, atol=1e-9)
    assert feedthrough(h) == {"e": True}


@pytest.mark.parametrize("aw", ["none", "clamping", "back-calculation"])
def test_pid_saturation_and_anti_windup(aw):
    kp, ki, kd, N, T, kb, i0 = 0.5, 8.0, 0.05, 20.0, 0.01, 3.0, 0.1
    e = np.concatenate([np.full(150, 1.0), np.full(150, -0.4), np.linspace(-1, 1, 100)])
    params = {"kp": kp, "ki": ki, "kd": kd, "N": N, "upper": 1.0, "lower": -0.8,
              "anti_windup": aw, "kb": kb, "initial": i0}
    h = BlockHarness("discrete.PID", params, period_s=T)
    y = run(h, e[:, None], ts=T)[:, 0]
    ref = pid_reference(e, kp, ki, kd, N, T, lo=-0.8, hi=1.0, aw=aw, kb=kb, i0=i0)
    np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-9)
    assert y.max() <= 1.0 and y.min() >= -0.8
    assert np.any(y == 1.0)


def test_pid_anti_windup_recovers_sooner():
    e = np.concatenate([np.full(200, 1.0), np.full(200, -0.2)])
    held = {}   # steps the output stays saturated after the error reverses
    for aw in ("none", "clamping", "back-calculation"):
        h = BlockHarness("discrete.PID", {"kp": 0.5, "ki": 5.0, "upper": 1.0, "lower": -1.0,
                                          "anti_windup": aw}, period_s=0.01)
        y = run(h, e[:, None], ts=0.01)[:, 0]
        held[aw] = int(np.sum(y[200:] == 1.0))
    assert held["none"] == 200                   # wound up: still saturated at the end
    assert held["clamping"] == 0                 # integrator froze at 0.5 + ε, leaves at once
    assert 0 < held["back-calculation"] < 200


def test_pid_vector_and_errors():
    h = BlockHarness("discrete.PID", {"kp": 2.0, "ki": 1.0, "initial": [0.0, 1.0]}, in_widths={"e": 2},
                     period_s=0.1)
    assert h.block.n_z == 4
    y = run(h, [[1.0, 1.0], [1.0, 1.0]], ts=0.1)
    np.testing.assert_allclose(y, [[2.0, 3.0], [2.1, 3.1]])
    with pytest.raises(ParamError):
        BlockHarness("discrete.PID", {"upper": -1.0, "lower": 1.0}, period_s=0.1)
    with pytest.raises(ParamError, match="sample"):
        BlockHarness("discrete.PID")


# -- lookup tables ---------------------------------------------------------------------------

BP = [-1.0, 0.0, 0.5, 2.0, 3.0]
TAB = [2.0, 0.0, 1.0, -1.0, 4.0]
QUERY = np.array([-3.0, -1.0, -0.5, 0.0, 0.2, 0.25, 0.5, 1.0, 1.25, 1.9, 2.0, 2.5, 3.0, 7.0])


def test_lookup1d_linear_clip_matches_interp():
    h = BlockHarness("lookup.Lookup1D", {"breakpoints": BP, "table": TAB}, in_widths={"u": QUERY.size})
    np.testing.assert_allclose(h.output(0.0, QUERY), np.interp(QUERY, BP, TAB), rtol=1e-12, atol=1e-12)
    assert feedthrough(h) == {"u": True} and h.block.n_x == h.block.n_z == 0


def test_lookup1d_linear_extrapolation():
    h = BlockHarness("lookup.Lookup1D", {"breakpoints": BP, "table": TAB, "extrapolation": "linear"},
                     in_widths={"u": QUERY.size})
    bp, tab = np.array(BP), np.array(TAB)
    ref = np.interp(QUERY, bp, tab)
    lo, hi = QUERY < bp[0], QUERY > bp[-1]
    ref[lo] = tab[0] + (QUERY[lo] - bp[0]) * (tab[1] - tab[0]) / (bp[1] - bp[0])
    ref[hi] = tab[-1] + (QUERY[hi] - bp[-1]) * (tab[-1] - tab[-2]) / (bp[-1] - bp[-2])
    np.testing.assert_allclose(h.output(0.0, QUERY), ref, rtol=1e-12, atol=1e-12)


def test_lookup1d_nearest_and_previous():
    bp, tab = np.array(BP), np.array(TAB)
    q = np.clip(QUERY, bp[0], bp[-1])
    prev_idx = np.clip(np.searchsorted(bp, q, side="right") - 1, 0, bp.size - 1)
    h = BlockHarness("lookup.Lookup1D", {"breakpoints": BP, "table": TAB, "method": "previous"},
                     in_widths={"u": QUERY.size})
    np.testing.assert_array_equal(h.output(0.0, QUERY), tab[prev_idx])
    # nearest: the closest breakpoint, ties (0.25 between 0 and 0.5, 1.25 between 0.5 and 2) to the upper
    dist = np.abs(q[:, None] - bp[None, :])
    near_idx = np.array([np.flatnonzero(row == row.min())[-1] for row in dist])
    h = BlockHarness("lookup.Lookup1D", {"breakpoints": BP, "table": TAB, "method": "nearest"},
                     in_widths={"u": QUERY.size})
    np.testing.assert_array_equal(h.output(0.0, QUERY), tab[near_idx])


def test_lookup1d_errors_and_single_point():
    with pytest.raises(ParamError, match="strictly increasing"):
        BlockHarness("lookup.Lookup1D", {"breakpoints": [0.0, 1.0, 1.0], "table": [1.0, 2.0, 3.0]})
    with pytest.raises(ParamError, match="strictly increasing"):
        BlockHarness("lookup.Lookup1D", {"breakpoints": [0.0, 2.0, 1.0], "table": [1.0, 2.0, 3.0]})
    with pytest.raises(ParamError, match="same length"):
        BlockHarness("lookup.Lookup1D", {"breakpoints": [0.0, 1.0], "table": [1.0, 2.0, 3.0]})
    with pytest.raises(ParamError, match="extrapolation"):
        BlockHarness("lookup.Lookup1D", {"breakpoints": [0.0, 1.0], "table": [1.0, 2.0],
                                         "method": "nearest", "extrapolation": "linear"})
    h = BlockHarness("lookup.Lookup1D", {"breakpoints": 1.0, "table": 5.0}, in_widths={"u": 3})
    np.testing.assert_array_equal(h.output(0.0, [-9.0, 1.0, 9.0]), [5.0, 5.0, 5.0])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=12, unique=True),
       st.lists(st.floats(-1e3, 1e3), min_size=12, max_size=12),
       st.lists(st.floats(-2e3, 2e3), min_size=1, max_size=8))
def test_lookup1d_property_matches_interp(bps, vals, qs):
    bp = np.sort(np.array(bps))
    if np.any(np.diff(bp) < 1e-6):
        return
    tab = np.array(vals[:bp.size])
    q = np.array(qs)
    h = _lookup1d_cached(bp.size, q.size)
    # a run-time change of breakpoint/table values: same sizes, new numbers, no recompilation
    h.block.values["breakpoints"], h.block.values["table"] = bp, tab
    h.p = h.block.pack()
    np.testing.assert_allclose(h.output(0.0, q), np.interp(q, bp, tab), rtol=1e-9, atol=1e-6)


_H_CACHE: dict = {}


def _lookup1d_cached(n, w):
    key = (n, w)
    if key not in _H_CACHE:
        _H_CACHE[key] = BlockHarness("lookup.Lookup1D", {"breakpoints": np.arange(float(n)),
                                                         "table": np.zeros(n)}, in_widths={"u": w})
    return _H_CACHE[key]


def test_lookup2d_against_regular_grid_interpolator():
    rb = np.array([0.0, 1.0, 2.5, 4.0])
    cb = np.array([-2.0, 0.0, 3.0])
    table = np.array([[1.0, 2.0, 0.5], [0.0, -1.0, 3.0], [2.0, 2.0, 2.0], [5.0, -4.0, 1.0]])
    rng = np.random.default_rng(6)
    ur = rng.uniform(-1.0, 5.0, size=25)
    uc = rng.uniform(-3.0, 4.0, size=25)
    ur[:4] = [0.0, 4.0, 1.0, -1.0]          # on breakpoints and outside
    uc[:4] = [-2.0, 3.0, 0.0, 9.0]
    h = BlockHarness("lookup.Lookup2D", {"row_breakpoints": rb, "col_breakpoints": cb, "table": table.tolist()},
                     in_widths={"u_row": 25, "u_col": 25})
    y = h.output(0.0, np.concatenate([ur, uc]))
    interp = RegularGridInterpolator((rb, cb), table, method="linear")
    pts = np.column_stack([np.clip(ur, rb[0], rb[-1]), np.clip(uc, cb[0], cb[-1])])
    np.testing.assert_allclose(y, interp(pts), rtol=1e-12, atol=1e-12)
    assert feedthrough(h) == {"u_row": True, "u_col": True}


def test_lookup2d_errors():
    with pytest.raises(ParamError, match="shape"):
        BlockHarness("lookup.Lookup2D", {"row_breakpoints": [0.0, 1.0], "col_breakpoints": [0.0, 1.0, 2.0],
                                         "table": [[1.0, 2.0], [3.0, 4.0]]})
    with pytest.raises(ParamError, match="col_breakpoints"):
        BlockHarness("lookup.Lookup2D", {"row_breakpoints": [0.0, 1.0], "col_breakpoints": [1.0, 0.0],
                                         "table": [[1.0, 2.0], [3.0, 4.0]]})
    with pytest.raises(WidthError):
        BlockHarness("lookup.Lookup2D", {"row_breakpoints": [0.0, 1.0], "col_breakpoints": [0.0, 1.0],
                                         "table": [[1.0, 2.0], [3.0, 4.0]]}, in_widths={"u_row": 2, "u_col": 3})


# -- continuous blocks -----------------------------------------------------------------------

def test_continuous_integrator():
    h = BlockHarness("continuous.Integrator", {"initial": [1.0, -2.0]}, in_widths={"u": 2})
    assert h.block.n_x == 2 and h.block.n_z == 0 and feedthrough(h) == {"u": False}
    np.testing.assert_array_equal(h.x, [1.0, -2.0])
    np.testing.assert_array_equal(h.output(0.0, [5.0, 6.0]), [1.0, -2.0])
    np.testing.assert_array_equal(h.derivative(0.0, [5.0, -6.0]), [5.0, -6.0])


def test_continuous_integrator_limits():
    h = BlockHarness("continuous.Integrator", {"initial": 3.0, "upper": 1.0, "lower": -1.0}, in_widths={"u": 1})
    np.testing.assert_array_equal(h.x, [1.0])                 # initial clipped
    assert h.derivative(0.0, [2.0])[0] == 0.0                 # at the limit, pushing outward
    assert h.derivative(0.0, [-2.0])[0] == -2.0               # leaving the limit
    h.x[:] = 1.05                                             # a fixed step overshot the limit
    assert h.output(0.0, [0.0])[0] == 1.0
    assert h.derivative(0.0, [0.5])[0] == 0.0
    h.x[:] = -1.0
    assert h.derivative(0.0, [-0.1])[0] == 0.0 and h.derivative(0.0, [0.1])[0] == 0.1
    h.x[:] = 0.3
    assert h.derivative(0.0, [4.0])[0] == 4.0 and h.output(0.0, [0.0])[0] == 0.3


def _probe_realisation(h: BlockHarness, m: int):
    """Read A, B, C, D off the kernels with unit states and inputs."""
    n = h.x.size
    A, B = np.zeros((n, n)), np.zeros((n, m))
    C, D = np.zeros((h.n_y, n)), np.zeros((h.n_y, m))
    for j in range(n):
        h.x[:] = 0.0
        h.x[j] = 1.0
        A[:, j] = h.derivative(0.0, np.zeros(m))
        C[:, j] = h.output(0.0, np.zeros(m))
    h.x[:] = 0.0
    for j in range(m):
        uj = np.zeros(m)
        uj[j] = 1.0
        B[:, j] = h.derivative(0.0, uj)
        D[:, j] = h.output(0.0, uj)
    return A, B, C, D


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")   # leading zeros of num, on purpose
@pytest.mark.parametrize("num, den", [
    ([1.0], [1.0, 2.0, 5.0]),
    ([2.0, 3.0, 1.0], [1.0, 0.5, 4.0]),
    ([1.0, 0.1], [3.0, 2.0, 1.0, 0.25]),
    ([0.0, 1.0, 0.0], [1.0, 1.0, 1.0]),
])
def test_continuous_tf_realisation(num, den):
    h = BlockHarness("continuous.TransferFunction", {"num": num, "den": den})
    n = len(den) - 1
    assert h.block.n_x == n
    A, B, C, D = _probe_realisation(h, 1)
    # frequency response of the realisation against scipy.signal.freqs(num, den)
    w = np.logspace(-2, 2, 40)
    H = np.array([(C @ np.linalg.solve(1j * wk * np.eye(n) - A, B) + D)[0, 0] for wk in w])
    _, ref = signal.freqs(num, den, worN=w)
    np.testing.assert_allclose(H, ref, rtol=1e-9, atol=1e-12)
    # derivative against A x + B u of scipy's controllable canonical form
    As, Bs, Cs, Ds = signal.tf2ss(num, den)
    rng = np.random.default_rng(7)
    x, u = rng.normal(size=n), rng.normal(size=1)
    h.x[:] = x
    np.testing.assert_allclose(h.derivative(0.0, u), As @ x + Bs @ u, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(h.output(0.0, u), Cs @ x + Ds @ u, rtol=1e-12, atol=1e-12)
    strictly_proper = len(num) < len(den) or num[0] == 0.0
    assert feedthrough(h) == {"u": not strictly_proper}


def test_continuous_tf_vector_and_errors():
    h = BlockHarness("continuous.TransferFunction", {"num": [1.0], "den": [1.0, 2.0]}, in_widths={"u": 2})
    assert h.block.n_x == 2
    h.x[:] = [1.0, 3.0]
    np.testing.assert_allclose(h.derivative(0.0, [1.0, 0.0]), [-1.0, -6.0])
    np.testing.assert_allclose(h.output(0.0, [1.0, 0.0]), [1.0, 3.0])
    with pytest.raises(ParamError, match="proper"):
        BlockHarness("continuous.TransferFunction", {"num": [1.0, 0.0, 0.0], "den": [1.0, 1.0]})
    with pytest.raises(ParamError, match="leading"):
        BlockHarness("continuous.TransferFunction", {"num": [1.0], "den": [0.0, 1.0]})


def test_continuous_ss_kernels_against_numpy():
    A = np.array([[-1.0, 2.0, 0.0], [0.0, -3.0, 1.0], [0.5, 0.0, -0.2]])
    B = np.array([[1.0, 0.0], [0.0, 1.0], [2.0, -1.0]])
    C = np.array([[1.0, 1.0, 0.0]])
    D = np.array([[0.0, 0.3]])
    # matrices as YAML gives them: lists of rows
    h = BlockHarness("continuous.StateSpace", {"A": A.tolist(), "B": B.tolist(), "C": C.tolist(),
                                               "D": D.tolist(), "x0": [1.0, 2.0, 3.0]},
                     in_widths={"u": 2})
    assert h.block.n_x == 3 and h.block.out_widths == {"y": 1} and feedthrough(h) == {"u": True}
    np.testing.assert_array_equal(h.x, [1.0, 2.0, 3.0])
    rng = np.random.default_rng(8)
    for _ in range(5):
        x, u = rng.normal(size=3), rng.normal(size=2)
        h.x[:] = x
        np.testing.assert_allclose(h.derivative(0.0, u), A @ x + B @ u, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(h.output(0.0, u), C @ x + D @ u, rtol=1e-12, atol=1e-12)
    A, B, C = A.tolist(), B.tolist(), C.tolist()
    h2 = BlockHarness("continuous.StateSpace", {"A": A, "B": B, "C": C}, in_widths={"u": 2})
    assert feedthrough(h2) == {"u": False}
    with pytest.raises(ParamError, match="x0"):
        BlockHarness("continuous.StateSpace", {"A": A, "B": B, "C": C, "x0": [1.0, 2.0]}, in_widths={"u": 2})
    with pytest.raises(WidthError):
        BlockHarness("continuous.StateSpace", {"A": A, "B": B, "C": C}, in_widths={"u": 1})
