"""The power-electronics blocks (power.Transformer, power.HBridge, power.AveragedHBridge,
power.SPWM, power.DCLink with supply.Catenary) against independent references.

Every expected number comes from a reference computed here, never from the code's own output:

- scipy ``solve_ivp`` (DOP853, rtol 1e-10) of the switched equations (docs/crh5.md, sections
  'Transformer', 'Rectifiers and SPWM', 'DC link and filter'), with
  the gate pattern computed independently from the carrier formula at t = k·dt (the engine
  samples the PWM at the base step, so the gates are constant on each [k dt, (k+1) dt));
- the phasor solution I = (E − M·Udc∠−δ)/(R + jωL) and the table of operating points per
  catenary voltage (docs/crh5.md, section 'Rectifiers and SPWM');
- an event-driven ``solve_ivp`` of an ideal diode bridge (current flows only while |e| > u_dc,
  stops at zero) for the precharge with the pulses blocked;
- the exact periodic steady state of the averaged model (monodromy matrix of the linear
  time-periodic system) and the first-order ripple formula ΔU = I_dc/(2ωC_d cos φ);
- the carrier-interleaving theory (two unipolar bridges at 90° cancel the 2 f_c group; docs/crh5.md,
  section 'Rectifiers and SPWM').

Note on the API: ``blocksim.load(path, overrides)`` only validates the overrides; the values
that a run uses are those given to ``compile(overrides)`` or ``set_params``. Sample times that
name a diagram parameter ignore overrides altogether, so the 1 µs variant of test 6 rewrites the
YAML text.
"""
from __future__ import annotations

import functools
import math
import os

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

import blocksim

HERE = os.path.dirname(os.path.abspath(__file__))
DIAGRAMS = os.path.join(HERE, "diagrams")

# plant constants of docs/crh5.md, sections 'Transformer', 'Rectifiers and SPWM', 'DC link and filter'
# (the blocks' defaults; checked against the compiled diagrams)
F1 = 50.0
W = 2.0 * math.pi * F1
RATIO = 25000.0 / 1770.0
LN, RN = 5.4e-3, 0.15
CD = 6e-3
L2, C2, R2 = 0.84e-3, 3e-3, 0.05
FC = 250.0
UDC = 3600.0
DT = 1e-5
E_PK = math.sqrt(2.0) * 1770.0          # secondary emf peak at 25 kV
Z = RN + 1j * W * LN


# ----------------------------------------------------------------------------------------------
# compiled diagrams (one compilation each; parameters changed with set_params, which run() keeps)
# ----------------------------------------------------------------------------------------------
ONE_BRIDGE = os.path.join(DIAGRAMS, "open_loop_rectifier.yaml")
TWO_BRIDGE = os.path.join(DIAGRAMS, "power_two_bridge.yaml")
AVERAGED = os.path.join(DIAGRAMS, "power_averaged.yaml")

DEFAULTS = {
    "one": {"m_amp": 0.7122, "delta_rad": 0.3234, "r_load_ohm": 21.6, "udc0_v": 3600.0, "shift_deg": 0.0},
    "two": {"m_amp": 0.7122, "delta_rad": 0.3234, "r_load_ohm": 10.8, "udc0_v": 3600.0, "shift_a_deg": 0.0,
            "shift_b_deg": 90.0, "i0_a": 0.0, "i0_b": 0.0},
    "avg": {"kv_rms": 25.0, "m_amp": 0.7122, "delta_rad": 0.3234, "udc0_v": 3600.0, "cd_f": 6e-3,
            "i_load_a": 0.0, "i0_a": 0.0},
}
DEFAULTS["pre"] = DEFAULTS["interp"] = DEFAULTS["one"]
DEFAULTS["two_1us"] = DEFAULTS["two"]


def _text_variant(path: str, old: str, new: str, count: int) -> str:
    with open(path, encoding="utf-8") as f:
        text = f.read()
    assert text.count(old) == count, f"{os.path.basename(path)}: expected {count} × {old!r}"
    return text.replace(old, new)


@functools.lru_cache(maxsize=None)
def _sim(key: str):
    if key == "one":
        return blocksim.load(ONE_BRIDGE).compile()
    if key == "two":
        return blocksim.load(TWO_BRIDGE).compile()
    if key == "avg":
        return blocksim.load(AVERAGED).compile()
    if key == "pre":    # the shipped one-bridge diagram with the pulses blocked
        text = _text_variant(ONE_BRIDGE, "en:   {type: sources.Constant, params: {value: 1}}",
                             "en:   {type: sources.Constant, params: {value: 0}}", 1)
        return blocksim.load_string(text, name="power_precharge.yaml", base_dir=DIAGRAMS).compile()
    if key == "interp":   # the one-bridge diagram with the PWM's edges placed inside the step
        text = _text_variant(ONE_BRIDGE, "params: {shift_deg: shift_deg}", "params: {shift_deg: shift_deg, interpolate: true}", 1)
        return blocksim.load_string(text, name="open_loop_interpolated.yaml", base_dir=DIAGRAMS).compile()
    if key == "two_1us":  # base step and PWM sample time 1 µs (the solver dt and both sample_time)
        text = _text_variant(TWO_BRIDGE, "1.0e-5", "1.0e-6", 3)
        return blocksim.load_string(text, name="power_two_bridge_1us.yaml", base_dir=DIAGRAMS).compile()
    raise KeyError(key)


def run(key: str, stop: float, **params):
    sim = _sim(key)
    sim.set_params({**DEFAULTS[key], **params})
    return sim.run(stop_time=stop, log=None)


def window(res, t0: float, t1: float):
    """Sample indices of [t0, t1) (whole cycles when t1 − t0 is a multiple of 20 ms)."""
    dt = res.time[1] - res.time[0]
    return slice(int(round(t0 / dt)), int(round(t1 / dt)))


def harmonic(x: np.ndarray, t: np.ndarray, h: float) -> complex:
    """Peak phasor of harmonic h (of 50 Hz) over whole cycles: x ≈ Re(X e^{j h ω t})."""
    return complex(2.0 * np.mean(x * np.exp(-1j * h * W * t)))


def test_diagrams_use_the_crh5_parameters():
    """The references below use the CRH5 defaults (docs/crh5.md); the diagrams must run with the same."""
    for key in ("one", "two", "avg"):
        sim = _sim(key)
        sim.set_params(DEFAULTS[key])
        assert sim.dt == DT
        assert sim.get_param("xf.ratio") == pytest.approx(RATIO, rel=1e-12)
        assert sim.get_param("xf.ln_h") == LN and sim.get_param("xf.rn_ohm") == RN
        assert sim.get_param("dc.cd_f") == CD
        assert sim.get_param("dc.chopper_on_v") == math.inf      # no braking chopper in the references
    sim = _sim("two")
    assert (sim.get_param("dc.l2_h"), sim.get_param("dc.c2_f"), sim.get_param("dc.r2_ohm")) == (L2, C2, R2)
    for name in ("pwm_a", "pwm_b"):
        assert sim.get_param(f"{name}.f_carrier_hz") == FC and sim.get_param(f"{name}.mode") == "unipolar"
    assert _sim("one").get_param("pwm.f_carrier_hz") == FC and _sim("one").get_param("dc.filter") is False


# ----------------------------------------------------------------------------------------------
# independent references
# ----------------------------------------------------------------------------------------------
def emf(t, kv: float = 25.0):
    return math.sqrt(2.0) * 1000.0 * kv * np.cos(W * t) / RATIO


def unipolar_gates(t: np.ndarray, m: np.ndarray, shift_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """S_a = [m > c], S_b = [−m > c] with the triangle c = 1 − 4|φ − 1/2|, φ = frac(f_c t + shift/360)."""
    ph = FC * t + shift_deg / 360.0
    ph = ph - np.floor(ph)
    c = 1.0 - 4.0 * np.abs(ph - 0.5)
    return (m > c).astype(float), (-m > c).astype(float)


def switched_reference(t: np.ndarray, s: np.ndarray, i0, udc0: float, r_load: float, lc_filter: bool):
    """solve_ivp of  L di_k/dt = e − R i_k − S_k u,  C du/dt = Σ S_k i_k − i_f − u/R_load
    (+ L2 di_f/dt = u − u_C2 − R2 i_f, C2 du_C2/dt = i_f), S (N × n_bridges) held on each
    [t_k, t_k+1): integrated run by run of constant S. Returns the states at t (N × n_states)."""
    nb = s.shape[1]
    n = t.size
    change = np.nonzero(np.any(np.diff(s[:-1], axis=0) != 0, axis=1))[0] + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [n - 1]])
    y = np.concatenate([np.broadcast_to(np.asarray(i0, dtype=float), (nb,)), [udc0],
                        [0.0, udc0] if lc_filter else []])
    out = np.empty((n, y.size))
    out[0] = y
    for a, b in zip(starts, ends):
        sk = s[a].copy()

        def f(tt, x, sk=sk):
            i, u = x[:nb], x[nb]
            dx = np.empty_like(x)
            dx[:nb] = (emf(tt) - RN * i - sk * u) / LN
            i_in = float(np.dot(sk, i)) - u / r_load
            if lc_filter:
                dx[nb] = (i_in - x[nb + 1]) / CD
                dx[nb + 1] = (u - x[nb + 2] - R2 * x[nb + 1]) / L2
                dx[nb + 2] = x[nb + 1] / C2
            else:
                dx[nb] = i_in / CD
            return dx

        sol = solve_ivp(f, (t[a], t[b]), y, method="DOP853", rtol=1e-10, atol=1e-8, t_eval=t[a:b + 1])
        assert sol.success
        out[a:b + 1] = sol.y.T
        y = sol.y[:, -1]
    return out


def gate_pattern(res, m_amp: float, delta: float, names_shifts, n: int | None = None) -> np.ndarray:
    """The reference switching functions S = S_a − S_b of each PWM over the first n samples;
    asserts that the diagram's gates are the same (the SPWM block against the carrier formula)."""
    t = res.time[:n]
    m = m_amp * np.cos(W * t - delta)
    cols = []
    for name, shift in names_shifts:
        sa, sb = unipolar_gates(t, m, shift)
        g = res[f"{name}.gates"][:n]
        assert int(np.sum(g[:, 0] != sa)) == 0 and int(np.sum(g[:, 1] != sb)) == 0, name
        cols.append(sa - sb)
    return np.stack(cols, axis=1)


# ----------------------------------------------------------------------------------------------
# 1. open-loop switching model against solve_ivp
# ----------------------------------------------------------------------------------------------
def test_switching_one_bridge_matches_solve_ivp():
    """The shipped diagram (600 kW at the 25 kV operating point of docs/crh5.md, 21.6 Ω, from i = 0, u_dc = 3600 V):
    the engine integrates the same piecewise-smooth ODE as the reference, so the only error is
    ode4's at 10 µs (measured ~1.5e-10 of the peak current, 5e-11 of u_dc). The bound 1e-6 is far
    inside the 1 % / 0.5 % asked for and still catches a gate pattern that is one step late
    (which gives 1.3 % / 0.45 %)."""
    res = run("one", 0.2)
    s = gate_pattern(res, 0.7122, 0.3234, [("pwm", 0.0)])
    assert 150 <= np.sum(np.diff(s[:, 0]) != 0) <= 250        # ~1000 commutations per second
    ref = switched_reference(res.time, s, 0.0, 3600.0, 21.6, lc_filter=False)
    i, u = res["xf.i"], res["dc.udc"]
    err_i = np.max(np.abs(i - ref[:, 0])) / np.max(np.abs(ref[:, 0]))
    err_u = np.max(np.abs(u - ref[:, 1]) / ref[:, 1])
    assert err_i < 1e-6, err_i
    assert err_u < 1e-6, err_u
    np.testing.assert_allclose(res["xf.e"], emf(res.time), rtol=0, atol=1e-9 * E_PK)


def test_switching_two_bridges_with_lc_filter_matches_solve_ivp():
    """Two windings on one DC link with the 100 Hz branch, carriers at 0° and 90°: winding
    currents, u_dc, the filter current and capacitor voltage, and the primary current."""
    res = run("two", 0.15)
    s = gate_pattern(res, 0.7122, 0.3234, [("pwm_a", 0.0), ("pwm_b", 90.0)])
    assert np.any(s[:, 0] != s[:, 1])
    ref = switched_reference(res.time, s, 0.0, 3600.0, 10.8, lc_filter=True)
    i = res["xf.i"]
    assert i.shape == (res.time.size, 2)
    err = {
        "i": np.max(np.abs(i - ref[:, :2])) / np.max(np.abs(ref[:, :2])),
        "udc": np.max(np.abs(res["dc.udc"] - ref[:, 2]) / ref[:, 2]),
        "i_f": np.max(np.abs(res["dc.i_filter"] - ref[:, 3])) / np.max(np.abs(ref[:, 3])),
        "u_c2": np.max(np.abs(res["dc.u_c2"] - ref[:, 4]) / ref[:, 4]),
        "i_primary": np.max(np.abs(res["xf.i_primary"] - ref[:, :2].sum(axis=1) / RATIO))
        / np.max(np.abs(ref[:, :2].sum(axis=1) / RATIO)),
    }
    assert max(err.values()) < 1e-6, err        # measured ≤ 6e-9 (i_f), 1.4e-10 (i), 9e-10 (u_dc)
    assert np.max(np.abs(ref[:, 3])) > 100.0     # the filter branch really carries current


def test_interpolated_edges_match_solve_ivp():
    """power.SPWM with ``interpolate: true``: each gate is the fraction of the step [t_k, t_k + dt)
    in which the held m(t_k) is above the carrier (−m for S_b), here measured by sampling the
    carrier formula at 4000 midpoints per step (so the reference duty is within 1.3e-4 of the
    exact one); the circuit then integrates L di/dt = e − R i − S u_dc with that mean S over the
    step, which solve_ivp reproduces from the reference duties."""
    res = run("interp", 0.1)
    t = res.time
    m = 0.7122 * np.cos(W * t - 0.3234)
    sub = (np.arange(4000) + 0.5) / 4000 * DT
    ph = FC * (t[:, None] + sub[None, :])
    c = 1.0 - 4.0 * np.abs(ph - np.floor(ph) - 0.5)
    sa, sb = np.mean(m[:, None] > c, axis=1), np.mean(-m[:, None] > c, axis=1)
    g = res["pwm.gates"]
    assert np.max(np.abs(g[:, 0] - sa)) < 2e-4 and np.max(np.abs(g[:, 1] - sb)) < 2e-4
    assert np.mean((g[:, 0] > 0) & (g[:, 0] < 1)) > 0.001           # edges really fall inside steps
    s = (sa - sb)[:, None]
    ref = switched_reference(t, s, 0.0, 3600.0, 21.6, lc_filter=False)
    err_i = np.max(np.abs(res["xf.i"] - ref[:, 0])) / np.max(np.abs(ref[:, 0]))
    err_u = np.max(np.abs(res["dc.udc"] - ref[:, 1]) / ref[:, 1])
    assert err_i < 1e-4 and err_u < 1e-5, (err_i, err_u)


def test_interpolated_edges_converge_where_sampled_edges_need_a_finer_step():
    """The switching function's mean over each step is what a converter whose edges fall at any
    time applies, so with the same modulating signal (held every 10 µs) the interpolated model
    at a 10 µs step agrees with itself at 1 µs to a small fraction of the sampled model's error
    at 10 µs (each edge on the step grid, up to 10 µs of u_dc across the winding late)."""
    def udc(interpolate: bool, dt: float):
        # the modulating signal held every 10 µs in every variant (as a 10 kHz controller's is),
        # so that only the PWM's edges and the solver's step differ
        text = _text_variant(TWO_BRIDGE, "1.0e-5", repr(dt), 3)
        text = text.replace("  - mod.y -> pwm_a.m\n  - mod.y -> pwm_b.m",
                            "  - mod.y -> hold.u\n  - hold.y -> pwm_a.m\n  - hold.y -> pwm_b.m")
        text = text.replace("blocks:\n", "blocks:\n  hold:  {type: discrete.ZeroOrderHold, sample_time: 1.0e-5}\n", 1)
        assert "hold.y" in text and "hold:" in text
        if interpolate:
            for leg in ("a", "b"):
                text = text.replace(f"params: {{shift_deg: shift_{leg}_deg}}",
                                    f"params: {{shift_deg: shift_{leg}_deg, interpolate: true}}")
            assert text.count("interpolate: true") == 2
        sim = blocksim.load_string(text, name="two.yaml", base_dir=DIAGRAMS).compile()
        sim.set_params(DEFAULTS["two"])
        res = sim.run(stop_time=0.1, log=None)
        k = res.time >= 0.06
        return np.interp(np.arange(0.06, 0.1, 1e-4), res.time[k], res["dc.udc"][k])
    fine = udc(True, 1e-6)
    err_interp = np.max(np.abs(udc(True, 1e-5) - fine))
    err_sampled = np.max(np.abs(udc(False, 1e-5) - fine))
    err_sampled_1us = np.max(np.abs(udc(False, 1e-6) - fine))
    print(f"max |u_dc - interpolated at 1 µs|: interpolated 10 µs {err_interp:.4f} V, "
          f"sampled 10 µs {err_sampled:.3f} V, sampled 1 µs {err_sampled_1us:.3f} V")
    assert err_interp < 0.05 * err_sampled
    assert err_sampled_1us < err_sampled      # the sampled model converges towards it


# ----------------------------------------------------------------------------------------------
# 2. averaged model against the phasor solution (docs/crh5.md, section 'Rectifiers and SPWM')
# ----------------------------------------------------------------------------------------------
def steady_current_phasor(res, t0: float = 0.4, t1: float = 0.5) -> complex:
    k = window(res, t0, t1)
    return harmonic(res["xf.i"][k], res.time[k], 1)


@pytest.mark.parametrize("m_amp, delta", [(0.7122, 0.3234), (0.6, 0.5), (0.75, -0.2)])
def test_averaged_steady_state_matches_phasor(m_amp, delta):
    """u_dc held (C_d = 1e6 F: it moves < 1e-4 V in 0.5 s); from i = 0 the transient decays with
    L/R = 36 ms, so [0.4, 0.5) s is steady to ~1e-5. Measured: |I| within 4e-7, phase 5e-5°."""
    res = run("avg", 0.5, m_amp=m_amp, delta_rad=delta, cd_f=1e6)
    assert np.max(np.abs(res["dc.udc"] - UDC)) < 1e-3
    i_sim = steady_current_phasor(res)
    i_ref = (E_PK - m_amp * UDC * np.exp(-1j * delta)) / Z
    assert abs(i_sim) == pytest.approx(abs(i_ref), rel=2e-4)
    assert math.degrees(abs(np.angle(i_sim / i_ref))) < 0.01
    # the averaged bridge's AC voltage is m·u_dc
    np.testing.assert_allclose(res["hb.u_ab"], m_amp * np.cos(W * res.time - delta) * res["dc.udc"],
                               rtol=0, atol=1e-9 * UDC)


# docs/crh5.md, section 'Rectifiers and SPWM': catenary kV, I rms per 4QC, m traction, m regeneration
TABLE_3 = [(19.0, 377.0, 0.57, 0.61), (22.5, 377.0, 0.65, 0.70), (25.0, 339.0, 0.71, 0.75),
           (27.5, 308.0, 0.77, 0.81), (29.0, 292.0, 0.81, 0.85)]


@pytest.mark.parametrize("kv, i_rms, m_trac, m_regen", TABLE_3)
def test_averaged_operating_points_of_the_table(kv, i_rms, m_trac, m_regen):
    """Inverse problem: at unity power factor with the table's current (I = 2P/E peak, P = E·I rms),
    the phasor formula gives M and δ; driving the averaged model with them gives that current in
    phase with e (traction) or in antiphase (regeneration), and M is the table's m."""
    e_pk = math.sqrt(2.0) * kv * 1000.0 / RATIO
    for sign, m_table in ((1.0, m_trac), (-1.0, m_regen)):
        i_pk = sign * math.sqrt(2.0) * i_rms
        u_ab = e_pk - Z * i_pk
        m_amp, delta = abs(u_ab) / UDC, -float(np.angle(u_ab))
        assert abs(m_amp - m_table) <= 0.0055, (kv, sign, m_amp)
        res = run("avg", 0.5, kv_rms=kv, m_amp=m_amp, delta_rad=delta, cd_f=1e6)
        i_sim = steady_current_phasor(res)
        assert abs(i_sim) == pytest.approx(abs(i_pk), rel=5e-3)
        assert math.degrees(abs(np.angle(i_sim / i_pk))) < 0.5
        k = window(res, 0.4, 0.5)
        p = np.mean(res["xf.e"][k] * res["xf.i"][k])
        assert p == pytest.approx(sign * kv * 1000.0 / RATIO * i_rms, rel=5e-3)


def test_averaged_25kv_600kw_gives_m_071():
    """The 25 kV operating point (docs/crh5.md, section 'Rectifiers and SPWM'): 25 kV, 600 kW per
    bridge, unity PF: I = 2P/E_pk = 479.4 A,
    M = 0.7121, δ = 0.3228 rad; the simulated current has that amplitude and phase."""
    p = 600e3
    i_pk = 2.0 * p / E_PK
    u_ab = E_PK - Z * i_pk
    m_amp, delta = abs(u_ab) / UDC, -float(np.angle(u_ab))
    assert round(m_amp, 2) == 0.71
    res = run("avg", 0.5, m_amp=m_amp, delta_rad=delta, cd_f=1e6)
    i_sim = steady_current_phasor(res)
    assert abs(i_sim) == pytest.approx(i_pk, rel=5e-3)           # measured 7e-8
    assert abs(math.degrees(np.angle(i_sim))) < 0.5               # measured 5e-5°


# ----------------------------------------------------------------------------------------------
# 3. diode-bridge precharge (pulses blocked)
# ----------------------------------------------------------------------------------------------
def diode_bridge_reference(t_grid: np.ndarray, r_load: float, udc0: float = 0.0) -> np.ndarray:
    """Ideal single-phase diode bridge behind L_n, R_n onto C_d ∥ R_load, by solve_ivp with events:
    conducting with sign s: L di/dt = e − R i − s u, C du/dt = s i − u/R_load, until i = 0;
    off: i = 0, C du/dt = −u/R_load, until |e| rises above u (then it conducts with sign(e))."""
    t_end = float(t_grid[-1])
    t, y, mode = 0.0, np.array([0.0, udc0]), 0
    out = np.empty((t_grid.size, 2))
    while t < t_end:
        if mode == 0:
            e0 = float(emf(t))
            mode = 1 if e0 > y[1] else (-1 if -e0 > y[1] else 0)
        if mode == 0:
            def on_pos(tt, x):
                return float(emf(tt)) - x[1]

            def on_neg(tt, x):
                return -float(emf(tt)) - x[1]

            on_pos.terminal = on_neg.terminal = True
            on_pos.direction = on_neg.direction = 1
            sol = solve_ivp(lambda tt, x: [0.0, -x[1] / (r_load * CD)], (t, t_end), y, method="DOP853",
                            rtol=1e-11, atol=1e-9, events=[on_pos, on_neg], dense_output=True, max_step=1e-3)
            nxt = (1 if sol.t_events[0].size else -1) if sol.status == 1 else 0
        else:
            s = float(mode)

            def zero(tt, x):
                return x[0]

            zero.terminal = True
            zero.direction = -s

            def conducting(tt, x, s=s):
                return [(float(emf(tt)) - RN * x[0] - s * x[1]) / LN, (s * x[0] - x[1] / r_load) / CD]

            sol = solve_ivp(conducting, (t, t_end), y, method="DOP853", rtol=1e-11, atol=1e-9,
                            events=[zero], dense_output=True, max_step=1e-3)
            nxt = 0
        assert sol.success
        k = (t_grid >= t) & (t_grid <= sol.t[-1])
        out[k] = sol.sol(t_grid[k]).T
        if mode == 0:
            out[k, 0] = 0.0
        t, y = float(sol.t[-1]), sol.y[:, -1].copy()
        if mode != 0 and sol.status == 1:
            y[0] = 0.0
        mode = nxt
    return out


def conduction_intervals(i: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs [a, b) of samples with one nonzero sign of i."""
    sg = np.sign(i)
    edges = np.nonzero(np.diff(sg) != 0)[0] + 1
    bounds = np.concatenate([[0], edges, [i.size]])
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if sg[a] != 0]


@pytest.mark.parametrize("r_load", [1e12, 200.0])
def test_diode_precharge_matches_ideal_diode_bridge(r_load):
    """Pulses blocked, u_dc(0) = 0, no load (1e12 Ω) or a light one (200 Ω, 30 kW at 2.4 kV),
    0.3 s. There is no LC overshoot: the first pulse (from the emf peak at t = 0, the L_n–C_d
    resonance is 28 Hz) charges to 73 % of √2·E by 20 ms, then each half cycle adds a shrinking
    pulse and u_dc approaches √2·E from below (98 % at 0.3 s without load). Measured at 0.3 s
    without load: u_dc within 0.32 % of the reference at the end, 0.3 % of √2·E over the whole
    waveform, current within 0.4 % of its peak."""
    stop = 0.3
    res = run("pre", stop, udc0_v=0.0, r_load_ohm=r_load)
    t, i, u, e = res.time, res["xf.i"], res["dc.udc"], res["xf.e"]
    ref = diode_bridge_reference(t, r_load)
    assert np.max(np.abs(u - ref[:, 1])) / E_PK < 0.01
    assert np.max(np.abs(i - ref[:, 0])) / np.max(np.abs(ref[:, 0])) < 0.01
    assert u[-1] == pytest.approx(ref[-1, 1], rel=0.01)
    assert np.max(u) <= E_PK                                    # a diode bridge cannot pass the peak
    if r_load > 1e9:
        assert np.all(np.diff(u) >= -1e-9)                        # no load: u_dc never falls
        assert u[-1] > 0.97 * E_PK
    # no chatter: the current never jumps from one sign to the other; every conduction interval has
    # one sign, the signs alternate with the half cycles, and there are as many as in the reference
    assert not np.any(i[1:] * i[:-1] < 0)
    intervals = conduction_intervals(i)
    ref_intervals = conduction_intervals(ref[:, 0])
    signs = [np.sign(i[a]) for a, _ in intervals]
    assert all(s1 == -s2 for s1, s2 in zip(signs, signs[1:]))
    assert [np.sign(ref[a, 0]) for a, _ in ref_intervals] == signs
    assert len(intervals) == len(ref_intervals)
    # each conduction starts close to the reference's start (within a few steps: the bridge decides
    # to conduct at the start of a base step), with the sign of e, once |e| > u_dc (the crossing
    # lies inside the step before the first nonzero sample)
    for (a, _), (ra, _) in zip(intervals, ref_intervals):
        assert abs(a - ra) <= 10
        assert abs(e[a]) > u[a] and np.sign(e[a]) == np.sign(i[a])
    # while not conducting (two zero samples in a row) u_dc stays above |e|, or the diodes would
    # conduct; a single zero sample is the clamp's step between two intervals
    off = np.nonzero((i[:-1] == 0) & (i[1:] == 0))[0]
    assert np.all(np.abs(e[off]) <= u[off])


def test_blocked_current_turns_off_when_reverse_biased():
    """While the bridge is blocked and reverse biased (sign(i)·e < u_dc), L di/dt = e − R i − sign(i)·u_dc
    has the sign opposite to i, so |i| must fall from step to step until the clamp sets it to zero,
    and each conduction interval must end where the ideal diode bridge's does.
    Measured (no load, 0.3 s): 28 of 31 intervals end with a sawtooth of up to 2–4.3 A that lasts
    up to 300 steps (median 248) past the reference's end, 2392 steps in all with |i| rising (the
    current falls ~0.8 A a step; a step whose stages cross zero jumps it back up by ~3 A, while
    e − u_dc ≈ −400…−600 V). The spurious charge over-charges the link: 0.32 % above the reference
    at 0.3 s, 1.05 % at 0.7 s, where u_dc passes the emf peak (2504.3 V > 2503.2 V)."""
    res = run("pre", 0.3, udc0_v=0.0, r_load_ohm=1e12)
    i, u, e = res["xf.i"], res["dc.udc"], res["xf.e"]
    k = np.nonzero((i[:-1] != 0) & (np.sign(i[:-1]) * e[:-1] < u[:-1] - 10.0))[0]
    rising = k[np.abs(i[k + 1]) >= np.abs(i[k])]
    ends = [b for _, b in conduction_intervals(i)][:-1]
    ref_ends = [b for _, b in conduction_intervals(diode_bridge_reference(res.time, 1e12)[:, 0])][:-1]
    late = max(b - rb for b, rb in zip(ends, ref_ends))
    assert rising.size == 0 and late <= 2, (f"{rising.size} steps with |i| rising while reverse biased; "
                                            f"conduction ends up to {late} steps late")


# ----------------------------------------------------------------------------------------------
# 4. 100 Hz ripple without the LC filter (averaged model, constant-current load)
# ----------------------------------------------------------------------------------------------
def averaged_periodic_orbit(m_amp: float, delta: float, c_d: float, i_dc: float, n: int = 2000):
    """Exact periodic steady state of the averaged model, a linear time-periodic system
    L di/dt = e − R i − m(t) u, C du/dt = m(t) i − I_dc: the monodromy matrix Φ and the
    particular solution over one period T give x(0) = (I − Φ)⁻¹ x_p(T). Returns x(0), the
    period's sample times and the states there."""
    period = 1.0 / F1

    def mod(t):
        return m_amp * math.cos(W * t - delta)

    def f(t, y):
        m, e = mod(t), E_PK * math.cos(W * t)
        out = np.empty(6)
        for j in range(3):       # two homogeneous solutions and the particular one
            i, u = y[2 * j], y[2 * j + 1]
            out[2 * j] = (-RN * i - m * u + (e if j == 2 else 0.0)) / LN
            out[2 * j + 1] = (m * i - (i_dc if j == 2 else 0.0)) / c_d
        return out

    s = solve_ivp(f, (0.0, period), [1.0, 0.0, 0.0, 1.0, 0.0, 0.0], method="DOP853", rtol=1e-11, atol=1e-10)
    y = s.y[:, -1]
    phi = np.array([[y[0], y[2]], [y[1], y[3]]])
    x0 = np.linalg.solve(np.eye(2) - phi, y[4:6])
    tg = np.arange(n) * period / n
    s2 = solve_ivp(lambda t, x: [(E_PK * math.cos(W * t) - RN * x[0] - mod(t) * x[1]) / LN,
                                 (mod(t) * x[0] - i_dc) / c_d],
                   (0.0, period), x0, method="DOP853", rtol=1e-11, atol=1e-10, t_eval=tg)
    return x0, tg, s2.y


def unity_pf_operating_point(p_dc: float, c_d: float):
    """M, δ whose periodic steady state has mean u_dc = 3600 V and a current in phase with e
    for the load I_dc = P/U_dc (first guess from the phasors: E·I/2 − R·I²/2 = P)."""
    i_dc = p_dc / UDC
    i_pk = (E_PK - math.sqrt(E_PK ** 2 - 8.0 * RN * p_dc)) / (2.0 * RN)
    u_ab = E_PK - Z * i_pk

    def resid(x):
        _, tg, y = averaged_periodic_orbit(x[0], x[1], c_d, i_dc, n=400)
        return [np.mean(y[1]) - UDC, harmonic(y[0], tg, 1).imag]

    m_amp, delta = fsolve(resid, [abs(u_ab) / UDC, -float(np.angle(u_ab))], xtol=1e-12)
    return float(m_amp), float(delta), i_dc


@pytest.mark.parametrize("p_dc, c_d", [(600e3, 6e-3), (-600e3, 6e-3), (600e3, 3e-3)])
def test_dc_ripple_without_filter(p_dc, c_d):
    """The 100 Hz ripple amplitude against the first-order formula. The 100 Hz part of m·i has the
    amplitude |U_ab|·I/(2 U_dc) = I_dc/cos φ (φ the angle between u_ab and i, = δ at unity PF), so
    ΔU = I_dc/(2ωC_d cos φ) (docs/crh5.md, section 'DC link and filter', after Deng, Meng and
    Qiu). Open loop, the DC level is set by a
    slow (τ ≈ 0.5 s) mode and the ripple itself shifts it (M, δ of the phasors give a 3839 V mean),
    so M, δ and the initial state come from the exact periodic orbit of the reference; the
    simulation must then stay on it. (600 kW, 3 mF) is one bridge's share of 1.2 MW on 6 mF.
    Measured: ΔU/(I_dc/(2ωC cos δ)) − 1 = +0.67 %, +0.73 %, +1.3 %; against I_dc/(2ωC) without
    the cos δ: +6.3 %, +5.2 %, +6.8 %."""
    m_amp, delta, i_dc = unity_pf_operating_point(p_dc, c_d)
    x0, tg, orbit = averaged_periodic_orbit(m_amp, delta, c_d, i_dc)
    res = run("avg", 0.2, m_amp=m_amp, delta_rad=delta, cd_f=c_d, i_load_a=i_dc, i0_a=x0[0], udc0_v=x0[1])
    t, u, i = res.time, res["dc.udc"], res["xf.i"]
    # the simulation follows the reference orbit (period 2000 steps)
    ph = np.mod(np.round(t / DT).astype(np.int64), tg.size)
    assert np.max(np.abs(u - orbit[1][ph])) < 1e-4 * UDC
    assert np.max(np.abs(i - orbit[0][ph])) < 1e-4 * np.max(np.abs(orbit[0]))
    k = window(res, 0.1, 0.2)
    uk, tk = u[k], t[k]
    assert np.mean(uk) == pytest.approx(UDC, abs=0.5)
    i1 = harmonic(i[k], tk, 1)
    assert abs(math.degrees(np.angle(i1 * np.sign(p_dc)))) < 0.05          # unity power factor
    ripple = abs(harmonic(uk, tk, 2))                                      # 100 Hz amplitude
    assert (np.max(uk) - np.min(uk)) / 2 == pytest.approx(ripple, rel=0.01)
    first_order = abs(i_dc) / (2.0 * W * c_d)
    assert ripple == pytest.approx(first_order / math.cos(delta), rel=0.025)
    assert ripple == pytest.approx(first_order, rel=0.08)


# ----------------------------------------------------------------------------------------------
# 5. interleaving of two unipolar bridges
# ----------------------------------------------------------------------------------------------
def group_500(x: np.ndarray, t: np.ndarray) -> float:
    """(I_9² + I_11²)^½ / I_1 over whole 50 Hz cycles."""
    return math.hypot(abs(harmonic(x, t, 9)), abs(harmonic(x, t, 11))) / abs(harmonic(x, t, 1))


def steady_two_bridge(shift_b: float):
    i0 = ((E_PK - 0.7122 * UDC * np.exp(-1j * 0.3234)) / Z).real     # start near the steady state
    res = run("two", 0.3, shift_a_deg=0.0, shift_b_deg=shift_b, i0_a=i0, i0_b=i0)
    k = window(res, 0.2, 0.3)
    return res.time[k], res["xf.i"][k], res["xf.i_primary"][k], res["dc.udc"][k]


def test_interleaving_cancels_the_500hz_group():
    """Carriers at 0° and 90°: the 2 f_c group (harmonics 9, 11) is ~22 % of the fundamental in
    each winding and ~0.1 % in the primary current (measured reduction ≈ 200×); u_dc's
    peak-to-peak falls from 85 V to 48 V (docs/crh5.md, section 'Rectifiers and SPWM', quotes 86
    and 46 V closed loop)."""
    t, i, ip, udc = steady_two_bridge(90.0)
    per_winding = [group_500(i[:, 0], t), group_500(i[:, 1], t)]
    summed = group_500(ip, t)
    assert all(0.10 < g < 0.50 for g in per_winding), per_winding
    assert summed < min(per_winding) / 10.0, (summed, per_winding)
    assert group_500(i.sum(axis=1), t) == pytest.approx(summed, rel=1e-9)
    # both fundamentals add up in the primary
    assert abs(harmonic(ip, t, 1)) * RATIO == pytest.approx(abs(harmonic(i.sum(axis=1), t, 1)), rel=1e-9)
    udc0 = steady_two_bridge(0.0)[3]
    assert np.ptp(udc) < 0.7 * np.ptp(udc0)


def test_without_shift_the_500hz_group_stays():
    t, i, ip, _ = steady_two_bridge(0.0)
    per_winding = group_500(i[:, 0], t)
    assert 0.10 < per_winding < 0.50
    np.testing.assert_array_equal(i[:, 0], i[:, 1])            # identical bridges, identical currents
    assert group_500(ip, t) == pytest.approx(per_winding, rel=0.01)


# ----------------------------------------------------------------------------------------------
# 6. step size: ode4 at 10 µs against 1 µs
# ----------------------------------------------------------------------------------------------
def test_dt_10us_against_1us():
    """The two-bridge diagram with the PWM sampled at the base step, dt = 10 µs and 1 µs, 0.2 s.
    The switching instants differ (by up to one 10 µs step), so the runs differ by the modelling
    of the PWM rather than by ode4 (each run matches solve_ivp of its own gate pattern to ~1e-9).
    Measured: RMS difference of u_dc 1.06 V = 0.030 % of the RMS of u_dc (0–0.2 s); relative to
    the RMS of u_dc's deviation from its mean it is 2.2 % (0–0.2 s) and 9.8 % in the steady state
    (0.1–0.2 s, mostly a 1.25 V offset of the mean), so only the first reading meets 0.5 %.
    Winding currents: 1.2 % RMS."""
    stop = 0.2
    coarse = run("two", stop)
    fine = run("two_1us", stop)
    assert fine.time.size == 10 * (coarse.time.size - 1) + 1
    np.testing.assert_allclose(fine.time[::10], coarse.time, rtol=0, atol=1e-12)
    # each against solve_ivp of its own gates (first 0.05 s of the fine run keeps the reference short)
    for res, n in ((coarse, coarse.time.size), (fine, 50001)):
        s = gate_pattern(res, 0.7122, 0.3234, [("pwm_a", 0.0), ("pwm_b", 90.0)], n)
        ref = switched_reference(res.time[:n], s, 0.0, 3600.0, 10.8, lc_filter=True)
        assert np.max(np.abs(res["dc.udc"][:n] - ref[:, 2]) / ref[:, 2]) < 1e-6
    u10, u1 = coarse["dc.udc"], fine["dc.udc"][::10]
    rms = math.sqrt(np.mean((u10 - u1) ** 2))
    assert rms / math.sqrt(np.mean(u1 ** 2)) < 0.005
    assert rms > 0.0                                       # the switching instants do differ
    i10, i1 = coarse["xf.i"], fine["xf.i"][::10]
    assert math.sqrt(np.mean((i10 - i1) ** 2)) / math.sqrt(np.mean(i1 ** 2)) < 0.03   # measured 1.2 %


# ----------------------------------------------------------------------------------------------
# 7. bipolar against unipolar modulation
# ----------------------------------------------------------------------------------------------
def test_bipolar_pwm_puts_its_first_group_at_the_carrier_frequency():
    """Bipolar SPWM switches both legs together (S_b = 1 − S_a, u_ab = ±u_dc, never 0), so its
    first carrier group sits at f_c = 250 Hz (harmonic 5 of 50 Hz and its sideband 3; sideband 7
    is shared with unipolar's 2 f_c − 3 f_1); unipolar moves it to 2 f_c (harmonics 9 and 11) and
    leaves harmonics 3 and 5 nearly empty (docs/crh5.md, section 'Rectifiers and SPWM')."""
    spectra = {}
    for mode in ("unipolar", "bipolar"):
        sim = blocksim.load(ONE_BRIDGE, overrides={"pwm.mode": mode}).compile()
        res = sim.run(stop_time=0.2, log=None)
        g = res["pwm.gates"]
        if mode == "bipolar":
            np.testing.assert_array_equal(g[:, 0] + g[:, 1], 1.0)
        else:
            assert np.any(g[:, 0] == g[:, 1])                  # the zero state u_ab = 0 occurs
        k = window(res, 0.1, 0.2)
        t, i = res.time[k], res["xf.i"][k]
        i1 = abs(harmonic(i, t, 1))
        spectra[mode] = {h: abs(harmonic(i, t, h)) / i1 for h in (3, 5, 7, 9, 11)}
    bi, uni = spectra["bipolar"], spectra["unipolar"]
    f_c_group = lambda s: math.hypot(s[3], s[5])                               # noqa: E731
    two_f_c_group = lambda s: math.hypot(s[9], s[11])                          # noqa: E731
    assert f_c_group(bi) > 5 * f_c_group(uni), (bi, uni)
    assert f_c_group(bi) > two_f_c_group(bi), bi
    assert two_f_c_group(uni) > 5 * f_c_group(uni), uni
