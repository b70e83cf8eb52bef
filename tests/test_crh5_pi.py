"""The CRH5 dual rectifier under PI control: scenarios, the neutral-section sequence and the
closed loop's steady state, against references computed here from the equations."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

import blocksim
from blocksim.errors import DiagramError

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIAGRAMS = os.path.join(REPO, "diagrams")
DUAL = os.path.join(DIAGRAMS, "dual_rectifier_pi.yaml")


def _dual_text(**replace: str) -> str:
    with open(DUAL, encoding="utf-8") as fh:
        text = fh.read()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


def test_scenario_sets_parameters_stop_time_and_segments():
    model = blocksim.load(DUAL, scenario="grade_change")
    assert model.solver["stop_time"] == 10.0
    assert model.scenario["name"] == "grade_change"
    assert [s["name"] for s in model.metrics["segments"]] == ["start-up", "flat", "uphill", "downhill"]
    values = model.evaluate()
    np.testing.assert_array_equal(values["grade"]["values"], [0.0, 0.0, 20.0, 20.0, -20.0])
    # the diagram's default scenario is stable_flat
    assert blocksim.load(DUAL).scenario["name"] == "stable_flat"


def test_random_scenario_parameter_is_seeded_and_recorded():
    a = blocksim.load(DUAL, scenario="all_situation", seed=3)
    b = blocksim.load(DUAL, scenario="all_situation", seed=3)
    c = blocksim.load(DUAL, scenario="all_situation", seed=4)
    draw = a.scenario["random"]["ns_start_s"]
    assert draw == b.scenario["random"]["ns_start_s"] != c.scenario["random"]["ns_start_s"]
    assert draw == pytest.approx(np.random.default_rng(3).uniform(2.0, 8.5))
    seq = a.evaluate()["seq"]
    np.testing.assert_allclose(seq["dead_start_s"], [draw])
    np.testing.assert_allclose(seq["dead_end_s"], [draw + 0.4])
    assert a.seed == 3


def test_scenario_errors_name_file_line_and_column(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("blocksim_scenario: 1\nparameters:\n  grade_permile: [0.0]\n")
    with pytest.raises(DiagramError) as exc:
        blocksim.load(DUAL, scenario=str(bad))
    msg = str(exc.value)
    assert f"{bad}:3:3" in msg and "scenario parameter 'grade_permile'" in msg and "grade_permille" in msg
    with pytest.raises(DiagramError, match="no scenario 'nope' \\(known: .*stable_flat"):
        blocksim.load(DUAL, scenario="nope")


@pytest.fixture(scope="module")
def ns_run():
    sim = blocksim.load(DUAL, scenario="ns_flat").compile()
    return sim.run(stop_time=3.6, log=None)


def test_neutral_section_sequence(ns_run):
    """ns_flat: dead catenary on [2.0, 2.4) s; the sequencer ramps the load down from
    2.0 - 0.1 - 0.5 = 1.4 s, opens at 1.9 s, re-closes at 2.45 s, waits for PLL lock, ramps the
    reference from the sagged u_dc at 3000 V/s, then the load back in 0.5 s."""
    r = ns_run
    t, st = r.time, r["seq.state"]
    ts = 1e-4

    def first(cond):
        return float(t[np.argmax(cond)])

    assert first(st == 1) == pytest.approx(1.4, abs=ts)
    assert first(st == 2) == pytest.approx(1.9, abs=ts)
    assert first((st == 3) & (t > 1.0)) == pytest.approx(2.45, abs=ts)   # (state 3 also at start-up)
    t_release = first((st == 4) & (t > 1.0))
    # the PLL re-locks within its design settling time (4.6/(zeta wn) = 0.1 s) plus the 20 ms test
    assert 2.45 < t_release < 2.45 + 0.15
    # while open: no current in either winding, no load but the 50 kW auxiliaries
    open_ = (t > 1.91) & (t < 2.44)
    assert np.max(np.abs(r["xf.i"][open_])) == 0.0
    np.testing.assert_allclose(r["p_load.y"][open_], 50e3, rtol=1e-12)
    # the PLL is held while the breaker is open: its frequency stays at the grid's 100 pi
    omega = r["pll.omega"][open_]
    assert np.ptp(omega) == 0.0 and omega[0] == pytest.approx(100 * math.pi, abs=0.05)
    # the auxiliaries drain the link: C dU/dt = -P/U, so U(t)^2 = U0^2 - 2 P (t - t0)/C_eq with
    # C_eq = C_d + C_2 (9 mF; the filter capacitor discharges through its inductor too)
    k0, k1 = np.searchsorted(t, 1.95), np.searchsorted(t, 2.40)
    u0, u1 = r["dc.udc"][k0], r["dc.udc"][k1]
    u1_ref = math.sqrt(u0 ** 2 - 2 * 50e3 * (t[k1] - t[k0]) / 9e-3)
    assert u1 == pytest.approx(u1_ref, rel=0.02)
    # after the restart the reference ramps from the measured voltage to 3600 V at 3000 V/s
    ref = r["seq.udc_ref_v"]
    k = np.searchsorted(t, t_release) + 1
    ramp_s = (3600.0 - ref[k]) / 3000.0
    assert first((st == 5) & (t > t_release)) == pytest.approx(t_release + ramp_s, abs=3 * ts)
    # and the DC link is back at 3600 V +- 2 % (10 ms average) by the end of the run
    late = t > 3.4
    assert abs(np.mean(r["dc.udc"][late]) - 3600.0) < 0.02 * 3600.0


def test_averaged_dual_rectifier_steady_state_matches_phasor_solution():
    """Averaged bridges, flat track at 200 km/h, 27.5 kV: in steady state each converter takes
    half the DC power, at unity power factor: (1/2) E I = P_k + (1/2) R I^2 per converter
    (peak values, P_k = P/2), so I = (E - sqrt(E^2 - 8 R P_k)) / (2 R); the converter voltage is the phasor
    U_ab = E - (R + j w L) I, and the modulation index |U_ab| / U_dc."""
    text = _dual_text(**{"file: lib/bridge_switching.yaml, params: {shift_deg: 0": "file: lib/bridge_averaged.yaml, params: {shift_deg: 0",
                         "file: lib/bridge_switching.yaml, params: {shift_deg: 90": "file: lib/bridge_averaged.yaml, params: {shift_deg: 90",
                         "signals: [cat.u,": "signals: [ca.m, ca/ipark.alpha, cat.u,"})
    model = blocksim.load_string(text, name=os.path.join(DIAGRAMS, "averaged.yaml"), base_dir=DIAGRAMS)
    r = model.compile().run(stop_time=2.0, log=None)
    t = r.time
    ss = (t >= 1.8) & (t < 2.0)            # ten whole 50 Hz cycles
    e_pk = math.sqrt(2) * 27.5e3 / (25000 / 1770)
    rn, ln, w = 0.15, 5.4e-3, 100 * math.pi
    p_total = float(np.mean(r["p_load.y"][ss]))
    # the series filter's resistance takes R2 i_f^2 on top (its 100 Hz current is small here)
    pk = p_total / 2
    i_ref = (e_pk - math.sqrt(e_pk ** 2 - 8 * rn * pk)) / (2 * rn)
    # fit i = a cos wt + b sin wt over whole cycles
    basis = np.column_stack([np.cos(w * t[ss]), np.sin(w * t[ss])])
    for k in range(2):
        a, b = np.linalg.lstsq(basis, r["xf.i"][ss][:, k], rcond=None)[0]
        assert math.hypot(a, b) == pytest.approx(i_ref, rel=0.01)
        assert abs(math.atan2(b, a)) < math.radians(1.0)          # in phase with e = E cos wt
    u_ab = abs(e_pk - (rn + 1j * w * ln) * i_ref)
    udc = float(np.mean(r["dc.udc"][ss]))
    a, b = np.linalg.lstsq(basis, r["ca.m"][ss], rcond=None)[0]
    assert math.hypot(a, b) == pytest.approx(u_ab / udc, rel=0.01)
    assert udc == pytest.approx(3600.0, rel=0.002)
