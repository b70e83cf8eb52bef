#!/usr/bin/env python
"""Benchmark: a discrete PI loop at 1 kHz (benchmarks/diagrams/pi_loop.yaml).

Contenders, timed interleaved in one process (best and median of --reps rounds):
  * blocksim ``sim.run`` with the log in memory, with an HDF5 log (gzip) and with no log;
  * blocksim's raw compiled loop ``sim.module.chunk`` (log into a preallocated buffer);
  * a hand-fused numba loop of the same equations (same outputs: checked to 1e-12 first);
  * bdsim 1.4 (if importable) with the same diagram built from its sampled blocks, for fewer
    steps since it is an interpreter.

Every contender logs plant.y and pi.u at every step. Ratios are speed ratios (steps/s of
the first over steps/s of the second). Nothing is asserted: the goals are printed next to
the numbers. Run: ``.venv/bin/python benchmarks/bench_pi.py [--reps 7] [--steps 100000 1000000]``.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import sys
import tempfile

import numpy as np
import numba

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _bench import Contender, blocksim_contenders, interleave, machine_line, rate_table, ratio_line  # noqa: E402

import blocksim  # noqa: E402
from blocksim.h5log import read_log  # noqa: E402

DIAGRAM = os.path.join(os.path.dirname(os.path.abspath(__file__)), "diagrams", "pi_loop.yaml")
DT = 1e-3
KP, KI = 2.0, 5.0
B1, A1 = 0.1, -0.9        # plant 0.1 / (z - 0.9)


@numba.njit(cache=False, nogil=True, error_model="numpy")
def fused(n, dt, log):
    """The PI loop written by hand as one numba loop; same arithmetic, in the same order, as the
    blocksim kernels (Sum, PID without derivative or limits, direct-form-II-transposed TF)."""
    integ = 0.0           # PID integrator state
    s = 0.0               # plant state
    for k in range(n):
        y = s                         # plant output (no feedthrough)
        e = 1.0 - y                   # err = ref - y
        u = KP * e + integ            # PI output
        log[k, 0] = k * dt
        log[k, 1] = y
        log[k, 2] = u
        s = B1 * u - A1 * y           # plant update
        integ += dt * (KI * e)        # integrator update
    return n


def bdsim_builder():
    """The same loop in bdsim (None, reason) if bdsim is not importable."""
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import bdsim
    except Exception as exc:  # noqa: BLE001 - any import failure means: skip it
        return None, f"bdsim not importable ({type(exc).__name__}: {exc})"

    def build():
        with contextlib.redirect_stdout(io.StringIO()):
            sim = bdsim.BDSim(banner=False, sysargs=False, graphics=False, progress=False, quiet=True,
                              toolboxes=False)
            bd = sim.blockdiagram()
            clk = bd.clock(DT, unit="s")
            ref = bd.CONSTANT(1.0)
            # PID_S parallel, PI only: errsum = x* - x; u = P e + Integrator_S(e) with
            # Integrator_S: y = x, x(k+1) = x(k) + I T e (forward Euler), as discrete.PID.
            pi = bd.PID_S(clk, P=KP, I=KI)
            # LTI_SISO_S(0.1, z - 0.9): y = 0.1 x, x(k+1) = 0.9 x + u (same transfer function).
            plant = bd.LTI_SISO_S(clk, N=[B1], D=[1.0, A1], name="plant")
            bd.connect(plant, pi[0])      # measurement
            bd.connect(ref, pi[1])        # demand
            bd.connect(pi, plant)
            bd.compile(report=False)
        return sim, bd, plant, pi

    return (bdsim, build), f"bdsim {getattr(bdsim, '__version__', '?')}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--reps", type=int, default=7, help="timed rounds per contender (default 7)")
    ap.add_argument("--steps", type=int, nargs="+", default=[100_000, 1_000_000],
                    help="simulated base steps per blocksim/fused run (default 100000 1000000)")
    ap.add_argument("--bdsim-steps", type=int, default=2000, help="steps of a bdsim run (default 2000)")
    args = ap.parse_args()

    print(machine_line())
    print(f"diagram: {os.path.relpath(DIAGRAM)}  (dt = {DT:g} s, logging plant.y and pi.u every step)")
    sim = blocksim.load(DIAGRAM).compile()
    m = sim.module
    print(f"blocksim schedule: {sim.digest}  (source: sim.source; {m.N_MEM} doubles of state)")
    tmp = tempfile.mkdtemp(prefix="bench_pi_")
    h5 = os.path.join(tmp, "pi.h5")

    # -- equality check first --------------------------------------------------------------
    n0 = 100_001
    ref = sim.run(stop_time=(n0 - 1) * DT, log=None)
    got = np.zeros((n0, 3))
    fused(n0, DT, got)
    want = np.column_stack([ref.time, ref["plant.y"], ref["pi.u"]])
    diff = float(np.max(np.abs(got - want)))
    print(f"check: fused loop vs blocksim run, {n0} steps, max |diff| over time, plant.y, pi.u = {diff:.3g} "
          f"(tolerance 1e-12): {'OK' if diff <= 1e-12 else 'MISMATCH'}")
    sim.run(stop_time=(n0 - 1) * DT, log=h5)
    t_h5, sig_h5, _ = read_log(h5)
    d5 = max(float(np.max(np.abs(t_h5 - ref.time))), float(np.max(np.abs(sig_h5["plant/y"] - ref["plant.y"]))),
             float(np.max(np.abs(sig_h5["pi/u"] - ref["pi.u"]))))
    print(f"check: HDF5 log read back vs in-memory log: max |diff| = {d5:.3g}")
    if diff > 1e-12:
        print("the fused loop does not reproduce blocksim's outputs: its timings are not comparable")

    # -- bdsim -----------------------------------------------------------------------------
    bd_pack, bd_note = bdsim_builder()
    bd_contender = None
    if bd_pack is None:
        print(f"bdsim: SKIPPED: {bd_note}")
    else:
        _, build = bd_pack
        try:
            bsim, bd, plant, pi = build()
            tb = args.bdsim_steps * DT

            def run_bdsim():
                with contextlib.redirect_stdout(io.StringIO()):
                    return bsim.run(bd, T=tb, watch=[plant, pi])

            out = run_bdsim()
            yb = np.asarray(out.y)
            nb = yb.shape[0]
            # bdsim's first clock tick is at t = T (the t = 0 row holds the initial outputs);
            # its row k+1 is blocksim's row k (same equations, clock phase shifted by one sample).
            ys = want[: nb - 1, 1:]
            dbd = float(np.max(np.abs(yb[1:] - ys)))
            print(f"check: bdsim ({bd_note}, PID_S + LTI_SISO_S on a {DT:g} s clock) rows 1..{nb - 1} vs blocksim "
                  f"rows 0..{nb - 2}: max |diff| = {dbd:.3g} (bdsim ticks first at t = T: a one-sample phase "
                  f"shift, otherwise the same equations)")
            bd_contender = Contender(f"bdsim run ({nb} rows)", run_bdsim, steps=nb)
        except Exception as exc:  # noqa: BLE001
            print(f"bdsim: SKIPPED: building or running the diagram failed: {type(exc).__name__}: {exc}")

    # -- timing ----------------------------------------------------------------------------
    results = {}
    for n_steps in args.steps:
        n = n_steps + 1                      # run(stop_time) computes steps 0..N inclusive
        stop = n_steps * DT
        lg = np.zeros((n, 3))
        cs = [
            *blocksim_contenders(sim, stop, n, h5),
            Contender("hand-fused numba loop (log to buffer)", lambda: fused(n, DT, lg), n),
            Contender("hand-fused loop, new log array per run", lambda: fused(n, DT, np.empty((n, 3))), n),
        ]
        if bd_contender is not None and n_steps == args.steps[0]:
            cs.append(bd_contender)
        interleave(cs, args.reps)
        results[n_steps] = cs
        print()
        print(rate_table(cs, f"PI loop, {n} steps ({stop:g} s simulated), {args.reps} interleaved rounds:"))
        fz, fz_new = cs[4], cs[5]
        print("ratios (speed of blocksim over the hand-fused loop):")
        for c in cs[:4]:
            print(ratio_line(c, fz, goal=0.5, label=f"{c.name} / fused"))
        print("like for like (both return a new log array, as a run does):")
        print(ratio_line(cs[0], fz_new, goal=0.5, label=f"{cs[0].name} / fused, new log array"))
        if bd_contender is not None and n_steps == args.steps[0]:
            print("ratios (speed of blocksim over bdsim):")
            for c in cs[:4]:
                print(ratio_line(c, bd_contender, goal=1000, label=f"{c.name} / bdsim"))
    print()
    print("notes: steps/s counts base steps (rows logged); blocksim run includes its per-chunk snapshot, "
          "NaN check and (HDF5) the gzip write; fused and raw chunk write into a preallocated buffer.")
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
