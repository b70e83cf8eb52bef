#!/usr/bin/env python
"""How the dual rectifier shares its power between the two converters (docs/training.md, "The
power split between the two converters"): run one diagram on one scenario (as ``blocksim
compare`` does) and print, over a time window, the mean d and q currents of both converters and
the amplitudes of u_dc − U* at the frequencies where the split shows (100 Hz and its multiples,
500 Hz: twice the carrier, which the 90° interleaving cancels only for equal currents).

``--averaged`` runs the same diagram with the averaged bridge model (``lib/bridge_averaged.yaml``
in place of ``lib/bridge_switching.yaml``; a temporary copy of the diagram next to it). The
100 Hz notch in the agent's voltage observation is the diagram's ``notch_r`` (``--set
notch_r=1``: none), the q-axis balance its ``iq_balance_a_a``.

Run: ``.venv/bin/python -m scripts.probes.power_split [DIAGRAM] [--scenario stable_flat] [--window 1 3]
[--set NAME=VALUE] [--averaged]``.
"""
from __future__ import annotations

import argparse
import os
import sys

import h5py
import numpy as np

from blocksim.compare import run_compare
from cli import run_guarded, set_overrides

from .. import REPO
from .run_dir import diagram_variant

DIAGRAM = os.path.join(REPO, "diagrams", "dual_rectifier_drl.yaml")
FREQS_HZ = (100, 200, 500, 1000)


def variant_text(text: str) -> str:
    """The diagram's text with the averaged bridges in place of the switching ones."""
    for shift in ("0", "90"):
        old = f"file: lib/bridge_switching.yaml, params: {{shift_deg: {shift}, dt_s: dt_s}}"
        if old not in text:
            raise SystemExit(f"the diagram has no '{old}' to replace")
        text = text.replace(old, "file: lib/bridge_averaged.yaml, params: {}")
    return text


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("diagram", nargs="?", default=DIAGRAM)
    ap.add_argument("--scenario", default="stable_flat")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window", type=float, nargs=2, default=[1.0, 3.0], metavar=("T0", "T1"))
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--averaged", action="store_true", help="the averaged bridge model")
    ap.add_argument("--out", default=os.path.join(REPO, "runs", "power_split"))
    args = ap.parse_args()
    text = None
    if args.averaged:
        with open(args.diagram, encoding="utf-8") as fh:
            text = variant_text(fh.read())
    with diagram_variant(args.diagram, text, "_power_split_variant.yaml") as path:
        row = run_compare([path], args.scenario, args.out, seed=args.seed, overrides=set_overrides(args.set))[0]
    with h5py.File(row["h5"], "r") as f:
        t = f["time"][:]
        keep = (t >= args.window[0]) & (t < args.window[1])
        means = {name: float(np.mean(f[f"signals/{name}"][:].ravel()[keep])) for name in ("ca/id", "cb/id", "ca/iq", "cb/iq")}
        err = f["signals/dc/udc"][:].ravel()[keep] - f["signals/seq/udc_ref_v"][:].ravel()[keep]
    spectrum = np.abs(np.fft.rfft(err)) / err.size * 2
    freqs = np.fft.rfftfreq(err.size, t[1] - t[0])
    print(f"{os.path.basename(args.diagram)} on {args.scenario} (seed {args.seed}), {args.window[0]:g}-{args.window[1]:g} s"
          + (", averaged bridges" if args.averaged else ""))
    print(f"  peak |u_dc - U*| {row['peak_dev']:.4g} V, IAE {row['iae']:.4g} V.s (the whole run, as blocksim compare)")
    print("  mean i_d, i_d1 (A): {ca/id:.2f} / {cb/id:.2f};  mean i_q, i_q1 (A): {ca/iq:.2f} / {cb/iq:.2f}".format(**means))
    print("  u_dc - U* amplitude (V): " + ", ".join(f"{f_hz} Hz {spectrum[np.argmin(np.abs(freqs - f_hz))]:.2f}"
                                                    for f_hz in FREQS_HZ))
    return 0


if __name__ == "__main__":
    sys.exit(run_guarded(main, os.path.basename(__file__)))
