#!/usr/bin/env python
"""Baseline: Stable-Baselines3's TD3 on the same environment as ``blocksim train``.

The environment is ``controllers.learning.env.DiagramEnv`` over ``diagrams/dual_rectifier_drl.yaml`` (its
``environment:`` section: the agent block driven in external mode, the same observation
normalisation, reward scale and 500 V termination as the training section), on the
all-situation scenario with the neutral section moved by each reset's seed. The hyperparameters
are the study's where SB3 has them (learning rate — one for both networks in SB3, the critic's
1e-4 is used —, gamma 0.995, tau 0.005, batch 512, buffer 10^6, policy delay 2, target noise 0.1
clipped at 0.5, Gaussian exploration 0.05 (constant: SB3 has no decay), 64-32 networks); SB3 has
no prioritized replay, no per-tensor gradient clipping and no L2 factor.

At the end the actor is converted into a blocksim policy file (``--out``), which
``blocksim run diagrams/dual_rectifier_drl.yaml --set agent.policy=FILE`` runs inside the
compiled schedule. Printed: wall time, agent steps per second, the episodes' rewards.
Run: ``.venv/bin/python benchmarks/sb3_td3_baseline.py [--steps 100000] [--seed 0] [--out runs/sb3_td3.npz]``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _bench import REPO, machine_line  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000, help="agent steps (1 ms each)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenario", default="all_situation")
    ap.add_argument("--out", default=os.path.join(REPO, "runs", "sb3_td3.npz"), help="policy file to write")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    from controllers.learning.env import DiagramEnv
    from controllers.learning.torch_policy import from_torch
    from controllers.runtime.policy import Policy

    torch.set_num_threads(1)
    diagram = os.path.join(REPO, "diagrams", "dual_rectifier_drl.yaml")
    env = DiagramEnv(diagram, scenario=args.scenario)
    n_act = env.action_space.shape[0]

    class Episodes(BaseCallback):
        def __init__(self):
            super().__init__()
            self.rewards, self.current = [], 0.0

        def _on_step(self) -> bool:
            self.current += float(self.locals["rewards"][0])
            if self.locals["dones"][0]:
                self.rewards.append(self.current)
                self.current = 0.0
            return True

    model = TD3("MlpPolicy", env, learning_rate=1e-4, buffer_size=1_000_000, learning_starts=512, batch_size=512,
                tau=0.005, gamma=0.995, train_freq=1, gradient_steps=1, policy_delay=2, target_policy_noise=0.1,
                target_noise_clip=0.5, action_noise=NormalActionNoise(np.zeros(n_act), 0.05 * np.ones(n_act)),
                policy_kwargs={"net_arch": [64, 32]}, seed=args.seed, device="cpu", verbose=0)
    cb = Episodes()
    print(machine_line())
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.steps, callback=cb)
    wall = time.perf_counter() - t0
    print(f"SB3 TD3: {args.steps} agent steps in {wall:.1f} s ({args.steps / wall:.0f} steps/s, "
          f"{wall / args.steps * 1e4:.1f} s per 10,000 steps); {len(cb.rewards)} episodes")
    if cb.rewards:
        last = cb.rewards[-10:]
        print(f"episode rewards: first {cb.rewards[0]:.1f}, last 10 mean {np.mean(last):.1f}, best {max(cb.rewards):.1f}")

    # SB3's actor: features (flatten) -> mu = Sequential(Linear, ReLU, ..., Linear, Tanh), on the
    # env's normalised observation; the block applies the same normalisation and the action scale.
    template = Policy.load(os.path.join(REPO, "diagrams", "policies", "dual_rectifier_drl.npz"))
    pol = from_torch(model.actor.mu.cpu(), obs_mean=env.obs_mean, obs_std=env.obs_std,
                     action_scale=template.action_scale, action_offset=template.action_offset,
                     obs_names=template.obs_names, action_names=template.action_names,
                     config={"algorithm": "stable-baselines3 TD3", "steps": args.steps, "seed": args.seed,
                             "scenario": args.scenario})
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    pol.save(args.out)
    print(f"policy: {args.out}")


if __name__ == "__main__":
    main()
