"""Batch: members advanced together in one parallel call compute exactly what the same steps of
one Simulation compute, each member from its own step, seed and parameters."""
from __future__ import annotations

import os

import numpy as np
import pytest

import blocksim
from blocksim.batch import Batch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# a noisy PI loop with a profile (a table) and a continuous plant: seeds, parameters, tables,
# continuous and discrete states all differ between members
LOOP = """
blocksim: 1
name: batch_loop
solver: {method: ode4, dt: 1.0e-4, stop_time: 1.0}
parameters: {kp: 2.0, t_s: [0.0, 0.2], v: [0.0, 1.0]}
blocks:
  ref:   {type: sources.PiecewiseLinear, params: {times: t_s, values: v}}
  noise: {type: sources.Random, params: {distribution: gaussian, std: 0.05}, sample_time: 1.0e-3}
  sum:   {type: math.Sum, params: {signs: "+-+"}}
  pi:    {type: discrete.PID, params: {kp: kp, ki: 20.0, upper: 5, lower: -5}, sample_time: 1.0e-3}
  plant: {type: continuous.TransferFunction, params: {num: [1.0], den: [0.05, 1]}}
connections:
  - ref.y -> sum.u1
  - plant.y -> sum.u2
  - noise.y -> sum.u3
  - sum.y -> pi.e
  - pi.u -> plant.u
log: {signals: [plant.y]}
"""

MEMBERS = [(3, {"kp": 1.0}), (7, {"kp": 3.0, "t_s": [0.0, 0.1, 0.3], "v": [0.0, 2.0, 1.0]}),
           (11, {"kp": 2.0, "t_s": [0.0, 0.05, 0.1, 0.5], "v": [1.0, 0.0, 2.0, -1.0]})]


@pytest.fixture(scope="module")
def sim():
    return blocksim.load_string(LOOP).compile()


def _serial(sim, seed, params, chunks):
    """The reference: one member's steps on the Simulation itself."""
    sim.set_params(params)
    sim.reset(seed)
    for n in chunks:
        sim.advance(n)
    out = sim.mem.copy(), sim.k
    sim.set_params({"kp": 2.0, "t_s": [0.0, 0.2], "v": [0.0, 1.0]})
    return out


def test_members_equal_serial_runs_bit_for_bit(sim):
    batch = Batch(sim, len(MEMBERS))
    for b, (seed, params) in enumerate(MEMBERS):
        batch.reset(b, seed, params)
    for n in (137, 1000, 2863):
        batch.advance(n)
    for b, (seed, params) in enumerate(MEMBERS):
        mem, k = _serial(sim, seed, params, (137, 1000, 2863))
        assert batch.k[b] == k == 4000
        np.testing.assert_array_equal(batch.mem[b], mem)
    # and the members really differ (seeds and tables reached them)
    assert len({float(batch.signal(b, "plant.y")[0]) for b in range(len(MEMBERS))}) == len(MEMBERS)


def test_a_member_reset_midway_runs_from_its_own_step(sim):
    batch = Batch(sim, 2)
    batch.reset(0, 3, MEMBERS[0][1])
    batch.reset(1, 7, MEMBERS[1][1])
    batch.advance(1500)
    batch.reset(1, 11, MEMBERS[2][1])          # member 1 starts again; member 0 goes on
    batch.advance(700)
    mem0, k0 = _serial(sim, 3, MEMBERS[0][1], (1500, 700))
    mem1, k1 = _serial(sim, 11, MEMBERS[2][1], (700,))
    assert (batch.k[0], batch.k[1]) == (k0, k1) == (2200, 700)
    np.testing.assert_array_equal(batch.mem[0], mem0)
    np.testing.assert_array_equal(batch.mem[1], mem1)


def test_a_parameter_written_into_one_member_changes_only_that_member(sim):
    batch = Batch(sim, 2)
    for b in range(2):
        batch.reset(b, 5, {"kp": 2.0})
    block = sim._by_path["pi"].block
    saved = block.values
    block.values = {**saved, "kp": 4.0}
    packed = block.pack()                        # the PID's numbers with kp = 4
    block.values = saved
    view = batch.view(1, "pi", "p")
    assert view.size == packed.size and not np.array_equal(view, packed)
    view[:] = packed                             # what a trainer does with an agent's weights
    batch.advance(2000)
    mem_a, _ = _serial(sim, 5, {"kp": 2.0}, (2000,))
    mem_b, _ = _serial(sim, 5, {"kp": 4.0}, (2000,))
    np.testing.assert_array_equal(batch.mem[0], mem_a)
    np.testing.assert_array_equal(batch.mem[1], mem_b)


def test_bad_members_and_regions_are_refused(sim):
    batch = Batch(sim, 2)
    with pytest.raises(IndexError, match="no batch member 2"):
        batch.reset(2)
    with pytest.raises(ValueError, match="region must be one of"):
        batch.view(0, "pi", "q")
    with pytest.raises(KeyError, match="no block 'nope'"):
        batch.view(0, "nope", "z")
    with pytest.raises(ValueError, match="at least one member"):
        Batch(sim, 0)
    with pytest.raises(blocksim.SimulationError, match="batch member 1: .*tables need"):
        batch.reset(1, 0, {"t_s": list(np.linspace(0, 1, 40)), "v": list(np.zeros(40))})
