#!/usr/bin/env python
"""Benchmark: one 10 s training episode of the CRH5 dual-rectifier agent (10,000 agent steps).

Measured in one run, one after the other on the same machine:
  * the episode with learning: the compiled diagram (switching model, 10 us steps) in explore
    mode, the transitions into the prioritized replay, one TD3 update per agent step (batch 512,
    the diagram's training settings: a linear actor, 64-32 critics), the actor written back
    after every 10 agent steps;
  * the same episode with the plain update (``update_impl: plain``; the first one runs the
    default, lean, which gives the same numbers);
  * the same episode without learning (the environment and the replay alone);
  * the compiled loop alone (``Simulation.advance`` over 10 s);
  * one TD3 update of the study's preset (64-32 actor and critics; median of 300), with the
    default update (``update_impl`` auto, i.e. lean) and the plain reference, and PER
    sampling/updating of 512 from 10^6.
The episode never terminates here (the training's 500 V termination is switched off) and the
replay is pre-filled with 512 random transitions, so that every one of the 10,000 steps learns.
Nothing is asserted; the goals are printed next to the numbers.
Run: ``.venv/bin/python benchmarks/bench_training.py [--scenario all_situation]``.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _bench import REPO, machine_line  # noqa: E402

from controllers.learning.replay import PrioritizedReplay  # noqa: E402
from controllers.learning.td3 import time_update  # noqa: E402
from controllers.learning.train import Trainer  # noqa: E402

GOAL_EPISODE_S = 30.0
GOAL_PER_SAMPLE_S = 100e-6


def _trainer(out: str, scenario: str, learn: bool, update_impl: str = "auto") -> Trainer:
    tr = Trainer(os.path.join(REPO, "diagrams", "dual_rectifier_drl.yaml"), out, seed=0, episodes=1,
                 scenario=scenario, td3_overrides={"update_impl": update_impl})
    tr.spec.terminate_index = None
    if not learn:
        tr.cfg = dataclasses.replace(tr.cfg, learning_starts=10 ** 12)
    rng = np.random.default_rng(0)
    n, d, m = 512, tr.obs_dim, tr.act_dim
    tr.replay.add_batch(rng.standard_normal((n, d)), rng.uniform(-1, 1, (n, m)), -rng.random(n),
                        rng.standard_normal((n, d)), np.zeros(n))
    return tr


def _per_times(capacity: int = 1_000_000, batch: int = 512, reps: int = 300) -> tuple[float, float]:
    rep = PrioritizedReplay(capacity, 8, 3)
    rng = np.random.default_rng(0)
    chunk = 100_000
    for _ in range(capacity // chunk):
        rep.add_batch(rng.standard_normal((chunk, 8)), rng.uniform(-1, 1, (chunk, 3)), rng.standard_normal(chunk),
                      rng.standard_normal((chunk, 8)), np.zeros(chunk))
    rep.update_priorities(np.arange(capacity), rng.exponential(1.0, capacity))
    samp, upd = [], []
    for k in range(reps + 20):
        t0 = time.perf_counter()
        idx, w, b = rep.sample(batch, 0.5, rng)
        t1 = time.perf_counter()
        rep.update_priorities(idx, rng.exponential(1.0, batch))
        t2 = time.perf_counter()
        if k >= 20:
            samp.append(t1 - t0)
            upd.append(t2 - t1)
    return float(np.median(samp)), float(np.median(upd))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="all_situation")
    args = ap.parse_args()
    print(machine_line())
    with tempfile.TemporaryDirectory() as tmp:
        learn = _trainer(os.path.join(tmp, "a"), args.scenario, learn=True)
        learn_plain = _trainer(os.path.join(tmp, "c"), args.scenario, learn=True, update_impl="plain")
        env = _trainer(os.path.join(tmp, "b"), args.scenario, learn=False)
        env.episode()                                 # warm-up: numba, torch, caches
        t0 = time.perf_counter()
        row_env = env.episode()
        env_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        row = learn.episode()
        learn_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        row_plain = learn_plain.episode()
        learn_plain_s = time.perf_counter() - t0
        sim = env.sim
        sim.reset(0)
        t0 = time.perf_counter()
        sim.advance(int(round(env.stop_time / sim.dt)))
        loop_s = time.perf_counter() - t0
    update_s = time_update(act_dim=3)                          # the default, update_impl auto = lean
    plain_update_s = time_update(act_dim=3, update_impl="plain")
    per_sample_s, per_update_s = _per_times()
    steps = learn.agent_steps_per_episode
    print(f"episode: scenario {args.scenario}, {learn.stop_time:g} s simulated, {steps} agent steps, "
          f"{row['updates']} TD3 updates")
    print(f"  with learning                 {learn_s:8.2f} s   ({steps / learn_s:7.0f} agent steps/s; "
          f"simulation {row['sim_s']:.2f} s, learning {row['learn_s']:.2f} s)   goal <= {GOAL_EPISODE_S:g} s")
    print(f"  with learning, update plain   {learn_plain_s:8.2f} s   (the same episode with update_impl "
          f"plain, the reference: learning {row_plain['learn_s']:.2f} s; lean / plain "
          f"{learn_s / learn_plain_s:.2f}; same losses and Q means: "
          f"{'yes' if (row['critic_loss'], row['q_mean']) == (row_plain['critic_loss'], row_plain['q_mean']) else 'NO'})")
    print(f"  environment alone (no update) {env_s:8.2f} s   ({steps / env_s:7.0f} agent steps/s; "
          f"{row_env['transitions']} transitions recorded)")
    print(f"  compiled loop alone           {loop_s:8.2f} s   ({env.stop_time / loop_s:.0f}x real time)")
    print(f"  learning / environment        {learn_s / env_s:8.1f}x")
    print(f"TD3 update (batch 512, 64-32, median of 300)   {update_s * 1e3:.2f} ms   "
          f"(x {steps} = {update_s * steps:.1f} s per episode; the episode ran update_impl {learn.td3.update_impl})")
    print(f"TD3 update, update_impl plain (the reference)  {plain_update_s * 1e3:.2f} ms   "
          f"(side by side: benchmarks/bench_update.py)")
    print(f"PER sample 512 of 1e6 (median)                 {per_sample_s * 1e6:.1f} us   goal <= "
          f"{GOAL_PER_SAMPLE_S * 1e6:g} us")
    print(f"PER priority update 512 (median)               {per_update_s * 1e6:.1f} us")
    print("study (Simulink): 5 min per episode")


if __name__ == "__main__":
    main()
