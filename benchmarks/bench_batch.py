#!/usr/bin/env python
"""Benchmark: N members of one compiled diagram advanced together (blocksim.batch.Batch, one
parallel call) against the same N members advanced one after the other on the Simulation, side
by side in one process, for N = 1, 2, 4 (the engine's part of parallel training episodes).

Default diagram: diagrams/dual_rectifier_drl.yaml on the all_situation scenario (the agent block
in the loop), 1 s of simulated time per member, each member with its own seed. Rounds alternate
serial and batch; the medians are printed with the speed-up (serial / batch) and the efficiency
(speed-up / min(N, cores)).

Run: ``.venv/bin/python benchmarks/bench_batch.py [--diagram D] [--scenario S] [--seconds 1]
[--sizes 1 2 4] [--rounds 3]``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from _bench import REPO, machine_line  # noqa: E402

import blocksim  # noqa: E402
from blocksim.batch import Batch  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--diagram", default=os.path.join(REPO, "diagrams", "dual_rectifier_drl.yaml"))
    ap.add_argument("--scenario", default="all_situation")
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per member (default 1)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    print(machine_line())
    sim = blocksim.load(args.diagram, scenario=args.scenario).compile()
    steps = int(round(args.seconds / sim.dt))
    warm = Batch(sim, 1)
    warm.reset(0, 0)
    warm.advance(10)                 # numba compiles the parallel loop here, outside the timings
    cores = os.cpu_count() or 1
    print(f"{os.path.relpath(args.diagram, REPO)} --scenario {args.scenario}: {steps} steps per member "
          f"({args.seconds:g} s), {cores} cores")
    print(f"  {'N':>3} {'serial s':>9} {'batch s':>9} {'speed-up':>9} {'efficiency':>10}")
    for n in args.sizes:
        serial, batched = [], []
        for _ in range(args.rounds):
            t0 = time.perf_counter()
            for b in range(n):
                sim.reset(b)
                sim.advance(steps)
            serial.append(time.perf_counter() - t0)
            batch = Batch(sim, n)
            for b in range(n):
                batch.reset(b, b)
            t0 = time.perf_counter()
            batch.advance(steps)
            batched.append(time.perf_counter() - t0)
        s, p = statistics.median(serial), statistics.median(batched)
        print(f"  {n:>3} {s:9.3f} {p:9.3f} {s / p:9.2f} {s / p / min(n, cores):10.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
