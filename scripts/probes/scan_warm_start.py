#!/usr/bin/env python
"""Scan the gains of the dual rectifier's warm start (docs/training.md, "Warm start"): for each
d-axis current gain Kc, q-axis gains Kc_q, Ki_q and voltage-loop gains kp_v, ki_v (by default
the training section's warm start), the linear policy

    U_dRL = Kc (kp_v e_udc + ki_v int e_udc + P/e_d - (id + id1)/2) + R (id + id1)/2
    U_qRL = -Kc_q e_iq - Ki_q int e_iq - w L id          (U_qRL1 likewise)

with the PI's w L and the windings' R, embedded in the agent's actor exactly as
``training.init_linear`` is (``controllers.learning.train.embed_linear``), is run on each scenario with
``blocksim compare``'s metrics; one Markdown table of peak |u_dc - U*|, IAE and the episode's
return (the sum of the reward, what TD3 maximises) per scenario (``--full``: every column of
``blocksim compare``). ``--kc-q kc`` sets Kc_q equal to Kc (the warm start before 2026-12-14b,
with ``--ki-q 50``, the PI's, and ``--kp-v 0.54``, the PI's too).

Run: ``.venv/bin/python -m scripts.probes.scan_warm_start [--kc 0.9 1.2 1.8 ...] [--kc-q 2 ...]
[--ki-q 150 ...] [--kp-v 0.54 ...] [--ki-v 8.5 ...] [--scenarios ...] [--diagram DIAGRAM]
[--set NAME=VALUE] [--full] [--digits 4] [--out runs/scan]``.
"""
from __future__ import annotations

import argparse
import itertools
import os
import sys

import h5py
import numpy as np

import blocksim
from blocksim.compare import columns, run_compare
from blocksim.metrics_spec import check_metrics
from cli import run_guarded, set_overrides

from .. import REPO

DIAGRAM = os.path.join(REPO, "diagrams", "dual_rectifier_drl.yaml")

KP_V_A_V, KI_V_A_VS = 0.6, 8.5           # the training section's (ki_v the PI's 8.5; its kp_v is 0.54)
KC_Q_V_A, KI_Q_V_AS = 2.0, 150.0         # the warm start's q-axis gains (the training section)
WL_OHM, R_OHM = 1.696, 0.15


def gains(kc_v_a: float, kp_v_a_v: float = KP_V_A_V, ki_v_a_vs: float = KI_V_A_VS,
          kc_q_v_a: float = KC_Q_V_A, ki_q_v_as: float = KI_Q_V_AS) -> np.ndarray:
    """The 3 x 9 gain matrix in physical units, columns as the diagram's obs_names."""
    d = (-kc_v_a + R_OHM) / 2
    return np.array([
        [kc_v_a * kp_v_a_v, 0, 0, kc_v_a * ki_v_a_vs, 0, 0, d, d, kc_v_a],
        [0, -kc_q_v_a, 0, 0, -ki_q_v_as, 0, -WL_OHM, 0, 0],
        [0, 0, -kc_q_v_a, 0, 0, -ki_q_v_as, 0, -WL_OHM, 0],
    ])


def policy_file(k: np.ndarray, path: str, diagram: str = DIAGRAM) -> None:
    """Write the warm-start policy of the physical gain matrix ``k`` as the trainer would (same
    actor, same file)."""
    # torch (the learn extra) is imported when the probe runs, so that --help works without it
    from controllers.learning.torch_policy import from_torch
    from controllers.learning.td3 import TD3
    from controllers.learning.train import embed_linear, td3_preset, training_spec
    spec = training_spec(diagram)
    sizes = {key: spec.config[key] for key in ("hidden", "actor_hidden") if key in spec.config}
    cfg = td3_preset(spec.preset).with_overrides(sizes)   # 'scratch' too
    obs_std = np.asarray(spec.obs_std, float)
    scale = np.asarray(spec.action_scale, float)
    td3 = TD3(len(obs_std), len(scale), cfg)
    embed_linear(td3.actor, k * obs_std[None, :] / scale[:, None])
    from_torch(td3.actor, obs_mean=np.asarray(spec.obs_mean, float), obs_std=obs_std, action_scale=scale,
               action_offset=np.asarray(spec.action_offset, float), obs_names=spec.obs_names,
               action_names=spec.action_names, config={"warm_start_gains": k.tolist()}).save(path)


def kc_q_arg(text: str) -> float | str:
    """argparse type of ``--kc-q``: a number (V/A), or 'kc' for Kc_q equal to each Kc."""
    if text == "kc":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"takes numbers or 'kc', got {text!r}") from None


def episode_return(h5_path: str) -> float:
    """The undiscounted sum of the reward block's r over the agent steps with the pulses
    released (what TD3 maximises, up to the discount), from a compare log: r is held for 1 ms,
    so the log's samples are summed and scaled by their step over 1 ms."""
    with h5py.File(h5_path, "r") as f:
        reward, hold, time = (f[name][:].ravel() for name in ("signals/reward/r", "signals/seq/hold", "time"))
    return float(reward[hold < 0.5].sum() * (time[1] - time[0]) / 1e-3)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--kc", type=float, nargs="+", default=[0.9, 1.2, 1.8, 2.4, 3.0, 4.0, 5.0, 6.0])
    ap.add_argument("--scenarios", nargs="+", default=["stable_flat", "all_situation", "grid_voltage", "extreme_load"])
    ap.add_argument("--kc-q", type=kc_q_arg, nargs="+", default=[KC_Q_V_A],
                    help="q-axis current gain (V/A); 'kc': equal to Kc")
    ap.add_argument("--ki-q", type=float, nargs="+", default=[KI_Q_V_AS], help="q-axis integral gain (V/(A s))")
    ap.add_argument("--kp-v", type=float, nargs="+", default=[KP_V_A_V], help="voltage-loop kp (A/V)")
    ap.add_argument("--ki-v", type=float, nargs="+", default=[KI_V_A_VS], help="voltage-loop ki (A/(V s))")
    ap.add_argument("--diagram", default=DIAGRAM)
    ap.add_argument("--full", action="store_true", help="every column of blocksim compare, not only peak / IAE")
    ap.add_argument("--digits", type=int, default=4, help="significant digits of every number (default 4)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a diagram or block parameter for every run (as blocksim compare --set)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=os.path.join(REPO, "runs", "scan"))
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    sets = set_overrides(args.set)
    spec = check_metrics(blocksim.load(args.diagram).metrics)
    cols = [(k, h) for k, h, _u in columns(spec["labels"], next(iter(spec["currents"]), ""))[1:]] if args.full else [("peak_dev", "peak"), ("iae", "IAE")]
    cols.append(("return", "return"))
    head = " / ".join(h for _k, h in cols)
    print("| Kc (V/A) | Kc_q (V/A) | Ki_q (V/(A s)) | kp_v (A/V) | ki_v (A/(V s)) | "
          + " | ".join(f"{s}: {head}" for s in args.scenarios) + " |")
    print("|---|---|---|---|---|" + "---|" * len(args.scenarios))
    for kc, kc_q_given, ki_q, kp, ki in itertools.product(args.kc, args.kc_q, args.ki_q, args.kp_v, args.ki_v):
        kc_q = kc if kc_q_given == "kc" else kc_q_given
        tag = f"kc{kc:g}_kcq{kc_q:g}_kiq{ki_q:g}_kp{kp:g}_ki{ki:g}"
        path = os.path.join(args.out, f"warm_{tag}.npz")
        policy_file(gains(kc, kp, ki, kc_q, ki_q), path, args.diagram)
        cells = []
        for scenario in args.scenarios:
            row = run_compare([args.diagram], scenario, os.path.join(args.out, tag), seed=args.seed,
                              overrides={**sets, "agent.policy": path})[0]
            row["return"] = episode_return(row["h5"])
            cells.append(" / ".join("—" if row[k] is None else f"{row[k]:.{args.digits}g}" for k, _h in cols))
        print(f"| {kc:g} | {kc_q:g} | {ki_q:g} | {kp:g} | {ki:g} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(run_guarded(main, os.path.basename(__file__)))
