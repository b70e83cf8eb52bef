#!/usr/bin/env python
"""Does a trained critic's action gradient point the right way? Compares dQ1/da of a training
run's critic at (o, pi(o)) with the true one, by central finite differences on the simulator.

The true dQ^pi/da_j at a state: restore the simulator's snapshot, act pi(o) + delta e_j for one
agent step, then follow pi deterministically for ``--horizon`` steps, summing gamma^t r; the same
with -delta; the difference over 2 delta (normalised actions, the critic's units). With
``--pairs N`` the reference is instead the slope of the return fitted to N antithetic pairs of
Gaussian perturbations of all actions at once: the gradient smoothed over the exploration noise,
which is what a critic can learn from exploration data when the return is a staircase. States are
taken from a deterministic run of pi on the scenario at ``--states`` random agent steps with the
pulses enabled. Prints the critic's value Q1(o, pi(o)) against the return of pi from the same
states (mean, correlation, rms error: a critic whose values are off has no reason to have the
right slope), then, per action, the fraction of states where the finite difference is exactly
zero, the fraction of the others where the signs agree, and the correlation of the two gradients.

Run: ``.venv/bin/python -m scripts.probes.critic_gradient_check RUN_DIR [--diagram
diagrams/dual_rectifier_drl.yaml] [--scenario all_situation] [--states 40] [--delta 0.02]``.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from cli import run_guarded

from .run_dir import add_run_args, load_trainer, simulator_overrides


def main() -> int:
    # torch (the learn extra) is imported when the probe runs, so that --help works without it
    import torch

    from controllers.learning.env import DiagramEnv

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_run_args(ap)
    ap.add_argument("--scenario", default="all_situation")
    ap.add_argument("--states", type=int, default=40)
    ap.add_argument("--delta", type=float, default=0.02)
    ap.add_argument("--horizon", type=int, default=1000)
    ap.add_argument("--pairs", type=int, default=0,
                    help="0: central differences per action; N: the slope fitted to N antithetic pairs "
                         "a +- eps, eps ~ N(0, delta^2) in every action at once (the exploration-smoothed gradient)")
    args = ap.parse_args()
    overrides = simulator_overrides(args)
    trainer = load_trainer(args)
    td3, gamma = trainer.td3, trainer.cfg.gamma

    def pi(obs: np.ndarray) -> np.ndarray:
        return td3.act(obs, explore=False)

    env = DiagramEnv(args.diagram, scenario=args.scenario, overrides=overrides)
    hold = env.sim._signal_slice("seq.hold")
    rng = np.random.default_rng(args.seed)
    picks = set(rng.choice(np.arange(100, env.max_steps - args.horizon - 1), size=args.states, replace=False).tolist())

    obs, _ = env.reset(seed=args.seed)
    true_g, critic_g, returns, q_values = [], [], [], []
    for k in range(env.max_steps - args.horizon - 1):
        a = pi(obs)
        if k in picks and env.sim.sig[hold][0] < 0.5:
            snap = env.sim.snapshot()
            steps0 = env._steps
            def rollout(first: np.ndarray) -> float:
                """Discounted return of acting ``first`` now, then pi, from the snapshot."""
                env.sim.restore(snap)
                env._steps = steps0
                o, r, _, _, _ = env.step(np.clip(first, -1, 1))
                ret, disc = r, 1.0
                for _ in range(args.horizon):
                    disc *= gamma
                    o, r, _, _, _ = env.step(pi(o))
                    ret += disc * r
                return ret

            if args.pairs == 0:
                # central differences, one action at a time
                g = np.array([(rollout(a + args.delta * e) - rollout(a - args.delta * e)) / (2 * args.delta)
                              for e in np.eye(len(a))])
            else:
                # the exploration-smoothed slope: antithetic pairs a +- eps, eps ~ N(0, delta^2 I),
                # (R(a + eps) - R(a - eps)) / 2 = g . eps + noise, solved by least squares
                eps = args.delta * rng.standard_normal((args.pairs, len(a)))
                half = np.array([(rollout(a + e) - rollout(a - e)) / 2 for e in eps])
                g = np.linalg.lstsq(eps, half, rcond=None)[0]
            returns.append(rollout(a))
            env.sim.restore(snap)
            env._steps = steps0
            o_t = torch.as_tensor(obs, dtype=torch.float32)[None]
            a_t = torch.as_tensor(a, dtype=torch.float32)[None].requires_grad_(True)
            q = td3.critic.q1(o_t, a_t, a_t.detach()).sum()   # mu = pi(o): used by an advantage-form critic
            q.backward()
            q_values.append(float(q.detach()))
            true_g.append(g)
            critic_g.append(a_t.grad.numpy()[0].astype(np.float64))
            print(f"t = {env.sim.t:6.3f} s  return {returns[-1]:8.3f}  Q1 {q_values[-1]:8.3f}  "
                  f"true {np.array2string(g, precision=3)}  critic {np.array2string(critic_g[-1], precision=3)}",
                  flush=True)
        obs, _, _, _, _ = env.step(a)

    true_g, critic_g = np.array(true_g), np.array(critic_g)
    returns, q_values = np.array(returns), np.array(q_values)
    # a critic whose values are off has no reason to have the right slope: its values first
    print(f"value: return of pi mean {returns.mean():.3f}, Q1(o, pi(o)) mean {q_values.mean():.3f}, "
          f"correlation {np.corrcoef(returns, q_values)[0, 1]:+.2f}, rms error {np.sqrt(np.mean((q_values - returns) ** 2)):.3f}")
    names = trainer.spec.action_names or [f"a{j}" for j in range(true_g.shape[1])]
    for j, name in enumerate(names):
        moved = true_g[:, j] != 0.0          # where the finite difference saw any effect at all
        agree = np.mean(np.sign(true_g[moved, j]) == np.sign(critic_g[moved, j])) if moved.any() else float("nan")
        corr = np.corrcoef(true_g[:, j], critic_g[:, j])[0, 1]
        zeros = np.mean(true_g[:, j] == 0.0)
        print(f"{name}: finite difference exactly 0 in {zeros:.0%} of {len(true_g)} states; signs agree in {agree:.0%} of the others, correlation {corr:+.2f}, "
              f"|true| median {np.median(np.abs(true_g[:, j])):.3g}, |critic| median {np.median(np.abs(critic_g[:, j])):.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(run_guarded(main, os.path.basename(__file__)))
