#!/usr/bin/env python
"""Where does a critic's action slope come from? Regresses the parts of the TD target on the
exploration noise over a training run's replay.

For each stored transition (s, a, r, s') of a run whose actor did not move (critic-only runs,
``--td3 actor_starts=1000000000``) the exploration noise is eps = a - mu(s). Because eps is
independent of s, the least-squares slope of any quantity on eps is its mean sensitivity to the
action. Printed with standard errors: the reward r; gamma V'(s') - V'(s) (the bootstrap, with
V'(x) = mean of the target critics at (x, mu'(x)), so the state's own value is taken out); the
TD target less the critic's value, y - Q(s, mu(s)); and the critic's own Q(s, a) - Q(s, mu(s)).
A critic's slope that comes from the bootstrap while the reward's is zero comes from the
critic's value gradient along the direction the action moves the next state.

Run: ``.venv/bin/python -m scripts.probes.td_target_slope RUN_DIR [--td3 KEY=VALUE]``.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from cli import run_guarded

from .run_dir import add_run_args, load_trainer


def main() -> int:
    # torch (the learn extra) is imported when the probe runs, so that --help works without it
    import torch

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_run_args(ap, simulator=False)
    args = ap.parse_args()
    trainer = load_trainer(args)
    td3, replay, cfg = trainer.td3, trainer.replay, trainer.cfg
    n = len(replay)
    f32 = lambda x: torch.as_tensor(x[:n], dtype=torch.float32)   # noqa: E731
    obs, act, nxt = f32(replay.obs), f32(replay.action), f32(replay.next_obs)
    rew = replay.reward[:n].astype(float)
    not_done = 1.0 - replay.terminated[:n].astype(float)
    disc = cfg.gamma ** cfg.n_step
    with torch.no_grad():
        mu, mu_next = td3.actor(obs), td3.actor_target(nxt)
        eps = (act - mu).double().numpy()
        q_sa = td3.critic(obs, act, mu)[0].double().numpy()
        q_smu = td3.critic(obs, mu, mu)[0].double().numpy()
        v_next = td3.critic_target(nxt, mu_next, mu_next).mean(0).double().numpy()
        v_now = td3.critic_target(obs, mu, mu).mean(0).double().numpy()
    names = trainer.spec.action_names or [f"a{j}" for j in range(eps.shape[1])]
    x = np.column_stack([eps, np.ones(n)])
    xtx_inv = np.linalg.inv(x.T @ x)
    print(f"{n} transitions; exploration noise std {np.array2string(eps.std(0), precision=4)}; slopes per unit of "
          f"normalised action on {', '.join(names)}, each +- its standard error")
    for label, y in (("reward r", rew),
                     ("bootstrap gamma V'(s') - V'(s)", disc * not_done * v_next - v_now),
                     ("TD target less value, y - Q(s, mu)", rew + disc * not_done * v_next - q_smu),
                     ("critic Q(s, a) - Q(s, mu)", q_sa - q_smu)):
        coef = xtx_inv @ x.T @ y
        se = np.sqrt(np.diag(xtx_inv) * np.var(y - x @ coef))
        print(f"{label:36s} " + "  ".join(f"{c:+8.3f} +- {e:.3f}" for c, e in zip(coef[:-1], se[:-1])))
    return 0


if __name__ == "__main__":
    sys.exit(run_guarded(main, os.path.basename(__file__)))
