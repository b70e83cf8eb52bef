#!/usr/bin/env python
"""How far the switching model's PWM edge placement moves the dual rectifier's waveforms.

Runs diagrams/dual_rectifier_pi.yaml on its default scenario (stable_flat) for 1 s with the PWM's
edges on the step grid and inside the step (``bridge_switching.yaml``'s ``pwm_interpolate``), at
base steps of 10 µs and 1 µs, and prints u_dc's mean and peak-to-peak and the winding current's
rms over 0.5–1 s, and each model's rms difference from the edges-inside-the-step model at 1 µs
(the finest; the table in docs/crh5.md).

Run: ``.venv/bin/python -m scripts.probes.pwm_edge_accuracy`` (about a minute).
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

import blocksim

from .. import REPO


def main() -> int:
    argparse.ArgumentParser(description=__doc__.split("\n")[0]).parse_args()   # no options: --help only
    diagram = os.path.join(REPO, "diagrams", "dual_rectifier_pi.yaml")
    variants = [("edges on the grid, 10 µs", 0, 1e-5), ("edges inside the step, 10 µs", 1, 1e-5),
                ("edges on the grid, 1 µs", 0, 1e-6), ("edges inside the step, 1 µs", 1, 1e-6)]
    grid = np.arange(0.5, 1.0, 1e-4)
    waves = {}
    for name, interpolate, dt in variants:
        overrides = {"dt_s": dt, "ba.pwm_interpolate": interpolate, "bb.pwm_interpolate": interpolate}
        res = blocksim.load(diagram, overrides).compile().run(stop_time=1.0, log=None)
        t, u, i = res.time, res["dc.udc"], res["xf.i"][:, 0]
        k = t >= 0.5
        waves[name] = (np.interp(grid, t, u), np.interp(grid, t, i))
        print(f"{name}: u_dc mean {u[k].mean():.3f} V, peak-to-peak {u[k].max() - u[k].min():.2f} V, "
              f"winding current rms {np.sqrt(np.mean(i[k] ** 2)):.3f} A", flush=True)
    ref_u, ref_i = waves[variants[-1][0]]
    for name, (u, i) in waves.items():
        print(f"{name}: rms difference from '{variants[-1][0]}': u_dc {np.sqrt(np.mean((u - ref_u) ** 2)):.4f} V, "
              f"winding current {np.sqrt(np.mean((i - ref_i) ** 2)):.4f} A")
    return 0


if __name__ == "__main__":
    sys.exit(main())
