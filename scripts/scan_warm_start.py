#!/usr/bin/env python
"""Scan the current-loop gain Kc of the dual rectifier's warm start (docs/training.md, "Warm
start"): for each Kc, the linear policy

    U_dRL = Kc (kp_v e_udc + ki_v int e_udc + P/e_d - (id + id1)/2) + R (id + id1)/2
    U_qRL = -Kc e_iq - Ki int e_iq - w L id          (U_qRL1 likewise)

with the PI's kp_v, ki_v, Ki, w L and the windings' R, embedded in the agent's actor exactly as
``training.init_linear`` is (``controllers.train.embed_linear``), is run on each scenario with
``blocksim compare``'s metrics; one Markdown table of peak |u_dc - U*| and IAE per scenario.

Run: ``.venv/bin/python scripts/scan_warm_start.py [--kc 0.9 1.2 1.8 ...] [--scenarios ...]
[--out runs/scan]``.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
DIAGRAM = os.path.join(REPO, "diagrams", "dual_rectifier_drl.yaml")

KP_V_A_V, KI_V_A_VS = 0.54, 8.5          # the PI voltage loop (dual_rectifier_pi.yaml)
KI_I_V_AS, WL_OHM, R_OHM = 50.0, 1.696, 0.15


def gains(kc_v_a: float) -> np.ndarray:
    """The 3 x 9 gain matrix in physical units, columns as the diagram's obs_names."""
    d = (-kc_v_a + R_OHM) / 2
    return np.array([
        [kc_v_a * KP_V_A_V, 0, 0, kc_v_a * KI_V_A_VS, 0, 0, d, d, kc_v_a],
        [0, -kc_v_a, 0, 0, -KI_I_V_AS, 0, -WL_OHM, 0, 0],
        [0, 0, -kc_v_a, 0, 0, -KI_I_V_AS, 0, -WL_OHM, 0],
    ])


def policy_file(kc_v_a: float, path: str) -> None:
    """Write the warm-start policy for ``kc_v_a`` as the trainer would (same actor, same file)."""
    from controllers.policy import from_torch
    from controllers.td3 import TD3, TD3Config
    from controllers.train import embed_linear, training_spec
    spec = training_spec(DIAGRAM)
    cfg = TD3Config.preset(spec.preset).with_overrides({"hidden": tuple(spec.config["hidden"])})
    obs_std = np.asarray(spec.obs_std, float)
    scale = np.asarray(spec.action_scale, float)
    td3 = TD3(len(obs_std), len(scale), cfg)
    embed_linear(td3.actor, gains(kc_v_a) * obs_std[None, :] / scale[:, None])
    from_torch(td3.actor, obs_mean=np.asarray(spec.obs_mean, float), obs_std=obs_std, action_scale=scale,
               action_offset=np.asarray(spec.action_offset, float), obs_names=spec.obs_names,
               action_names=spec.action_names, config={"warm_start_kc_v_a": kc_v_a}).save(path)


def main() -> int:
    from blocksim.compare import run_compare
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--kc", type=float, nargs="+", default=[0.9, 1.2, 1.8, 2.4, 3.0, 4.0, 5.0, 6.0])
    ap.add_argument("--scenarios", nargs="+", default=["stable_flat", "all_situation", "grid_voltage", "extreme_load"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=os.path.join(REPO, "runs", "scan"))
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    print("| Kc (V/A) | " + " | ".join(f"{s}: peak (V) / IAE (V·s)" for s in args.scenarios) + " |")
    print("|---|" + "---|" * len(args.scenarios))
    for kc in args.kc:
        path = os.path.join(args.out, f"warm_kc{kc:g}.npz")
        policy_file(kc, path)
        cells = []
        for scenario in args.scenarios:
            row = run_compare([DIAGRAM], scenario, os.path.join(args.out, f"kc{kc:g}"), seed=args.seed,
                              overrides={"agent.policy": path})[0]
            cells.append(f"{row['peak_dev_v']:.1f} / {row['iae_vs']:.2f}")
        print(f"| {kc:g} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
