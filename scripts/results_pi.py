#!/usr/bin/env python
"""Run the PI baseline on every scenario and write docs/results-pi.md with its figures.

Each scenario is one ``blocksim run`` of the diagram (the command is printed next to its
table), followed by ``blocksim metrics --segments`` and the ``grid`` and ``iq`` plot presets.
Run: ``.venv/bin/python scripts/results_pi.py [--diagram diagrams/dual_rectifier_pi.yaml]
[--scenarios NAME ...]`` (about 3 minutes on 2 cores, most of it compiling).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = ["stable_flat", "grade_change", "ns_flat", "ns_uphill", "ns_downhill", "all_situation",
             "grid_voltage", "extreme_load", "power_table", "power_table_half", "mismatch_plus", "mismatch_minus"]


def sh(cmd: list[str]) -> str:
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"command failed ({out.returncode}): {' '.join(cmd)}\n{out.stdout}\n{out.stderr}")
    return out.stdout


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--diagram", default="diagrams/dual_rectifier_pi.yaml")
    ap.add_argument("--scenarios", nargs="*", default=SCENARIOS)
    ap.add_argument("--out", default="docs/results-pi.md")
    args = ap.parse_args()
    exe = [sys.executable, os.path.join(REPO, "cli.py")]
    name = os.path.splitext(os.path.basename(args.diagram))[0]
    parts = []
    for scen in args.scenarios:
        h5 = f"runs/{name}-{scen}.h5"
        run_cmd = ["blocksim", "run", args.diagram, "--scenario", scen, "--out", h5, "--no-progress"]
        t0 = time.time()
        text = sh(exe + run_cmd[1:])
        wall = time.time() - t0
        first = text.splitlines()[0]
        table = sh(exe + ["metrics", h5, "--segments"])
        figs = []
        for preset in ("grid", "iq"):
            png = f"docs/figures/{name}-{scen}-{preset}.png"
            sh(exe + ["plot", h5, "--preset", preset, "-o", png])
            figs.append(os.path.relpath(png, os.path.dirname(args.out)))
        print(f"{scen}: {first} ({wall:.1f} s with compile)", flush=True)
        parts.append(f"### {scen}\n\n```\n{' '.join(run_cmd)}\nblocksim metrics {h5} --segments\n```\n\n"
                     f"{first}\n\n```\n{table.rstrip()}\n```\n\n"
                     f"![grid voltage, current and DC voltage]({figs[0]})  \n![q-axis currents]({figs[1]})\n")
    with open(os.path.join(REPO, args.out + ".tables"), "w", encoding="utf-8") as fh:
        fh.write("\n".join(parts))
    print(f"wrote {args.out}.tables (paste into {args.out} under 'Per-scenario results')")
    return 0


if __name__ == "__main__":
    sys.exit(main())
