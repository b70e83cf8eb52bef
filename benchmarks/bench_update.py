#!/usr/bin/env python
"""Benchmark: one TD3 update, plain (autograd, Adam.step) against lean (td3_lean.py), side by side.

The dual rectifier's agent sizes: obs 9, act 3, batch 512, 64-32 twin critics, and the two actors
in use (linear, the training settings'; 64-32, the study's). Study preset otherwise (PER weights
given, clipping, L2, policy delay 2, so half of the updates also update the actor). Both agents
get the same batches; the two are called alternately, one update each, so that a load change on
the (shared) machine hits both alike; reported: the median of each over ``--n`` updates after a
warm-up, and their ratio. One intra-op thread, flush-denormal on, as the trainer runs. The two
implementations are checked to agree (equal critic losses) while being timed.
Run: ``.venv/bin/python benchmarks/bench_update.py [--n 400]``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _bench import machine_line  # noqa: E402

import torch  # noqa: E402

from controllers.learning.td3 import TD3, TD3Config  # noqa: E402

OBS_DIM, ACT_DIM, BATCH = 9, 3, 512


def side_by_side(actor_hidden: tuple[int, ...], n: int, warmup: int = 30) -> tuple[float, float]:
    """Median seconds per update of (plain, lean), interleaved update by update."""
    agents = [TD3(OBS_DIM, ACT_DIM, TD3Config.study().with_overrides(
        {"actor_hidden": actor_hidden, "update_impl": impl})) for impl in ("plain", "lean")]
    rng = np.random.default_rng(0)
    batches = []
    for _ in range(8):        # a few distinct batches, as the replay's would be (float32 rows)
        batches.append(({"obs": rng.standard_normal((BATCH, OBS_DIM)).astype(np.float32),
                         "action": rng.uniform(-1, 1, (BATCH, ACT_DIM)).astype(np.float32),
                         "reward": rng.standard_normal(BATCH).astype(np.float32),
                         "next_obs": rng.standard_normal((BATCH, OBS_DIM)).astype(np.float32),
                         "terminated": np.zeros(BATCH, np.float32)},
                        rng.uniform(0.1, 1.0, BATCH)))
    times: list[list[float]] = [[], []]
    for k in range(warmup + n):
        batch, w = batches[k % len(batches)]
        losses = []
        for j, agent in enumerate(agents if k % 2 == 0 else agents[::-1]):
            t0 = time.perf_counter()
            info = agent.update(batch, w)
            dt = time.perf_counter() - t0
            losses.append(info["critic_loss"])
            if k >= warmup:
                times[agents.index(agent)].append(dt)
        if losses[0] != losses[1]:
            raise AssertionError(f"plain and lean updates differ at update {k}: {losses}")
    return float(np.median(times[0])), float(np.median(times[1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=400, help="timed updates per implementation and actor")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    print(machine_line() + f"; torch {torch.__version__}, 1 thread")
    print(f"TD3 update, batch {BATCH}, obs {OBS_DIM}, act {ACT_DIM}, 64-32 twin critics, "
          f"median of {args.n} (interleaved)")
    for name, actor_hidden in (("linear actor", ()), ("64-32 actor", (64, 32))):
        plain_s, lean_s = side_by_side(actor_hidden, args.n)
        print(f"  {name:13s} plain {plain_s * 1e3:6.3f} ms   lean {lean_s * 1e3:6.3f} ms   "
              f"plain / lean {plain_s / lean_s:5.2f}x   (10,000 updates: {plain_s * 1e4:5.1f} s "
              f"against {lean_s * 1e4:5.1f} s)")


if __name__ == "__main__":
    main()
