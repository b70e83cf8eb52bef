"""Unit tests of the basic block library (sources, math, logic, routing, sinks) through BlockHarness.

Every expectation is computed independently of the kernels: numpy / math on the same inputs,
hand-derived values, or a pure-Python reference (splitmix64 on Python ints).
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from blocksim.block import CONSTANT, CONTINUOUS, INHERITED, ParamError, WidthError
from blocksim.docs import port_rows
from blocksim.registry import lookup
from blocksim.testing import BlockHarness

import blocks  # noqa: F401  (registers the library)


def H(type_name, params=None, in_widths=None, **kw):
    return BlockHarness(type_name, params, in_widths, jit=True, **kw)


# ----------------------------------------------------------------------------------------------
# sources
# ----------------------------------------------------------------------------------------------

def test_constant_vector_and_scalar():
    h = H("sources.Constant", {"value": [1.5, -2.0, 3.25]})
    assert h.block.out_widths == {"y": 3}
    np.testing.assert_array_equal(h.output(0.0), [1.5, -2.0, 3.25])
    np.testing.assert_array_equal(h.output(17.3), [1.5, -2.0, 3.25])
    h = H("sources.Constant", {"value": 4})
    np.testing.assert_array_equal(h.output(0.0), [4.0])
    assert lookup("sources.Constant").sample_time == CONSTANT


def test_constant_value_is_runtime_parameter():
    h = H("sources.Constant", {"value": [1.0, 2.0]})
    h.p[:] = [7.0, 8.0]
    np.testing.assert_array_equal(h.output(0.0), [7.0, 8.0])


def test_constant_empty_value_rejected():
    with pytest.raises(ParamError):
        H("sources.Constant", {"value": []})


def test_step():
    h = H("sources.Step", {"step_time": 0.5, "initial": -1.0, "final": 3.0})
    assert h.output(0.0)[0] == -1.0
    assert h.output(0.4999999)[0] == -1.0
    assert h.output(0.5)[0] == 3.0      # the step is at t = step_time (Simulink)
    assert h.output(10.0)[0] == 3.0
    assert lookup("sources.Step").sample_time == CONTINUOUS
    h.p[:] = [2.0, 5.0, 6.0]            # step_time, initial, final live in p
    assert h.output(1.0)[0] == 5.0
    assert h.output(2.0)[0] == 6.0


def test_ramp():
    h = H("sources.Ramp", {"slope": 2.5, "start_time": 1.0, "initial_output": -1.0})
    for t in (0.0, 0.5, 0.999):
        assert h.output(t)[0] == -1.0
    for t in (1.0, 1.2, 4.0):
        assert h.output(t)[0] == pytest.approx(-1.0 + 2.5 * (t - 1.0), abs=1e-15)
    assert h.output(3.0)[0] == pytest.approx(4.0)


def test_sine_against_formula():
    A, f, phi, b = 2.0, 3.0, 0.4, -0.5
    h = H("sources.Sine", {"amplitude": A, "frequency_hz": f, "phase_rad": phi, "bias": b})
    for t in np.linspace(0.0, 2.0, 41):
        assert h.output(t)[0] == pytest.approx(A * np.sin(2 * np.pi * f * t + phi) + b, abs=1e-12)
    # hand values: quarter period of a 1 Hz unit sine is its peak, half period a zero
    h = H("sources.Sine", {})
    assert h.output(0.25)[0] == pytest.approx(1.0, abs=1e-15)
    assert h.output(0.5)[0] == pytest.approx(0.0, abs=1e-15)
    assert h.output(0.75)[0] == pytest.approx(-1.0, abs=1e-15)
    assert lookup("sources.Sine").params["frequency_hz"].unit == "Hz"
    assert lookup("sources.Sine").params["phase_rad"].unit == "rad"


def test_clock():
    h = H("sources.Clock")
    for t in (0.0, 0.125, 3.5, 1e6):
        assert h.output(t)[0] == t


def test_piecewise_linear_matches_numpy_interp():
    times = [0.0, 0.5, 1.5, 2.0, 4.0]
    values = [1.0, 3.0, -2.0, -2.0, 5.0]
    h = H("sources.PiecewiseLinear", {"times": times, "values": values})
    ts = np.concatenate([np.linspace(-1.0, 5.0, 241), times])
    got = np.array([h.output(t)[0] for t in ts])
    np.testing.assert_allclose(got, np.interp(ts, times, values), rtol=0, atol=1e-12)
    assert h.output(-100.0)[0] == 1.0   # hold first
    assert h.output(100.0)[0] == 5.0    # hold last


def test_piecewise_linear_random_profiles():
    rng = np.random.default_rng(7)
    for n in (1, 2, 3, 8, 33):
        times = np.cumsum(rng.uniform(0.01, 1.0, n)) - 0.5
        values = rng.normal(size=n)
        h = H("sources.PiecewiseLinear", {"times": times.tolist(), "values": values.tolist()})
        ts = rng.uniform(times[0] - 1.0, times[-1] + 1.0, 200)
        got = np.array([h.output(t)[0] for t in ts])
        np.testing.assert_allclose(got, np.interp(ts, times, values), rtol=0, atol=1e-12)


def test_piecewise_linear_repeated_time_is_a_jump():
    h = H("sources.PiecewiseLinear", {"times": [0.0, 1.0, 1.0, 2.0], "values": [0.0, 1.0, 5.0, 5.0]})
    assert h.output(0.5)[0] == pytest.approx(0.5)
    assert h.output(0.999)[0] == pytest.approx(0.999)
    assert h.output(1.0)[0] == 5.0      # right-continuous at the jump
    assert h.output(1.5)[0] == 5.0


@pytest.mark.parametrize("params", [
    {"times": [0.0, 2.0, 1.0], "values": [0.0, 1.0, 2.0]},
    {"times": [0.0, 1.0], "values": [0.0, 1.0, 2.0]},
    {"times": [], "values": []},
])
def test_piecewise_linear_bad_params(params):
    with pytest.raises(ParamError):
        H("sources.PiecewiseLinear", params)


# -- Random -----------------------------------------------------------------------------------

_M64 = (1 << 64) - 1


def _ref_stream(s, count):
    """First ``count`` uniforms in [0, 1) of a splitmix64 generator seeded with s (pure Python)."""
    out = []
    state = s
    for _ in range(count):
        state = (state + 0x9E3779B97F4A7C15) & _M64
        x = state
        x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _M64
        x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _M64
        x ^= x >> 31
        out.append((x >> 11) / 2.0 ** 53)
    return out


def _run(h, n):
    ys = []
    for k in range(n):
        ys.append(h.output(0.01 * k).copy())
        h.update(0.01 * k)
    return np.array(ys)


def test_random_block_declarations():
    cls = lookup("sources.Random")
    assert cls.sample_time == INHERITED
    assert cls.discrete_states
    h = H("sources.Random", {"width": 3})
    assert h.block.out_widths == {"y": 3}
    assert h.z.size == 2
    s = h.z[0]
    assert s == int(s) and 0 <= s < 2 ** 52 and h.z[1] == 0.0


def test_random_uniform_matches_reference_splitmix64():
    h = H("sources.Random", {"distribution": "uniform", "min": -2.0, "max": 3.0, "width": 2}, seed=99)
    s = int(h.z[0])
    ys = _run(h, 50)
    ref = np.array(_ref_stream(s, 100)).reshape(50, 2)
    np.testing.assert_array_equal(ys, -2.0 + 5.0 * ref)
    assert h.z[1] == 50.0


def test_random_gaussian_matches_reference_box_muller():
    h = H("sources.Random", {"distribution": "gaussian", "mean": 1.0, "std": 0.5}, seed=5)
    s = int(h.z[0])
    ys = _run(h, 40)[:, 0]
    u = _ref_stream(s, 80)
    ref = [1.0 + 0.5 * math.sqrt(-2.0 * math.log(1.0 - u[2 * k])) * math.cos(2.0 * math.pi * u[2 * k + 1])
           for k in range(40)]
    np.testing.assert_allclose(ys, ref, rtol=1e-14, atol=1e-14)


def test_random_uniform_statistics_and_bounds():
    lo, hi, n = 2.0, 5.0, 20000
    h = H("sources.Random", {"distribution": "uniform", "min": lo, "max": hi}, seed=1234)
    ys = _run(h, n)[:, 0]
    assert ys.min() >= lo and ys.max() < hi
    mean_se = (hi - lo) / math.sqrt(12.0 * n)
    assert abs(ys.mean() - 3.5) < 5 * mean_se
    assert abs(ys.std() - (hi - lo) / math.sqrt(12.0)) < 0.02
    # each tenth of the interval gets about a tenth of the samples
    counts = np.histogram(ys, bins=10, range=(lo, hi))[0]
    assert np.all(np.abs(counts - n / 10) < 5 * math.sqrt(n * 0.1 * 0.9))


def test_random_gaussian_statistics():
    mu, sigma, n = -3.0, 2.0, 20000
    h = H("sources.Random", {"distribution": "gaussian", "mean": mu, "std": sigma}, seed=42)
    ys = _run(h, n)[:, 0]
    assert abs(ys.mean() - mu) < 5 * sigma / math.sqrt(n)
    assert abs(ys.std() - sigma) < 5 * sigma / math.sqrt(2 * n)
    # fraction within one sigma ~ 0.6827
    frac = np.mean(np.abs(ys - mu) < sigma)
    assert abs(frac - 0.682689) < 5 * math.sqrt(0.68 * 0.32 / n)
    from scipy import stats
    assert stats.kstest((ys - mu) / sigma, "norm").pvalue > 1e-3


def test_random_vector_elements_are_independent_streams():
    h = H("sources.Random", {"width": 4}, seed=3)
    ys = _run(h, 5000)
    assert len({tuple(r) for r in ys[:3]}) == 3
    c = np.corrcoef(ys.T)
    assert np.all(np.abs(c[np.triu_indices(4, 1)]) < 5 / math.sqrt(5000))


def test_random_reproducible_and_seed_dependent():
    a = _run(H("sources.Random", {"seed": 7}, seed=100), 200)
    b = _run(H("sources.Random", {"seed": 7}, seed=100), 200)
    np.testing.assert_array_equal(a, b)
    c = _run(H("sources.Random", {"seed": 8}, seed=100), 200)   # other block seed
    d = _run(H("sources.Random", {"seed": 7}, seed=101), 200)   # other run seed
    assert not np.any(a == c) and not np.any(a == d)
    # huge and negative run seeds are accepted and still exact in float64
    z = H("sources.Random", {}, seed=-(2 ** 70) + 3).z
    assert 0 <= z[0] < 2 ** 52 and z[0] == int(z[0])


def test_random_snapshot_restore_reproduces():
    h = H("sources.Random", {"distribution": "gaussian", "width": 2}, seed=11)
    _run(h, 30)
    snap = h.z.copy()
    after = _run(h, 20)
    h.z[:] = snap
    np.testing.assert_array_equal(_run(h, 20), after)
    # output between updates is held (a pure function of z, not of t)
    np.testing.assert_array_equal(h.output(0.0), h.output(123.0))


def test_random_min_above_max_rejected():
    with pytest.raises(ParamError):
        H("sources.Random", {"min": 2.0, "max": 1.0})


# ----------------------------------------------------------------------------------------------
# math
# ----------------------------------------------------------------------------------------------

def test_product_multiply_divide():
    rng = np.random.default_rng(0)
    a, b, c = rng.normal(size=(3, 4))
    h = H("math.Product", {"ops": "*/*"}, {"u1": 4, "u2": 4, "u3": 4})
    assert h.block.out_widths == {"y": 4}
    np.testing.assert_allclose(h.output(0.0, np.concatenate([a, b, c])), a / b * c, rtol=1e-15)
    h = H("math.Product", {"ops": "/"}, {"u1": 3})
    np.testing.assert_allclose(h.output(0.0, [2.0, -4.0, 0.5]), [0.5, -0.25, 2.0])
    h = H("math.Product", {})
    assert h.output(0.0, [3.0, -7.0])[0] == -21.0


def test_product_division_by_zero_is_ieee():
    h = H("math.Product", {"ops": "*/"}, {"u1": 4, "u2": 4})
    y = h.output(0.0, [1.0, -1.0, 0.0, 2.0, 0.0, 0.0, 0.0, -0.0])
    assert y[0] == math.inf and y[1] == -math.inf and math.isnan(y[2]) and y[3] == -math.inf


def test_product_width_and_ops_errors():
    with pytest.raises(WidthError):
        H("math.Product", {"ops": "**"}, {"u1": 2, "u2": 3})
    with pytest.raises(ParamError):
        H("math.Product", {"ops": "*+"})


_NP_FUNCS = {
    "sin": np.sin, "cos": np.cos, "tan": np.tan, "exp": np.exp, "log": np.log, "log10": np.log10,
    "sqrt": np.sqrt, "abs": np.abs, "square": np.square, "reciprocal": lambda v: 1.0 / v,
    "tanh": np.tanh, "sign": np.sign, "floor": np.floor, "ceil": np.ceil, "atan": np.arctan,
}


@pytest.mark.parametrize("fname", sorted(_NP_FUNCS))
def test_math_function_against_numpy(fname):
    u = np.array([-3.7, -1.0, -0.25, 0.0, 0.3, 1.0, 2.5, 10.0, np.inf, -np.inf, np.nan])
    h = H("math.MathFunction", {"function": fname}, {"u": u.size})
    with np.errstate(all="ignore"):
        want = _NP_FUNCS[fname](u)
    np.testing.assert_allclose(h.output(0.0, u), want, rtol=1e-14, atol=0, equal_nan=True)


def test_math_function_choices_cover_the_brief():
    assert set(lookup("math.MathFunction").params["function"].choices) == set(_NP_FUNCS)
    with pytest.raises(ParamError):
        H("math.MathFunction", {"function": "cosh"})


def test_saturation():
    h = H("math.Saturation", {"lower": -1.0, "upper": 2.0}, {"u": 5})
    np.testing.assert_array_equal(h.output(0.0, [-5.0, -1.0, 0.5, 2.0, 9.0]), [-1.0, -1.0, 0.5, 2.0, 2.0])
    assert math.isnan(h.output(0.0, [np.nan, 0, 0, 0, 0])[0])
    u = np.linspace(-3, 3, 5)
    h.p[:] = [0.0, 1.0]
    np.testing.assert_array_equal(h.output(0.0, u), np.clip(u, 0.0, 1.0))
    with pytest.raises(ParamError):
        H("math.Saturation", {"lower": 1.0, "upper": 0.0})
    H("math.Saturation", {"lower": 1.0, "upper": 1.0})  # equal limits are allowed


def test_rate_limiter_hand_sequence():
    # Ts = 0.1: rises at most 0.2 per hit, falls at most 0.1 per hit
    h = H("math.RateLimiter", {"rising_per_s": 2.0, "falling_per_s": -1.0, "initial": 0.0}, period_s=0.1)
    assert lookup("math.RateLimiter").discrete_states
    seq = []
    inputs = [1.0] * 7 + [0.55] * 6
    for k, u in enumerate(inputs):
        seq.append(h.output(0.1 * k, [u])[0])
        h.update(0.1 * k, [u])
    want = [0.2, 0.4, 0.6, 0.8, 1.0, 1.0, 1.0, 0.9, 0.8, 0.7, 0.6, 0.55, 0.55]
    np.testing.assert_allclose(seq, want, atol=1e-12)


def test_rate_limiter_vector_and_initial():
    h = H("math.RateLimiter", {"rising_per_s": 1.0, "falling_per_s": -3.0, "initial": 1.0},
          {"u": 3}, period_s=0.5)
    assert h.z.size == 3 and np.all(h.z == 1.0)
    u = np.array([10.0, 1.2, -10.0])
    y = h.output(0.0, u)
    np.testing.assert_allclose(y, [1.5, 1.2, -0.5])
    h.update(0.0, u)
    np.testing.assert_allclose(h.z, y)
    np.testing.assert_allclose(h.output(0.5, u), [2.0, 1.2, -2.0])


def test_rate_limiter_signs_checked():
    with pytest.raises(ParamError):
        H("math.RateLimiter", {"falling_per_s": 1.0})
    with pytest.raises(ParamError):
        H("math.RateLimiter", {"rising_per_s": -1.0})


# ----------------------------------------------------------------------------------------------
# logic
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("criterion,thr,passes", [
    ("u2>=threshold", 1.0, lambda c: c >= 1.0),
    ("u2>threshold", 1.0, lambda c: c > 1.0),
    ("u2!=0", 1.0, lambda c: c != 0.0),
])
def test_switch_criteria(criterion, thr, passes):
    h = H("logic.Switch", {"criterion": criterion, "threshold": thr})
    assert list(h.block.input_ports()) == ["u1", "control", "u3"]
    for c in (-1.0, 0.0, 0.5, 1.0, 1.5):
        want = 10.0 if passes(c) else -20.0
        assert h.output(0.0, [10.0, c, -20.0])[0] == want


def test_switch_vector_with_scalar_and_vector_control():
    a = np.array([1.0, 2.0, 3.0])
    b = np.array([-1.0, -2.0, -3.0])
    h = H("logic.Switch", {}, {"u1": 3, "control": 1, "u3": 3})
    np.testing.assert_array_equal(h.output(0.0, np.r_[a, 0.0, b]), a)
    np.testing.assert_array_equal(h.output(0.0, np.r_[a, -0.1, b]), b)
    h = H("logic.Switch", {}, {"u1": 3, "control": 3, "u3": 3})
    c = np.array([1.0, -1.0, 0.0])
    np.testing.assert_array_equal(h.output(0.0, np.r_[a, c, b]), np.where(c >= 0.0, a, b))


def test_switch_width_errors():
    with pytest.raises(WidthError):
        H("logic.Switch", {}, {"u1": 3, "control": 2, "u3": 3})
    with pytest.raises(WidthError):
        H("logic.Switch", {}, {"u1": 3, "control": 1, "u3": 2})


_REL = {"==": np.equal, "!=": np.not_equal, "<": np.less, "<=": np.less_equal, ">": np.greater,
        ">=": np.greater_equal}


@pytest.mark.parametrize("op", list(_REL))
def test_relational(op):
    a = np.array([1.0, 2.0, 3.0, np.nan, -0.0])
    b = np.array([2.0, 2.0, 1.0, 1.0, 0.0])
    h = H("logic.Relational", {"operator": op}, {"u1": 5, "u2": 5})
    np.testing.assert_array_equal(h.output(0.0, np.r_[a, b]), _REL[op](a, b).astype(float))
    h = H("logic.Relational", {"operator": op}, {"u1": 5, "u2": 1})   # scalar right operand
    np.testing.assert_array_equal(h.output(0.0, np.r_[a, 2.0]), _REL[op](a, 2.0).astype(float))


def test_relational_width_error():
    with pytest.raises(WidthError):
        H("logic.Relational", {}, {"u1": 3, "u2": 2})


_LOGIC = {
    "AND": lambda bits: all(bits), "OR": lambda bits: any(bits), "NAND": lambda bits: not all(bits),
    "NOR": lambda bits: not any(bits), "XOR": lambda bits: sum(bits) % 2 == 1,
}


@pytest.mark.parametrize("op", list(_LOGIC))
@pytest.mark.parametrize("n", [2, 3])
def test_logic_truth_tables(op, n):
    h = H("logic.Logic", {"operator": op, "n_inputs": n})
    assert len(h.block.input_ports()) == n
    for combo in itertools.product([0.0, 1.0, -2.5], repeat=n):
        want = 1.0 if _LOGIC[op]([v != 0.0 for v in combo]) else 0.0
        assert h.output(0.0, list(combo))[0] == want, (op, combo)


def test_logic_elementwise_vectors():
    a = np.array([0.0, 1.0, 0.0, 3.0])
    b = np.array([0.0, 0.0, 2.0, 4.0])
    h = H("logic.Logic", {"operator": "XOR"}, {"u1": 4, "u2": 4})
    assert h.block.out_widths == {"y": 4}
    np.testing.assert_array_equal(h.output(0.0, np.r_[a, b]), [0.0, 1.0, 1.0, 0.0])
    h = H("logic.Logic", {"operator": "AND"}, {"u1": 4, "u2": 4})
    np.testing.assert_array_equal(h.output(0.0, np.r_[a, b]), [0.0, 0.0, 0.0, 1.0])
    with pytest.raises(WidthError):
        H("logic.Logic", {"operator": "OR"}, {"u1": 4, "u2": 3})


def test_logic_not_and_single_input_reduction():
    h = H("logic.Logic", {"operator": "NOT"}, {"u1": 3})
    assert list(h.block.input_ports()) == ["u1"]
    np.testing.assert_array_equal(h.output(0.0, [0.0, 2.0, -1.0]), [1.0, 0.0, 0.0])
    h = H("logic.Logic", {"operator": "AND", "n_inputs": 1}, {"u1": 3})
    assert h.block.out_widths == {"y": 1}
    assert h.output(0.0, [1.0, 2.0, 3.0])[0] == 1.0
    assert h.output(0.0, [1.0, 0.0, 3.0])[0] == 0.0
    h = H("logic.Logic", {"operator": "OR", "n_inputs": 1}, {"u1": 3})
    assert h.output(0.0, [0.0, 0.0, 0.0])[0] == 0.0
    assert h.output(0.0, [0.0, 0.0, 5.0])[0] == 1.0


# ----------------------------------------------------------------------------------------------
# routing
# ----------------------------------------------------------------------------------------------

def test_mux():
    h = H("routing.Mux", {"n_inputs": 3}, {"u1": 2, "u2": 1, "u3": 3})
    assert h.block.out_widths == {"y": 6}
    u = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    np.testing.assert_array_equal(h.output(0.0, u), u)
    blk = h.block
    assert blk.configure({"u1": 2, "u2": None, "u3": 3}) == {"y": None}


def test_demux_widths():
    h = H("routing.Demux", {"widths": [2, 1, 3]}, {"u": 6})
    assert h.block.out_widths == {"y1": 2, "y2": 1, "y3": 3}
    u = np.arange(6.0) * 1.5
    np.testing.assert_array_equal(h.output(0.0, u), u)
    # output widths are known before the input width is
    assert h.block.configure({"u": None}) == {"y1": 2, "y2": 1, "y3": 3}
    with pytest.raises(WidthError) as err:
        H("routing.Demux", {"widths": [2, 1, 3]}, {"u": 5})
    assert err.value.port == "u"


def test_demux_equal_split():
    h = H("routing.Demux", {"n_outputs": 3}, {"u": 6})
    assert h.block.out_widths == {"y1": 2, "y2": 2, "y3": 2}
    h = H("routing.Demux", {}, {"u": 4})
    assert h.block.out_widths == {"y1": 2, "y2": 2}
    with pytest.raises(WidthError):
        H("routing.Demux", {"n_outputs": 4}, {"u": 6})


def test_demux_bad_params():
    with pytest.raises(ParamError):
        H("routing.Demux", {"widths": [2, 0]})
    with pytest.raises(ParamError):
        H("routing.Demux", {"widths": [1.5, 1]})
    with pytest.raises(ParamError):
        H("routing.Demux", {"widths": [1, 1], "n_outputs": 3})


def test_selector_one_based():
    u = np.array([10.0, 20.0, 30.0, 40.0])
    h = H("routing.Selector", {"indices": [4, 1, 1, 3]}, {"u": 4})
    assert h.block.out_widths == {"y": 4}
    np.testing.assert_array_equal(h.output(0.0, u), u[[3, 0, 0, 2]])
    h = H("routing.Selector", {"indices": 2}, {"u": 4})
    np.testing.assert_array_equal(h.output(0.0, u), [20.0])


def test_selector_errors():
    with pytest.raises(WidthError):
        H("routing.Selector", {"indices": [1, 5]}, {"u": 4})
    with pytest.raises(ParamError):
        H("routing.Selector", {"indices": [0]}, {"u": 4})
    with pytest.raises(ParamError):
        H("routing.Selector", {"indices": [1.5]}, {"u": 4})


# ----------------------------------------------------------------------------------------------
# sinks
# ----------------------------------------------------------------------------------------------

def test_terminator():
    h = H("sinks.Terminator", {}, {"u": 5})
    assert h.block.output_ports() == {}
    assert h.n_y == 0
    assert h.output(0.0, np.ones(5)).size == 0
    assert lookup("sinks.Terminator").output is None


# ----------------------------------------------------------------------------------------------
# documentation and declarations
# ----------------------------------------------------------------------------------------------

MINE = ["sources.Constant", "sources.Step", "sources.Ramp", "sources.Sine", "sources.Clock",
        "sources.PiecewiseLinear", "sources.Random", "math.Product", "math.MathFunction",
        "math.Saturation", "math.RateLimiter", "logic.Switch", "logic.Relational", "logic.Logic",
        "routing.Mux", "routing.Demux", "routing.Selector", "sinks.Terminator"]


@pytest.mark.parametrize("name", MINE)
def test_docstring_has_equations_and_ports_are_described(name):
    """The equations live in the docstring; the reference's port table comes from the
    declarations, so every port must say what it carries."""
    cls = lookup(name)
    doc = cls.__doc__
    assert cls.summary()
    assert "Equations:" in doc
    for row in port_rows(cls):
        assert row.split("|")[-2].strip(), row
