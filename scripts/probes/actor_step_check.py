#!/usr/bin/env python
"""Does TD3's actor update improve the policy? Moves a training run's actor along the critic's
deterministic policy gradient and measures the change of the episode's return on the simulator.

The direction is d = grad_theta mean_s Q1(s, pi_theta(s)) over the observations of one
deterministic run of pi on the scenario (the states the actor update sees, up to the replay's
exploration): what an actor step of TD3 follows. The actor's parameters are set to
theta +- eta d/|d| with eta chosen so that the actions move by ``--rms`` (rms over the same
states, normalised units), and the return R (the sum of the rewards of the deterministic
episode, the quantity training maximises) is measured at both. The same is done along
``--random`` random directions of the same action change, which gives the scale of R's change
along a direction that carries no information. A useful critic gives R(+) > R(-) along d, by
more than along the random directions.

Run: ``.venv/bin/python -m scripts.probes.actor_step_check RUN_DIR [--scenario all_situation]
[--rms 0.005 0.01 0.02] [--random 4] [--bias] [--window T0 T1] [--td3 KEY=VALUE]
[--set NAME=VALUE]``. It also prints the critic's mean dQ1/da over the states, and with ``--bias``
the return's change when each action's output bias alone moves by +-rms.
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
    ap.add_argument("--rms", type=float, nargs="+", default=[0.005, 0.01, 0.02],
                    help="rms action change of each step, normalised units")
    ap.add_argument("--random", type=int, default=4, help="random directions for the scale of R's change")
    ap.add_argument("--window", type=float, nargs=2, metavar=("T0", "T1"), default=None,
                    help="take the critic's direction from the states in [T0, T1) s only (R is still the whole episode's)")
    ap.add_argument("--bias", action="store_true",
                    help="also move each action's output bias (before the tanh) by +-rms alone: the effect of a "
                         "constant shift of that action, to set against the critic's mean dQ1/da")
    ap.add_argument("--direction-seed", type=int, default=0, help="seed of the random directions")
    args = ap.parse_args()
    overrides = simulator_overrides(args)
    trainer = load_trainer(args)
    td3 = trainer.td3
    actor = td3.actor
    params = [p for p in actor.parameters()]
    theta0 = [p.detach().clone() for p in params]
    env = DiagramEnv(args.diagram, scenario=args.scenario, overrides=overrides)
    hold = env.sim._signal_slice("seq.hold")

    def episode() -> tuple[float, np.ndarray]:
        """Return (sum of rewards) of the deterministic policy, and its observations with the pulses on."""
        obs, _ = env.reset(seed=args.seed)
        total, seen = 0.0, []
        t0, t1 = args.window if args.window else (-np.inf, np.inf)
        for _ in range(env.max_steps):
            if env.sim.sig[hold][0] < 0.5 and t0 <= env.sim.t < t1:
                seen.append(obs)
            obs, r, terminated, truncated, _ = env.step(td3.act(obs, explore=False))
            total += r
            if terminated or truncated:
                break
        return total, np.array(seen)

    def set_theta(direction: list[torch.Tensor] | None, eta: float) -> None:
        with torch.no_grad():
            for p, p0, dp in zip(params, theta0, direction or [None] * len(params)):
                p.copy_(p0 if dp is None else p0 + eta * dp)

    r0, states = episode()
    s = torch.as_tensor(states, dtype=torch.float32)
    # the critic's ascent direction, as TD3's actor loss -mean Q1(s, pi(s)) gives it
    actor.zero_grad()
    mu = actor(s)
    q = td3.critic.q1(s, mu, mu.detach()).mean()
    grad = torch.autograd.grad(q, params)
    a_s = actor(s).detach().requires_grad_(True)
    dq_da = torch.autograd.grad(td3.critic.q1(s, a_s, a_s.detach()).sum(), a_s)[0].numpy()
    with torch.no_grad():
        a0 = actor(s)

    def unit(direction: list[torch.Tensor]) -> list[torch.Tensor]:
        """The direction scaled so that a unit step moves the actions by 1 rms (first order)."""
        eps = 1e-3
        set_theta(direction, eps)
        with torch.no_grad():
            da = (actor(s) - a0) / eps
        set_theta(None, 0.0)
        scale = float(da.square().mean().sqrt())
        return [g / scale for g in direction]

    gen = torch.Generator().manual_seed(args.direction_seed)
    dirs = {"critic": unit(list(grad))}
    for j in range(args.random):
        dirs[f"random {j}"] = unit([torch.randn(p.shape, generator=gen) for p in params])
    print(f"return of pi: {r0:.3f} over {env.max_steps} steps, {len(states)} states with the pulses on")
    print("critic's dQ1/da over these states: mean " + np.array2string(dq_da.mean(0), precision=3)
          + ", std " + np.array2string(dq_da.std(0), precision=3))
    print("R(+) - R(pi), R(-) - R(pi) per step size")
    print("direction   " + "".join(f"{'rms ' + format(x, 'g'):>24}" for x in args.rms))
    def both_sides(name: str, d: list[torch.Tensor]) -> list[float]:
        """R(theta0 +- x d) - R(pi) for each step size x, printed; returns R(+) - R(-) per x."""
        row = []
        for x in args.rms:
            set_theta(d, x)
            rp, _ = episode()
            set_theta(d, -x)
            rm, _ = episode()
            set_theta(None, 0.0)
            row.append((rp - r0, rm - r0))
        print(f"{name:<10}  " + "".join(f"{p:+12.2f}{m:+12.2f}" for p, m in row), flush=True)
        return [p - m for p, m in row]

    results = {name: both_sides(name, d) for name, d in dirs.items()}
    if args.bias:
        for j in range(params[-1].numel()):      # the last layer's bias: one per action, before the tanh
            onehot = [torch.zeros_like(p) for p in params]
            onehot[-1][j] = 1.0
            both_sides(f"bias {j}", onehot)
    rand = np.array([v for k, v in results.items() if k != "critic"])
    if rand.size:
        print("R(+) - R(-): critic " + "  ".join(f"{v:+.3f}" for v in results["critic"])
              + "; random directions' |R(+) - R(-)| median " + "  ".join(f"{v:.3f}" for v in np.median(np.abs(rand), axis=0)))
    return 0


if __name__ == "__main__":
    sys.exit(run_guarded(main, os.path.basename(__file__)))
