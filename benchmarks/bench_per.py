#!/usr/bin/env python
"""Benchmark: prioritized replay (controllers/learning/replay.py) on a full buffer of 1e6 transitions.

Times, each as the median (and best) of --reps repetitions after warm-up (JIT and caches):
  * the tree draw of a batch of 512: the uniforms from the Generator, the stratified
    prefix-sum search and the IS weights (``sample_indices``);
  * the full ``sample``: the same plus gathering the 512 rows (obs, action, reward, next_obs,
    terminated) from the preallocated arrays;
  * ``update_priorities`` of 512 random slots.
Nothing is asserted: the goal "PER sampling <= 100 us" is printed next to the numbers.
Run: ``.venv/bin/python benchmarks/bench_per.py [--reps 2000] [--capacity 1000000] [--batch 512]``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _bench import fmt_time, machine_line  # noqa: E402

from controllers.learning.replay import PrioritizedReplay, beta_schedule  # noqa: E402

GOAL_SAMPLE_S = 100e-6


def time_it(fn, reps: int, warmup: int) -> list[float]:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--capacity", type=int, default=1_000_000)
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--obs-dim", type=int, default=8)
    ap.add_argument("--act-dim", type=int, default=2)
    ap.add_argument("--reps", type=int, default=2000)
    ap.add_argument("--warmup", type=int, default=50)
    args = ap.parse_args()

    rng = np.random.default_rng(0)
    n, b = args.capacity, args.batch
    buf = PrioritizedReplay(n, args.obs_dim, args.act_dim)
    t0 = time.perf_counter()
    buf.add_batch(rng.normal(size=(n, args.obs_dim)), rng.normal(size=(n, args.act_dim)),
                  rng.normal(size=n), rng.normal(size=(n, args.obs_dim)), rng.random(n) < 0.01)
    t_fill = time.perf_counter() - t0
    buf.update_priorities(np.arange(n), rng.exponential(size=n))    # a spread of priorities
    beta = beta_schedule(1000, 0.4, 100_000)

    sample_rng = np.random.default_rng(1)
    upd_idx = [rng.integers(0, n, size=b) for _ in range(64)]
    upd_td = [rng.exponential(size=b) for _ in range(64)]
    k = [0]

    def update():
        j = k[0] = (k[0] + 1) % 64
        buf.update_priorities(upd_idx[j], upd_td[j])

    cases = [
        (f"sample_indices({b}) (tree draw + IS weights)", lambda: buf.sample_indices(b, beta, sample_rng)),
        (f"sample({b}) (+ gather the rows)", lambda: buf.sample(b, beta, sample_rng)),
        (f"update_priorities({b})", update),
    ]
    print(f"PER benchmark: capacity {n} (full, tree leaves {buf.cap2}), batch {b}, "
          f"obs_dim {args.obs_dim}, act_dim {args.act_dim}, float32 rows; {args.reps} reps after "
          f"{args.warmup} warm-up")
    print(f"  fill of {n} transitions with add_batch: {fmt_time(t_fill)}")
    w = max(len(c[0]) for c in cases)
    print(f"  {'operation':<{w}}  {'median':>11}  {'best':>11}")
    results = {}
    for name, fn in cases:
        ts = time_it(fn, args.reps, args.warmup)
        results[name] = statistics.median(ts)
        print(f"  {name:<{w}}  {fmt_time(statistics.median(ts)):>11}  {fmt_time(min(ts)):>11}")
    med = results[cases[1][0]]
    print(f"  goal: PER sampling <= 100 us: full sample({b}) median {med * 1e6:.1f} us: "
          f"{'met' if med <= GOAL_SAMPLE_S else 'MISSED'}")
    print(machine_line())


if __name__ == "__main__":
    main()
