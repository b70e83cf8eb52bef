"""Whole-engine tests of the Simulation API: subsystem flattening, batches, snapshots,
parameters, seeds, HDF5 logs and NaN/Inf detection.

References: the same diagram written flat (bit-identical results), separate runs of the
same compiled schedule (bit-identical batches and snapshots), closed-form values of simple
chains, hashlib for the diagram digest, and hand-placed division by zero.
"""
from __future__ import annotations

import hashlib
import math
import os

import h5py
import numpy as np
import pytest

import blocksim
from blocksim import SimulationError

# ----------------------------------------------------------------------------------------------
# Subsystems: two levels of files with parameter overrides == the same diagram written flat
# ----------------------------------------------------------------------------------------------
LAG_YAML = """
blocksim: 1
name: lag
ports: {inputs: [x], outputs: [y]}
parameters:
  tau: 1.0
  Ts: 0.1
blocks:
  tf: {type: continuous.TransferFunction, params: {num: [1.0], den: [tau, 1.0]}}
  hold: {type: discrete.ZeroOrderHold, sample_time: Ts}
connections:
  - in.x -> tf.u
  - tf.y -> hold.u
  - hold.y -> out.y
"""

STAGE_YAML = """
blocksim: 1
name: stage
ports: {inputs: [e], outputs: [u]}
parameters:
  k: 1.0
  tau: 0.5
  Ts: 0.005
blocks:
  g: {type: math.Gain, params: {k: k}}
  lag: {type: subsystem, file: lag.yaml, params: {tau: 2 * tau, Ts: Ts}}
  s: {type: math.Sum, params: {signs: "+-"}}
connections:
  - in.e -> g.u
  - g.y -> [lag.x, s.u1]
  - lag.y -> s.u2
  - s.y -> out.u
"""

HIER_YAML = """
blocksim: 1
name: hier
solver: {method: ode4, dt: 0.001, stop_time: 0.3}
parameters:
  K: 2.5
blocks:
  src: {type: sources.Sine, params: {frequency_hz: 5.0, amplitude: 1.5}}
  sub: {type: subsystem, file: stage.yaml, params: {k: K, tau: 0.02}}
  fb: {type: math.Gain, params: {k: 0.5}}
connections:
  - src.y -> sub.e
  - sub.u -> fb.u
log: {signals: [src.y, sub/g.y, sub/lag/tf.y, sub/lag/hold.y, sub/s.y, fb.y]}
"""

FLAT_YAML = """
blocksim: 1
name: flat
solver: {method: ode4, dt: 0.001, stop_time: 0.3}
blocks:
  src: {type: sources.Sine, params: {frequency_hz: 5.0, amplitude: 1.5}}
  g: {type: math.Gain, params: {k: 2.5}}
  tf: {type: continuous.TransferFunction, params: {num: [1.0], den: [0.04, 1.0]}}
  hold: {type: discrete.ZeroOrderHold, sample_time: 0.005}
  s: {type: math.Sum, params: {signs: "+-"}}
  fb: {type: math.Gain, params: {k: 0.5}}
connections:
  - src.y -> g.u
  - g.y -> [tf.u, s.u1]
  - tf.y -> hold.u
  - hold.y -> s.u2
  - s.y -> fb.u
log: {signals: [src.y, g.y, tf.y, hold.y, s.y, fb.y]}
"""

PAIRS = [("src.y", "src.y"), ("sub/g.y", "g.y"), ("sub/lag/tf.y", "tf.y"), ("sub/lag/hold.y", "hold.y"),
         ("sub/s.y", "s.y"), ("fb.y", "fb.y")]


@pytest.fixture(scope="module")
def hier_flat(tmp_path_factory):
    d = tmp_path_factory.mktemp("subsystems")
    (d / "lag.yaml").write_text(LAG_YAML)
    (d / "stage.yaml").write_text(STAGE_YAML)
    (d / "hier.yaml").write_text(HIER_YAML)
    hier = blocksim.load(str(d / "hier.yaml")).compile()
    flat = blocksim.load_string(FLAT_YAML, name="flat.yaml", base_dir=str(d)).compile()
    return hier, flat, d


def test_subsystem_flattening_is_bit_identical_to_flat(hier_flat):
    hier, flat, _ = hier_flat
    assert 2 * 0.02 == 0.04          # the override '2 * tau' is exactly the flat literal
    rh, rf = hier.run(), flat.run()
    np.testing.assert_array_equal(rh.time, rf.time)
    for h, f in PAIRS:
        assert np.array_equal(rh[h], rf[f]), (h, f)
    # not a trivial signal: the lag and the hold actually do something
    assert np.ptp(rh["sub/lag/hold.y"]) > 0.5
    assert not np.array_equal(rh["sub/lag/hold.y"], rh["sub/lag/tf.y"])


def test_subsystem_paths_parameters_and_rates(hier_flat):
    hier, _, _ = hier_flat
    rh = hier.run()
    assert set(rh.signals) == {"src/y", "sub/g/y", "sub/lag/tf/y", "sub/lag/hold/y", "sub/s/y", "fb/y"}
    np.testing.assert_array_equal(rh.signals["sub/lag/tf/y"], rh["sub/lag/tf.y"])
    paths = {n.path for n in hier.layout.nodes}
    assert paths == {"src", "sub/g", "sub/lag/tf", "sub/lag/hold", "sub/s", "fb"}
    # parameters flow top -> stage -> lag: k = K, tau = 2 * 0.02, Ts = the stage's default
    assert hier.get_param("sub/g.k") == 2.5
    np.testing.assert_array_equal(hier.get_param("sub/lag/tf.den"), [0.04, 1.0])
    hold = hier.layout.node("sub/lag/hold")
    assert (hold.rate.kind, hold.rate.period_ticks) == ("discrete", 5)
    # a subsystem's output port reads as its driver
    np.testing.assert_array_equal(hier.signal("sub.u"), hier.signal("sub/s.y"))


def test_subsystem_parameter_changes_propagate(hier_flat):
    hier, flat, d = hier_flat
    try:
        hier.set_param("K", 4.0)                       # diagram parameter -> sub.k -> sub/g.k
        assert hier.get_param("sub/g.k") == 4.0
        hier.set_param("sub.tau", 0.03)                 # subsystem parameter -> sub/lag.tau = 0.06
        np.testing.assert_array_equal(hier.get_param("sub/lag/tf.den"), [0.06, 1.0])
        rh = hier.run()
        flat.set_params({"g.k": 4.0, "tf.den": [0.06, 1.0]})
        rf = flat.run()
        for h, f in PAIRS:
            assert np.array_equal(rh[h], rf[f]), (h, f)
        # and a fresh compile with the same overrides agrees bit for bit
        again = blocksim.load(str(d / "hier.yaml")).compile(overrides={"K": 4.0, "sub.tau": 0.03})
        ra = again.run()
        for h, _ in PAIRS:
            assert np.array_equal(rh[h], ra[h]), h
    finally:
        hier.set_params({"K": 2.5, "sub.tau": 0.02})
        flat.set_params({"g.k": 2.5, "tf.den": [0.04, 1.0]})


def test_evaluate_applies_the_overrides_given_to_load(hier_flat):
    """``Model.evaluate`` sees what ``load(path, overrides)`` was given, as ``compile`` does, and
    its own argument on top (a derived parameter follows: sub/lag.tau = 2 sub.tau)."""
    _hier, _flat, d = hier_flat
    model = blocksim.load(str(d / "hier.yaml"), {"K": 4.0, "sub.tau": 0.03})
    values = model.evaluate()
    assert values["sub/g"]["k"] == 4.0
    np.testing.assert_array_equal(values["sub/lag/tf"]["den"], [0.06, 1.0])
    assert model.evaluate({"K": 5.0})["sub/g"]["k"] == 5.0
    np.testing.assert_array_equal(model.evaluate({"K": 5.0})["sub/lag/tf"]["den"], [0.06, 1.0])


# ----------------------------------------------------------------------------------------------
# One diagram for batches, snapshots, parameters, seeds and HDF5 logs
# ----------------------------------------------------------------------------------------------
# NOTE: the integrators and the PID carry finite limits: run_batch wrongly flags the default
# +-inf limits as non-finite values (see test_run_batch_accepts_infinite_default_limits).
API_YAML = """
blocksim: 1
name: api
solver: {method: ode4, dt: 0.001, stop_time: 0.2}
seed: 7
parameters:
  K: 2.0
  tau: 0.05
blocks:
  noise: {type: sources.Random, params: {min: -0.5, max: 0.5}, sample_time: 0.005}
  src: {type: sources.Sine, params: {frequency_hz: 4.0}}
  sum: {type: math.Sum, params: {signs: "++"}}
  gain: {type: math.Gain, params: {k: K}}
  lag: {type: continuous.TransferFunction, params: {num: [1.0], den: [tau, 1.0]}}
  pid: {type: discrete.PID, params: {kp: 1.0, ki: 3.0, lower: -100.0, upper: 100.0}, sample_time: 0.01}
  integ: {type: continuous.Integrator, params: {initial: 0.0, lower: -1.0e6, upper: 1.0e6}}
  c: {type: sources.Constant, params: {value: 0.5}}
  cg: {type: math.Gain, params: {k: 4.0}}
  ramp: {type: continuous.Integrator, params: {initial: 0.0, lower: -1.0e6, upper: 1.0e6}}
  clk: {type: sources.Clock}
  mux: {type: routing.Mux, params: {n_inputs: 3}}
connections:
  - src.y -> sum.u1
  - noise.y -> sum.u2
  - sum.y -> gain.u
  - gain.y -> lag.u
  - lag.y -> [pid.e, mux.u1]
  - pid.u -> [integ.u, mux.u3]
  - integ.y -> mux.u2
  - c.y -> cg.u
  - cg.y -> ramp.u
log:
  signals: [noise.y, sum.y, gain.y, lag.y, pid.u, integ.y, ramp.y, clk.y, mux.y]
  decimation: 2
"""
API_DT = 0.001
API_STOP = 0.2
API_DEC = 2
API_ROWS = int(round(API_STOP / API_DT)) // API_DEC + 1
SIGNALS = ["noise/y", "sum/y", "gain/y", "lag/y", "pid/u", "integ/y", "ramp/y", "clk/y", "mux/y"]


@pytest.fixture(scope="module")
def api_model():
    return blocksim.load_string(API_YAML, name="api.yaml")


@pytest.fixture
def api(api_model):
    """A fresh Simulation of the api diagram (same compiled schedule, reused from memory)."""
    return api_model.compile()


def assert_same_run(a, b):
    np.testing.assert_array_equal(a.time, b.time)
    assert set(a.signals) == set(b.signals) == set(SIGNALS)
    for name in SIGNALS:
        assert np.array_equal(a.signals[name], b.signals[name]), name


def test_api_log_layout(api):
    res = api.run()
    assert res.time.shape == (API_ROWS,)
    np.testing.assert_allclose(res.time, np.arange(API_ROWS) * API_DEC * API_DT, rtol=1e-15, atol=1e-15)
    assert res["mux.y"].shape == (API_ROWS, 3)
    np.testing.assert_array_equal(res["mux.y"][:, 0], res["lag.y"])
    np.testing.assert_array_equal(res["mux.y"][:, 1], res["integ.y"])
    np.testing.assert_array_equal(res["mux.y"][:, 2], res["pid.u"])


def test_run_batch_equals_separate_runs(api, api_model, tmp_path):
    param_sets = [
        {"K": 1.0, "tau": 0.05, "noise.max": 0.5, "pid.ki": 3.0},
        {"K": 2.5, "tau": 0.02, "noise.max": 1.0, "pid.ki": 0.5},
        {"K": -1.0, "tau": 0.1, "noise.max": 0.2, "pid.ki": 8.0},
    ]
    seeds = [11, 12, 13]
    h5 = str(tmp_path / "member1.h5")
    before = api.snapshot()
    batch = api.run_batch(param_sets, logs=[None, h5, None], seeds=seeds)
    after = api.snapshot()
    assert after.k == before.k and np.array_equal(after.mem, before.mem)    # the sim is left as it was
    assert len(batch) == 3
    separate = []
    for ps, seed in zip(param_sets, seeds):
        sim = api_model.compile()
        sim.set_params(ps)
        separate.append(sim.run(seed=seed))
    for b in (0, 2):
        assert_same_run(batch[b], separate[b])
    # member 1 went to its HDF5 file
    assert batch[1].path == h5
    with h5py.File(h5, "r") as fh:
        np.testing.assert_array_equal(fh["time"][()], separate[1].time)
        for name in SIGNALS:
            assert np.array_equal(fh["signals"][name][()], separate[1].signals[name]), name
        assert fh.attrs["seed"] == 12
    # the members really differ (parameters and seeds are per member)
    assert not np.array_equal(separate[0]["noise.y"], separate[1]["noise.y"])
    assert not np.array_equal(separate[0]["gain.y"], separate[2]["gain.y"])
    # gain = K * sum, member by member
    for ps, r in zip((param_sets[0], param_sets[2]), (batch[0], batch[2])):
        np.testing.assert_array_equal(r["gain.y"], ps["K"] * r["sum.y"])
    assert np.all(np.abs(batch[2]["noise.y"]) <= 0.5) and np.max(batch[2]["noise.y"]) < 0.2


def test_snapshot_restore_is_bit_identical(api):
    names = ["noise.y", "lag.y", "pid.u", "integ.y", "mux.y"]
    api.reset(seed=3)
    api.advance(37)
    snap = api.snapshot()
    assert snap.k == 37 and api.t == pytest.approx(0.037, abs=1e-15)

    def record():
        rows = []
        for _ in range(50):
            api.advance(1)
            rows.append(np.concatenate([api.signal(n) for n in names]))
        return np.array(rows), api.mem.copy()

    first, mem1 = record()
    api.restore(snap)
    assert api.k == 37
    second, mem2 = record()
    assert np.array_equal(first, second)
    assert np.array_equal(mem1, mem2)
    # one long advance reaches the same state as 50 single steps
    api.restore(snap)
    api.advance(50)
    assert np.array_equal(api.mem, mem2)
    # the record is not trivial
    assert np.ptp(first[:, 0]) > 0 and np.ptp(first[:, 2]) > 0


def test_restore_into_a_continuation_run(api):
    full = api.run(seed=3)
    api.reset(seed=3)
    api.advance(37)
    snap = api.snapshot()
    api.advance(20)                       # wander off, then come back
    api.restore(snap)
    cont = api.run(reset=False)
    k_full = np.rint(full.time / API_DT).astype(int)
    keep = k_full >= 37
    assert np.rint(cont.time[0] / API_DT) == 38           # the first row is the next multiple of dec
    np.testing.assert_array_equal(cont.time, full.time[keep])
    for name in SIGNALS:
        assert np.array_equal(cont.signals[name], full.signals[name][keep]), name


def test_set_param_without_recompiling(api, api_model):
    module, source = api.module, api.source
    r0 = api.run()
    t = r0.time
    # ramp = initial + cg.k * c.value * t, exactly linear (RK4 is exact for a constant integrand)
    np.testing.assert_allclose(r0["ramp.y"], 0.0 + 4.0 * 0.5 * t, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(r0["gain.y"], 2.0 * r0["sum.y"])

    api.set_param("cg.k", 3.0)
    api.set_param("ramp.initial", 1.5)
    api.set_param("K", -0.75)
    assert api.module is module and api.source == source
    assert api.get_param("gain.k") == -0.75 and api.get_param("cg.k") == 3.0
    r1 = api.run()
    np.testing.assert_allclose(r1["ramp.y"], 1.5 + 3.0 * 0.5 * t, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(r1["gain.y"], -0.75 * r1["sum.y"])
    assert not np.array_equal(r0["lag.y"], r1["lag.y"])
    # same as compiling with those values from the start
    fresh = api_model.compile(overrides={"cg.k": 3.0, "ramp.initial": 1.5, "K": -0.75})
    assert fresh.module is module
    assert_same_run(r1, fresh.run())


def test_initial_condition_change_waits_for_reset(api):
    api.reset()
    api.advance(10)
    before = api.signal("ramp.y")[0]
    assert before == pytest.approx(2.0 * 0.010, rel=1e-12)
    api.set_param("ramp.initial", 1.5)
    api.advance(1)
    assert api.signal("ramp.y")[0] == pytest.approx(2.0 * 0.011, rel=1e-12)   # the state carries on
    api.reset()
    assert api.signal("ramp.y")[0] == 1.5


def test_structural_parameter_is_refused(api):
    with pytest.raises(SimulationError, match="structural"):
        api.set_param("mux.n_inputs", 2)
    with pytest.raises(SimulationError, match="structural"):
        api.set_param("sum.signs", "+-")


def test_reset_seed_reproducibility(api):
    api.reset(5)
    assert api.seed == 5 and api.k == 0
    api.advance(100)
    mem_a = api.mem.copy()
    api.reset(5)
    api.advance(100)
    assert np.array_equal(api.mem, mem_a)
    api.reset(6)
    api.advance(100)
    assert not np.array_equal(api.signal("noise.y"), mem_a[api._signal_slice("noise.y")])
    api.reset()                                   # back to the diagram's seed
    assert api.seed == 7
    r5a, r5b, r6 = api.run(seed=5), api.run(seed=5), api.run(seed=6)
    assert_same_run(r5a, r5b)
    assert not np.array_equal(r5a["noise.y"], r6["noise.y"])
    assert_same_run(api.run(), api.run(seed=7))


def test_hdf5_log(api, tmp_path):
    path = str(tmp_path / "x.h5")
    res = api.run(log=path, seed=9)
    assert res.path == path and res.time is None
    mem = api.run(seed=9)
    with h5py.File(path, "r") as fh:
        time = fh["time"]
        assert time.shape == (API_ROWS,)
        np.testing.assert_array_equal(time[()], mem.time)
        assert set(fh["signals"].keys()) == {"noise", "sum", "gain", "lag", "pid", "integ", "ramp", "clk", "mux"}
        for name in SIGNALS:
            ds = fh["signals"][name]
            width = 3 if name == "mux/y" else 1
            assert ds.shape == ((API_ROWS,) if width == 1 else (API_ROWS, width)), name
            assert ds.maxshape == ((None,) if width == 1 else (None, width)), name
            assert ds.chunks is not None and ds.compression == "gzip", name
            assert ds.attrs["decimation"] == API_DEC
            assert ds.attrs["unit"] == ("s" if name == "clk/y" else "")
            assert np.array_equal(ds[()], mem.signals[name]), name
        assert time.maxshape == (None,) and time.chunks is not None and time.compression == "gzip"
        assert time.attrs["unit"] == "s" and time.attrs["decimation"] == API_DEC
        a = fh.attrs
        assert a["diagram_text"] == API_YAML
        assert a["diagram_sha256"] == hashlib.sha256(API_YAML.encode("utf-8")).hexdigest()
        assert a["solver"] == "ode4"
        assert a["dt"] == API_DT and a["stop_time"] == API_STOP
        assert a["seed"] == 9
        assert a["blocksim_version"] == blocksim.__version__
        assert bool(a["complete"]) is True


def test_run_log_accepts_pathlib_path(api, tmp_path):
    path = tmp_path / "p.h5"
    res = api.run(log=path)
    assert os.path.exists(path)
    assert res.path is not None and os.fspath(res.path) == str(path)


def test_run_batch_accepts_infinite_default_limits(api):
    ps = {"integ.lower": -math.inf, "integ.upper": math.inf}
    batch = api.run_batch([ps])
    api.set_params(ps)
    assert_same_run(batch[0], api.run())


def test_run_batch_member_initial_conditions(api):
    ps = {"ramp.initial": 1.5, "noise.seed": 4}
    batch = api.run_batch([ps], seeds=[3])
    api.set_params(ps)
    ref = api.run(seed=3)
    assert ref["ramp.y"][0] == 1.5
    assert_same_run(batch[0], ref)


# ----------------------------------------------------------------------------------------------
# NaN / Inf detection
# ----------------------------------------------------------------------------------------------
# 'div' runs at the base rate (outputs at major steps only); 'cdiv' is continuous (also evaluated
# at the solver's stages); 'acc' gives the diagram a continuous state, so those stages exist.
NAN_YAML = """
blocksim: 1
name: nan_check
solver: {method: ode4, dt: 0.001, stop_time: 1.0}
blocks:
  one: {type: sources.Constant, params: {value: 1.0}}
  den: {type: sources.Step, params: {step_time: 0.5, initial: 1.0, final: 0.0}}
  div: {type: math.Product, params: {ops: "*/"}, sample_time: 0.001}
  den2: {type: sources.Step, params: {step_time: 0.5, initial: 1.0, final: 1.0}}
  cdiv: {type: math.Product, params: {ops: "*/"}}
  r: {type: sources.Ramp, params: {slope: -1.0, initial_output: 0.8, start_time: 0.0}}
  lg: {type: math.MathFunction, params: {function: log}}
  acc: {type: continuous.Integrator, params: {lower: -1.0e9, upper: 1.0e9}}
connections:
  - one.y -> [div.u1, cdiv.u1]
  - den.y -> div.u2
  - den2.y -> cdiv.u2
  - r.y -> lg.u
  - lg.y -> acc.u
log: {signals: [div.y, cdiv.y, acc.y]}
"""


@pytest.fixture(scope="module")
def nan_model():
    return blocksim.load_string(NAN_YAML, name="nan_check.yaml")


def test_division_by_zero_names_block_port_and_time(nan_model):
    sim = nan_model.compile()
    assert 500 * 0.001 == 0.5
    with pytest.raises(SimulationError) as info:
        sim.run()
    msg = str(info.value)
    assert "'div'" in msg and "output 'y'" in msg and "math.Product" in msg
    assert "t = 0.5 s" in msg and "step 500" in msg


def test_log_of_zero_inside_a_solver_step(nan_model):
    """Without the division, log(0.8 - t) hits log(0) = -inf at t = 0.8: RK4's last stage of the
    step from 0.799 s evaluates the integrand at t = 0.8, so that step is the one reported."""
    sim = nan_model.compile()
    sim.set_param("den.final", 1.0)
    res = sim.run(stop_time=0.75)          # fine before the singularity
    assert np.all(np.isfinite(res["acc.y"])) and np.all(res["div.y"] == 1.0) and np.all(res["cdiv.y"] == 1.0)
    with pytest.raises(SimulationError) as info:
        sim.run()
    msg = str(info.value)
    assert "'lg'" in msg and "output 'y'" in msg
    assert "t = 0.799 s" in msg and "step 799" in msg


def test_batch_member_going_non_finite_is_reported(nan_model):
    sim = nan_model.compile()
    with pytest.raises(SimulationError, match="batch member 1"):
        sim.run_batch([{"den.final": 1.0}, {"den.final": 0.0}], stop_time=0.6)


def test_no_error_from_values_after_stop_time(nan_model):
    sim = nan_model.compile()
    sim.set_params({"den.final": 1.0, "den2.step_time": 0.501, "den2.final": 0.0})
    assert 501 * 0.001 >= 0.501
    res = sim.run(stop_time=0.5)         # every logged value (t <= 0.5) is finite
    assert res.time[-1] == 0.5 and np.all(np.isfinite(res["cdiv.y"]))
