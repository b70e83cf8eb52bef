#!/usr/bin/env python
"""Which of the agent's inputs its 1 kHz rate costs most (docs/training.md, "What the 1 kHz rate
costs"): the dual rectifier's policy (by default the warm start of the training section, as
``scan_warm_start.py`` builds it; ``--policy``: a policy file) run on one scenario with
``blocksim compare``'s metrics, in five variants of the diagram:

* ``1 kHz``: the diagram as it is (the agent acts every 1 ms);
* ``10 kHz``: the agent acts every 0.1 ms (``ts_agent_s = 1e-4``), every input sampled at 10 kHz;
* ``10 kHz, e_udc held``, ``10 kHz, e_iq held``, ``10 kHz, extra held``: the agent at 10 kHz
  with one group of its inputs (the voltage error after its notch; the two q-current errors after
  theirs; the d currents and P/e_d) passed through a 1 kHz zero-order hold, the rest at 10 kHz;

and the 10 kHz PI (``dual_rectifier_pi.yaml``) for reference.

The variants are temporary copies of the diagram next to it (its relative paths hold), removed
afterwards. One Markdown table, a row per variant: ``blocksim compare``'s columns, then the
amplitudes of the first converter's i_q at 100 and 200 Hz over 1–3 s (where the q loop's rate
shows).

Run: ``.venv/bin/python -m scripts.probes.rate_split [--scenario stable_flat] [--policy FILE]
[--set NAME=VALUE]``.
"""
from __future__ import annotations

import argparse
import os
import sys

import h5py
import numpy as np

import blocksim
from blocksim.compare import columns, run_compare
from blocksim.metrics_spec import check_metrics
from cli import run_guarded, set_overrides

from .. import REPO
from .run_dir import diagram_variant
from .scan_warm_start import gains, policy_file

DIAGRAM = os.path.join(REPO, "diagrams", "dual_rectifier_drl.yaml")
PI_DIAGRAM = os.path.join(REPO, "diagrams", "dual_rectifier_pi.yaml")
HOLD = "  hold_1k: {type: discrete.ZeroOrderHold, sample_time: 1.0e-3}\n"
# the connection each held group replaces, and its replacement through hold_1k
HELD = {
    "e_udc held": ("  - notch.y -> err.u1\n", "  - notch.y -> hold_1k.u\n  - hold_1k.y -> err.u1\n"),
    "e_iq held": ("  - iq_notch.y -> err.u2\n", "  - iq_notch.y -> hold_1k.u\n  - hold_1k.y -> err.u2\n"),
    "extra held": ("  - extra.y -> agent.extra\n", "  - extra.y -> hold_1k.u\n  - hold_1k.y -> agent.extra\n"),
}


def variant_text(text: str, held: str) -> str:
    """The diagram's text with the group ``held`` (a key of HELD) behind a 1 kHz hold."""
    old, new = HELD[held]
    anchor = "  agent:  {type: controllers.DRLAgent"
    if old not in text or anchor not in text:
        raise SystemExit(f"the diagram has no '{old.strip()}' (or no agent block) to put the hold into")
    return text.replace(anchor, HOLD + anchor).replace(old, new)


def iq_amplitudes(h5_path: str, window_s: tuple[float, float] = (1.0, 3.0),
                  freqs_hz: tuple[float, ...] = (100.0, 200.0)) -> list[float]:
    """Amplitudes of ``ca.iq`` at ``freqs_hz`` over ``window_s`` of a compare log (a whole number
    of 100 Hz periods, so each is one DFT bin)."""
    with h5py.File(h5_path, "r") as f:
        t, iq = f["time"][:], f["signals/ca/iq"][:].ravel()
    keep = (t >= window_s[0] - 1e-9) & (t < window_s[1] - 1e-9)
    t, iq = t[keep], iq[keep]
    return [float(2 * abs(np.mean((iq - iq.mean()) * np.exp(-2j * np.pi * f_hz * t)))) for f_hz in freqs_hz]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="stable_flat")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--policy", help="policy file (default: the training section's warm start)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--out", default=os.path.join(REPO, "runs", "rate_split"))
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    policy = args.policy
    if policy is None:
        policy = os.path.join(args.out, "warm_start.npz")
        policy_file(gains(4.0), policy, DIAGRAM)
    sets = {**set_overrides(args.set), "agent.policy": os.path.abspath(policy)}
    model = blocksim.load(DIAGRAM, sets)
    model.evaluate()                                 # a bad --set fails here, before the table starts
    spec = check_metrics(model.metrics)
    with open(DIAGRAM, encoding="utf-8") as fh:
        text = fh.read()
    cols = columns(spec["labels"], next(iter(spec["currents"]), ""))[1:]
    iq_heads = ["i_q 100 Hz (A)", "i_q 200 Hz (A)"]

    def print_row(name: str, row: dict) -> None:
        amps = iq_amplitudes(row["h5"])
        print(f"| {name} | " + " | ".join("—" if row[k] is None else f"{row[k]:.4g}" for k, _h, _u in cols)
              + " | " + " | ".join(f"{a:.2f}" for a in amps) + " |", flush=True)
    print(f"{os.path.basename(DIAGRAM)} on {args.scenario} (seed {args.seed}), policy {os.path.relpath(policy, REPO)}")
    print("| variant | " + " | ".join(f"{h} ({u})" if u else h for _k, h, u in cols) + " | " + " | ".join(iq_heads) + " |")
    print("|---|" + "---|" * (len(cols) + len(iq_heads)))
    variants = [("1 kHz", None, {}), ("10 kHz", None, {"ts_agent_s": "1e-4"})]
    variants += [(f"10 kHz, {held}", held, {"ts_agent_s": "1e-4"}) for held in HELD]
    for name, held, extra in variants:
        with diagram_variant(DIAGRAM, None if held is None else variant_text(text, held),
                             "_rate_split_variant.yaml") as path:
            row = run_compare([path], args.scenario, os.path.join(args.out, name.replace(" ", "_").replace(",", "")),
                              seed=args.seed, overrides={**sets, **extra})[0]
        print_row(name, row)
    pi = run_compare([PI_DIAGRAM], args.scenario, os.path.join(args.out, "pi"), seed=args.seed, overrides={})[0]
    print_row("PI (10 kHz)", pi)
    return 0


if __name__ == "__main__":
    sys.exit(run_guarded(main, os.path.basename(__file__)))
