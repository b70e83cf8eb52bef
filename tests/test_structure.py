"""One compiled schedule per diagram structure: every shipped scenario of a diagram runs on the
same schedule (its tables live in the parameter memory, with room to grow), a change that does
alter the structure says so, and a table of any length within its room gives the values of an
independent interpolation."""
from __future__ import annotations

import glob
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import blocksim
from blocksim.block import MIN_TABLE_CAPACITY, parameter_capacity
from blocksim.codegen import _kernel_files_digest, _kernel_modules, _source_key
from blocksim.compiler import build_layout
from blocksim.errors import SimulationError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIAGRAMS = os.path.join(ROOT, "diagrams")
SCENARIOS = sorted(glob.glob(os.path.join(DIAGRAMS, "scenarios", "*.yaml")))

# Counts numba's own compile events (fired only when numba compiles, not when it loads a cached
# function), so the count does not rest on blocksim's bookkeeping.
COUNT_SCRIPT = textwrap.dedent("""
    import glob, json, os, sys
    from numba.core import event
    import blocksim
    diagram, scenarios = sys.argv[1], sys.argv[2:]
    compiled_loops, statuses, digests, grades = [], [], [], []
    with event.install_recorder("numba:compile") as rec:
        for scenario in scenarios:
            sim = blocksim.load(diagram, scenario=scenario).compile()
            sim.run(stop_time=2e-4, log=None)
            statuses.append(sim.compile_info.status)
            digests.append(sim.digest)
            grades.append(sim.get_param("grade.times").tolist())
    for _t, ev in rec.buffer:
        disp = ev.data.get("dispatcher") if isinstance(ev.data, dict) else None
        fn = getattr(disp, "py_func", None)
        if ev.is_start and fn is not None and fn.__module__.startswith("blocksim_schedule_") \\
                and fn.__name__ == "chunk":
            compiled_loops.append(fn.__module__)
    print("RESULT " + json.dumps({"loops": compiled_loops, "statuses": statuses, "digests": digests,
                                  "grades": grades}))
""")


def _fresh_env(tmp_path) -> dict:
    env = dict(os.environ)
    env["BLOCKSIM_CACHE_DIR"] = str(tmp_path / "blocksim")
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba")
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    return env


def test_every_shipped_scenario_of_the_dual_rectifier_compiles_once(tmp_path):
    diagram = os.path.join(DIAGRAMS, "dual_rectifier_pi.yaml")
    out = subprocess.run([sys.executable, "-c", COUNT_SCRIPT, diagram, *SCENARIOS], env=_fresh_env(tmp_path),
                         capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    (line,) = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")]
    res = json.loads(line[7:])
    assert len(SCENARIOS) >= 10
    assert len(res["loops"]) == 1, res["loops"]          # numba compiled the step loop once
    assert res["statuses"].count("compiled") == 1 and res["statuses"][0] == "compiled", res["statuses"]
    assert len(set(res["digests"])) == 1
    # ... and each scenario's own profile reached the parameter memory (they differ in length)
    assert len({len(g) for g in res["grades"]}) >= 3


@pytest.mark.parametrize("name", ["dual_rectifier_drl", "single_rectifier_pi", "single_rectifier_drl"])
def test_the_other_shipped_diagrams_have_one_structure_across_scenarios(name):
    """Without compiling: every scenario of the diagram lays out to the same source key (what
    the generated source depends on) as the diagram alone."""
    diagram = os.path.join(DIAGRAMS, f"{name}.yaml")
    keys = set()
    for scenario in [None, *SCENARIOS]:
        try:
            model = blocksim.load(diagram, scenario=scenario)
        except blocksim.DiagramError:
            continue                 # a scenario written for the other diagram's parameters
        layout = build_layout(model, dict(model.overrides))
        kernels = _kernel_files_digest(_kernel_modules(layout))
        keys.add(_source_key(layout, kernels, "settings"))
    assert len(keys) == 1


def test_capacity_rule():
    from blocks.math import Gain
    from blocks.sources import PiecewiseLinear
    assert parameter_capacity(Gain, 3) == 3                       # no tables: exactly what it packs
    assert parameter_capacity(PiecewiseLinear, 5) == MIN_TABLE_CAPACITY
    assert parameter_capacity(PiecewiseLinear, MIN_TABLE_CAPACITY) == MIN_TABLE_CAPACITY
    assert parameter_capacity(PiecewiseLinear, MIN_TABLE_CAPACITY + 1) == 2 * MIN_TABLE_CAPACITY
    assert parameter_capacity(PiecewiseLinear, 1000) == 1024


TABLES = """
blocksim: 1
name: tables
solver: {method: ode1, dt: 1.0e-3, stop_time: 1.0}
parameters:
  t_s: [0.0, 1.0]
  v: [0.0, 1.0]
blocks:
  clock: {type: sources.Clock}
  prof:  {type: sources.PiecewiseLinear, params: {times: t_s, values: v}}
  look:  {type: lookup.Lookup1D, params: {breakpoints: t_s, table: v}}
  err:   {type: math.Sum, params: {signs: "+-"}}
connections:
  - clock.y -> look.u
  - prof.y -> err.u1
  - look.y -> err.u2
log: {signals: [prof.y, look.y, clock.y]}
"""


def _table(n: int, seed: int) -> tuple[list[float], list[float]]:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 1.0, n))
    t[0] = 0.0
    return t.tolist(), rng.normal(size=n).tolist()


def test_tables_of_any_length_within_their_room_run_on_one_schedule():
    sim = blocksim.load_string(TABLES).compile()
    digest = sim.digest
    for n, seed in ((2, 0), (5, 1), (17, 2), (30, 3)):      # 1 + 2n numbers: up to 61 of 64
        t, v = _table(n, seed)
        sim.set_params({"t_s": t, "v": v})
        res = sim.run(stop_time=1.0, log=None)
        time = res.time
        expect = np.interp(time, t, v)                       # numpy's piecewise-linear interpolation
        np.testing.assert_allclose(res["prof.y"], expect, rtol=0, atol=1e-12)
        np.testing.assert_allclose(res["look.y"], np.interp(res["clock.y"], t, v), rtol=0, atol=1e-12)
        # a new load with the table as an override lays out to the same schedule
        other = blocksim.load_string(TABLES, overrides={"t_s": t, "v": v}).compile()
        assert other.digest == digest
    t, v = _table(40, 4)                                     # 81 numbers: more than the room of 64
    with pytest.raises(SimulationError, match=r"block 'prof'.*tables need 81 numbers, more than the 64 "
                                              r"compiled for them; recompile"):
        sim.set_params({"t_s": t, "v": v})
    bigger = blocksim.load_string(TABLES, overrides={"t_s": t, "v": v}).compile()
    assert bigger.digest != digest
    np.testing.assert_allclose(bigger.run(log=None)["prof.y"], np.interp(np.arange(1001) * 1e-3, t, v),
                               rtol=0, atol=1e-12)


RC_FILTER = """
blocksim: 1
name: dc_switch
solver: {method: ode4, dt: 1.0e-5, stop_time: 0.02}
parameters: {filter_on: true}
blocks:
  i_in:   {type: sources.Constant, params: {value: 100.0}}
  i_load: {type: sources.Constant, params: {value: 0.0}}
  dc:     {type: power.DCLink, params: {cd_f: 0.01, filter: filter_on, udc0_v: 1000.0}}
connections:
  - i_in.y -> dc.i_in
  - i_load.y -> dc.i_load
log: {signals: [dc.udc, dc.i_filter, dc.u_c2]}
"""


def test_the_dc_link_filter_is_a_run_time_switch():
    """Off: one capacitor, u = u0 + I t / C exactly (ode4 is exact on a ramp); on: the LC branch
    draws current, so u stays below the ramp. The same schedule for both, and for every YAML
    spelling of false in --set."""
    sim = blocksim.load_string(RC_FILTER).compile()
    on = sim.run(log=None)
    sim.set_param("filter_on", False)
    off = sim.run(log=None)
    ramp = 1000.0 + 100.0 * off.time / 0.01
    np.testing.assert_allclose(off["dc.udc"], ramp, rtol=1e-12)
    np.testing.assert_allclose(off["dc.u_c2"], ramp, rtol=1e-12)
    assert np.all(off["dc.i_filter"] == 0.0)
    assert on["dc.i_filter"][-1] > 1.0 and on["dc.udc"][-1] < ramp[-1] - 1.0
    for spelling in ("false", "False", "FALSE", "no", "off", "Off", "0"):
        other = blocksim.load_string(RC_FILTER, overrides={"filter_on": spelling}).compile()
        assert other.digest == sim.digest
        assert other.get_param("dc.filter") is False
    assert blocksim.load_string(RC_FILTER, overrides={"filter_on": "on"}).compile().get_param("dc.filter") is True


SMALL = """
blocksim: 1
name: why
solver: {method: ode1, dt: 1.0e-3, stop_time: 0.01}
parameters: {t_s: [0.0, 1.0], v: [0.0, 1.0]}
blocks:
  prof: {type: sources.PiecewiseLinear, params: {times: t_s, values: v}}
  one:  {type: sources.Constant, params: {value: 1.0}}
  err:  {type: math.Sum, params: {signs: "+-"}}
connections:
  - prof.y -> err.u1
  - one.y -> err.u2
log: {signals: [err.y]}
"""


def test_the_command_line_says_why_it_compiles(tmp_path):
    path = tmp_path / "why.yaml"
    path.write_text(SMALL)
    env = _fresh_env(tmp_path)

    def run(*sets: str) -> list[str]:
        cmd = [sys.executable, "-m", "cli", "run", str(path), "--no-progress", "--out", str(tmp_path / "o.h5")]
        for s in sets:
            cmd += ["--set", s]
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, cwd=ROOT)
        assert out.returncode == 0, out.stderr
        (tmp_path / "o.h5").unlink()
        return [line for line in out.stderr.splitlines() if ": compiling (" in line]

    assert run() == ["why: compiling (first compile of this diagram with this cache)"]
    assert run("t_s=[0, 0.5, 1]", "v=[0, 2, 1]") == []                  # a longer table, same room
    times = "[" + ", ".join(str(i / 40) for i in range(40)) + "]"      # 81 numbers: room 64 -> 128
    assert run(f"t_s={times}", f"v={times}") == \
        ["why: compiling (new structure: block 'prof' parameter room: 64 numbers -> 128 numbers)"]
    assert run("err.signs=-+") == ["why: compiling (new structure: block 'err' parameter 'signs': +- -> -+)"]
    assert run() == []                                                  # back to a known structure


CHOICES = """
blocksim: 1
name: choices
solver: {method: ode1, dt: 1.0e-5, stop_time: 0.02}
blocks:
  m:   {type: sources.Sine, params: {amplitude: 0.8, frequency_hz: 50.0}}
  pwm: {type: power.SPWM, params: {f_carrier_hz: 1000.0, mode: unipolar}, sample_time: 1.0e-5}
  cat: {type: supply.Catenary, params: {times_s: [0.0, 0.01, 0.02], kv_rms: [20.0, 30.0, 25.0],
                                        interpolation: step}}
connections:
  - m.y -> pwm.m
log: {signals: [pwm.gates, cat.u_rms_kv]}
"""


def test_choices_packed_as_numbers_switch_at_run_time():
    """SPWM's mode and the catenary's interpolation are numbers in the parameter memory: set at
    run time they give what a schedule compiled with them gives, and the linear profile is
    numpy's interpolation."""
    sim = blocksim.load_string(CHOICES).compile()
    sim.set_params({"pwm.mode": "bipolar", "cat.interpolation": "linear"})
    switched = sim.run(log=None)
    fresh = blocksim.load_string(CHOICES, overrides={"pwm.mode": "bipolar", "cat.interpolation": "linear"}).compile()
    assert fresh.digest == sim.digest
    direct = fresh.run(log=None)
    np.testing.assert_array_equal(switched["pwm.gates"], direct["pwm.gates"])
    np.testing.assert_allclose(switched["cat.u_rms_kv"], np.interp(switched.time, [0.0, 0.01, 0.02],
                                                                   [20.0, 30.0, 25.0]), rtol=0, atol=1e-9)
    unipolar = blocksim.load_string(CHOICES).compile().run(log=None)
    assert not np.array_equal(unipolar["pwm.gates"], switched["pwm.gates"])
