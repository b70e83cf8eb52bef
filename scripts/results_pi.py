#!/usr/bin/env python
"""Run the PI baseline on every scenario and write docs/results-pi.md with its figures.

Each scenario is one ``blocksim run`` of the diagram (the command is printed next to its
table), followed by ``blocksim metrics --segments`` and the ``grid`` and ``iq`` plot presets.
The page's text before the per-scenario sections is ``docs/results-pi.intro.md``; the summary
table and the sections are generated.
Run: ``.venv/bin/python -m scripts.results_pi [--diagram diagrams/dual_rectifier_pi.yaml]
[--scenarios NAME ...]`` (about 1 minute on an idle 2-core machine: one compile for every scenario, most of the rest plotting).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from blocksim import metrics

from . import REPO

SCENARIOS = ["stable_flat", "grade_change", "ns_flat", "ns_uphill", "ns_downhill", "ns_uphill_step", "all_situation",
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
    intro_path = os.path.join(REPO, os.path.splitext(args.out)[0] + ".intro.md")
    with open(intro_path, encoding="utf-8") as fh:
        intro = fh.read().rstrip() + "\n"
    with open(os.path.join(REPO, args.out), "w", encoding="utf-8") as fh:
        fh.write(intro + "\n## Summary\n\n" + summary(name, args.scenarios) + "\n\n## Per scenario\n\n" +
                 "\n".join(parts))
    print(f"wrote {args.out}")
    return 0


def summary(name: str, scenarios: list[str]) -> str:
    """One line per scenario: the worst segment after start-up for each DC-voltage metric, and
    the steady-state THD and power factor of the last segment."""
    head = ("| scenario | worst dU_max after start-up (V, %) | overshoot sigma max (%) | longest settling (s) | "
            "largest dU_pp (V) | THD primary, last segment (%) | THD winding 1 (%) | PF |\n"
            "|---|---|---|---|---|---|---|---|")
    lines = [head]
    for scen in scenarios:
        rows = metrics.compute(os.path.join(REPO, f"runs/{name}-{scen}.h5"), segments=True)
        segs = [r for r in rows[:-1] if r["start_s"] > 0.0] or rows[:-1]
        def pick(r, *keys):
            v = r.get("tracking")
            for k in keys:
                v = None if v is None else v.get(k)
            return v
        dus = [(pick(r, "overshoot", "du_max_v"), pick(r, "overshoot", "du_max_pct")) for r in segs]
        dus = [d for d in dus if d[0] is not None]
        du = max(dus, key=lambda d: abs(d[0])) if dus else (float("nan"), float("nan"))
        sig = max((pick(r, "overshoot", "sigma_pct") or 0.0) for r in segs)
        st = [(pick(r, "settling_time_s"), r["segment"]) for r in segs]
        never = [name for x, name in st if x is not None and x != x]
        finite = [x for x, _ in st if x is not None and x == x]
        st_txt = f"{max(finite, default=0.0):.3g}" + (f"; never in: {', '.join(never)}" if never else "")
        pp = max((pick(r, "fluctuation", "pp_v") or 0.0) for r in segs)
        last = rows[-2] if len(rows) > 1 else rows[-1]
        thd_p = last["thd"].get("primary", {}).get("thd_pct")
        thd_w = last["thd"].get("winding 1", {}).get("thd_pct")
        pf = (last["power_factor"] or {}).get("pf")
        f = lambda x, d=3: "-" if x is None else f"{x:.{d}g}"
        lines.append(f"| {scen} | {du[0]:.4g} ({du[1]:.3g} %) | {sig:.3g} | {st_txt} | {pp:.4g} | {f(thd_p)} | "
                     f"{f(thd_w)} | {f(pf)} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
