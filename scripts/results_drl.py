#!/usr/bin/env python
"""Compare the shipped DRL agents with the PI baseline and write docs/results.md with its figures.

For each scenario: ``blocksim compare`` of the PI and the DRL diagram (dual, and single for the
stable condition), the stable condition's metrics of the DRL diagram, the dual diagrams on the
repository's other scenarios (one table) and on the stable condition at tighter settling bands,
the PI at the agent's rate, and the training curves
of the runs named on the command line (the shipped policies' runs and the ablation). The text
before the generated part is ``docs/results.intro.md``.
Run: ``.venv/bin/python -m scripts.results_drl --curves NAME=DIR ... --ablation NAME=DIR ...``
(about 3 minutes on 2 cores).
"""
from __future__ import annotations

import argparse
import csv
import os
import shutil
import subprocess
import sys

import numpy as np

from blocksim.compare import COLUMNS

from . import REPO

SCENARIOS = [("stable_flat", "the stable condition (training never sees it: it trains on all_situation)"),
             ("all_situation", "the training scenario (neutral section placed by seed 0)"),
             ("grid_voltage", "unseen process 1: catenary steps 27.5 → 19 → 27.5 → 29 kV"),
             ("extreme_load", "unseen process 2: 0 → 275 km/h on +30 ‰ and back on −30 ‰")]


OTHER_SCENARIOS = ["grade_change", "ns_flat", "ns_uphill", "ns_downhill", "ns_uphill_step", "mismatch_plus",
                   "mismatch_minus", "power_table_half"]


def sh(cmd: list[str]) -> str:
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"command failed ({out.returncode}): {' '.join(cmd)}\n{out.stdout}\n{out.stderr}")
    return out.stdout


def blocksim(cmd: list[str]) -> str:
    """The output of ``cmd``, a ``blocksim ...`` command line as printed on this page, run through
    this checkout's ``cli.py`` with this interpreter."""
    return sh([sys.executable, os.path.join(REPO, "cli.py"), *cmd[1:]])


def compare_rows(cmd: list[str]) -> dict[str, dict[str, str]]:
    """Run ``cmd`` (a ``blocksim compare ... --markdown`` command line) and return its table's
    rows as {diagram: {column key of blocksim.compare.COLUMNS: cell text}}."""
    keys = [k for k, _h, _u in COLUMNS]
    rows = {}
    for line in blocksim(cmd).splitlines():
        if line.startswith("| ") and not line.startswith("| diagram "):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            rows[cells[0]] = dict(zip(keys, cells))
    return rows


def read_curve(folder: str) -> list[dict[str, float]]:
    with open(os.path.join(folder, "training.csv")) as fh:
        return [{k: (v == "True") if v in ("True", "False") else float(v) for k, v in row.items()}
                for row in csv.DictReader(fh)]


def named_runs(items: list[str]):
    """(name, folder, training-curve rows) of each NAME=DIR argument; DIR@N keeps the run's first
    N episodes (a prefix of a longer run with the same seed is that shorter run)."""
    for item in items:
        name, _, folder = item.partition("=")
        folder, _, upto = folder.partition("@")
        rows = read_curve(folder)
        yield name, folder, rows[:int(upto)] if upto else rows


def read_validation(folder: str) -> list[dict[str, float]]:
    """``validation-all_situation-seed0.csv`` of a run (``scripts/select_policy.py`` with its
    defaults): one row per checkpoint."""
    path = os.path.join(folder, "validation-all_situation-seed0.csv")
    if not os.path.isfile(path):
        raise SystemExit(f"{path} is missing: run python -m scripts.select_policy DIAGRAM {folder} first")
    with open(path) as fh:
        return [{"episode": int(r["episode"]), "iae_vs": float(r["iae_vs"]), "peak_v": float(r["peak_v"]),
                 "lost": r["lost"] == "1"} for r in csv.DictReader(fh)]


def convergence(rows: list[dict[str, float]], window: int = 5, tol: float = 0.1) -> tuple[int, float]:
    """First episode (1-based) after which the moving average of the episode reward over
    ``window`` episodes stays within ``tol`` (relative) of its final value, and the wall time
    spent up to it."""
    r = np.array([row["reward"] for row in rows])
    if r.size < window:
        return r.size, float(sum(row["wall_s"] for row in rows))
    ma = np.convolve(r, np.ones(window) / window, mode="valid")
    final = ma[-1]
    ok = np.abs(ma - final) <= tol * abs(final)
    k = len(ok) - 1
    while k > 0 and ok[k - 1]:
        k -= 1
    episode = k + window
    return episode, float(sum(row["wall_s"] for row in rows[:episode]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--curves", nargs="*", default=[], metavar="NAME=DIR", help="training runs to plot")
    ap.add_argument("--ablation", nargs="*", default=[], metavar="NAME=DIR", help="ablation runs (equal budgets)")
    ap.add_argument("--ablation-warm", nargs="*", default=[], metavar="NAME=DIR",
                    help="ablation runs from the warm start, each validated by scripts/select_policy.py "
                         "(DIR@N: only the run's first N episodes)")
    ap.add_argument("--bench", help="a file holding the output of benchmarks/bench_training.py, quoted under Speed")
    ap.add_argument("--out", default="docs/results.md")
    args = ap.parse_args()
    figs = os.path.join(REPO, "docs", "figures")
    os.makedirs(figs, exist_ok=True)
    parts: list[str] = []

    parts.append("## Stable condition: the study's DRL row\n")
    for name in ("dual_rectifier_drl", "single_rectifier_drl"):
        h5 = f"runs/{name}-stable_flat.h5"
        cmd = ["blocksim", "run", f"diagrams/{name}.yaml", "--scenario", "stable_flat", "--out", h5, "--no-progress"]
        text = blocksim(cmd)
        parts.append(f"```\n{' '.join(cmd)}\n```\n\n```\n{text.rstrip()}\n```\n")

    parts.append("## DRL against PI, one scenario at a time\n")
    for scen, what in SCENARIOS:
        png = f"docs/figures/compare-{scen}.png"
        cmd = ["blocksim", "compare", "diagrams/dual_rectifier_pi.yaml", "diagrams/dual_rectifier_drl.yaml",
               "--scenario", scen, "--seed", "0", "--out", "runs/compare", "-o", png, "--markdown"]
        text = blocksim(cmd)
        table = "\n".join(line for line in text.splitlines() if line.startswith("|"))
        parts.append(f"### {scen}: {what}\n\n```\n{' '.join(cmd)}\n```\n\n{table}\n\n"
                     f"![u_dc and primary current, PI and DRL](figures/compare-{scen}.png)\n")
        print(scen, flush=True)
    parts.append("### The repository's other scenarios\n")
    parts.append("Not among the study's scenarios, and not used for any choice: the scenarios of "
                 "[results-pi.md](results-pi.md) that the sections above do not show (power_table asks for "
                 "more than the power unit can take, see there). PI / DRL, the DRL's better figure in bold:\n")
    shown = [("peak_dev", "peak \\|u_dc − U*\\| (V)"), ("iae", "IAE (V·s)"), ("sigma_pct", "σ max (%)"),
             ("pp", "ΔU_pp (V)"), ("thd_pct", "THD (%)")]
    other_rows = ["| scenario | " + " | ".join(h for _k, h in shown) + " |", "|---|" + "---|" * len(shown)]
    for scen in OTHER_SCENARIOS:
        cmd = ["blocksim", "compare", "diagrams/dual_rectifier_pi.yaml", "diagrams/dual_rectifier_drl.yaml",
               "--scenario", scen, "--seed", "0", "--out", "runs/compare-other", "-o",
               f"runs/compare-other/{scen}.png", "--markdown"]
        cells = compare_rows(cmd)
        row = []
        for k, _h in shown:
            a, b = cells["dual_rectifier_pi"][k], cells["dual_rectifier_drl"][k]
            row.append(f"{a} / **{b}**" if float(b) < float(a) else f"{a} / {b}")
        other_rows.append(f"| {scen} | " + " | ".join(row) + " |")
        print(scen, flush=True)
    shown_cmd = " ".join(cmd).replace(scen, "SCENARIO")
    parts.append(f"```\n{shown_cmd}\n```\n\n" + "\n".join(other_rows) + "\n")

    parts.append("### Settling at tighter bands (stable_flat)\n")
    parts.append("At the metrics' ±2 % band both controllers' start-up dips stay inside it (settling 0 s); "
                 "the same runs measured against tighter bands (`--band`, docs/metrics.md) tell them apart. "
                 "Longest settling time over the segments (the start-up's), in s:\n")
    band_rows = ["| band | PI (s) | DRL (s) |", "|---|---|---|"]
    for band in ("0.01", "0.005", "0.0025"):
        cmd = ["blocksim", "compare", "diagrams/dual_rectifier_pi.yaml", "diagrams/dual_rectifier_drl.yaml",
               "--scenario", "stable_flat", "--seed", "0", "--out", "runs/compare-band",
               "-o", "runs/compare-band/stable_flat.png", "--markdown", "--band", band]
        cells = compare_rows(cmd)
        band_rows.append(f"| ±{float(band) * 100:g} % | {cells['dual_rectifier_pi']['settling_s']} | "
                         f"{cells['dual_rectifier_drl']['settling_s']} |")
    shown = " ".join(cmd).replace(f"--band {band}", "--band BAND")
    parts.append(f"```\n{shown}\n```\n\n" + "\n".join(band_rows) + "\n")

    parts.append("## The rate: the PI structure at the agent's 1 kHz\n")
    parts.append("The PI baseline with its voltage and current loops sampled every 1 ms instead of every "
                 "0.1 ms, gains unchanged (the PLL, the sequencer and the modulation stay at 10 kHz, as "
                 "they do for the agent):\n")
    rate_rows = []
    for scen, _ in SCENARIOS:
        cmd = ["blocksim", "compare", "diagrams/dual_rectifier_pi.yaml", "--scenario", scen, "--seed", "0",
               "--out", "runs/compare-pi-1khz", "-o", f"runs/compare-pi-1khz/{scen}.png", "--markdown",
               "--set", "vloop.ts_s=1e-3", "--set", "ca.ts_s=1e-3", "--set", "cb.ts_s=1e-3"]
        lines = [line for line in blocksim(cmd).splitlines() if line.startswith("|")]
        if not rate_rows:
            rate_rows += ["| scenario " + lines[0], "|---" + lines[1]]
        rate_rows.append(f"| {scen} " + lines[2].replace("dual_rectifier_pi", "PI at 1 kHz"))
    shown = " ".join(cmd).replace(scen, "SCENARIO")
    parts.append(f"```\n{shown}\n```\n\n" + "\n".join(rate_rows) + "\n")

    scen = "stable_flat"
    png = f"docs/figures/compare-single-{scen}.png"
    cmd = ["blocksim", "compare", "diagrams/single_rectifier_pi.yaml", "diagrams/single_rectifier_drl.yaml",
           "--scenario", scen, "--out", "runs/compare", "-o", png, "--markdown"]
    text = blocksim(cmd)
    table = "\n".join(line for line in text.splitlines() if line.startswith("|"))
    parts.append(f"### single rectifier, {scen}\n\n```\n{' '.join(cmd)}\n```\n\n{table}\n\n"
                 f"![u_dc, PI and DRL, one converter](figures/compare-single-{scen}.png)\n")

    if args.curves:
        parts.append("## Training curves\n")
        for name, folder, rows in named_runs(args.curves):
            dst = f"docs/figures/training-{name}.png"
            shutil.copyfile(os.path.join(folder, "training.png"), os.path.join(REPO, dst))
            wall = sum(r["wall_s"] for r in rows)
            steps = sum(r["sim_time_s"] for r in rows) / 1e-3
            parts.append(f"**{name}** (`{folder}`): {len(rows)} episodes, {steps:.0f} agent steps, "
                         f"{wall / 60:.1f} min of wall time; last episode reward {rows[-1]['reward']:.1f}, "
                         f"mean |e_udc| {rows[-1]['udc_abs_error_mean_v']:.1f} V\n\n![training curve]({dst[5:]})\n")
    if args.ablation:
        parts.append("## Ablation (the study's Table III), equal budgets and seeds\n")
        parts.append("### From scratch (the study's method)\n")
        parts.append("`--from-scratch --preset study`: the Glorot start and the study's TD3 values, seed 0. An episode ends "
                     "when |U_dc* − u_dc| passes 500 V.\n")
        parts.append("| variant | episodes | convergence episode | convergence wall time (min) | final episode reward | "
                     "final mean \\|e_udc\\| (V) | best episode reward | longest episode (s) | agent steps in all |\n"
                     "|---|---|---|---|---|---|---|---|---|")
        for name, _folder, rows in named_runs(args.ablation):
            ep, wall = convergence(rows)
            parts.append(f"| {name} | {len(rows)} | {ep} | {wall / 60:.1f} | {rows[-1]['reward']:.1f} | "
                         f"{rows[-1]['udc_abs_error_mean_v']:.1f} | {max(r['reward'] for r in rows):.1f} | "
                         f"{max(r['sim_time_s'] for r in rows):.2f} | {sum(r['sim_time_s'] for r in rows) / 1e-3:.0f} |")
        parts.append("\nConvergence: the first episode after which the 5-episode moving average of the "
                     "episode reward stays within 10 % of its final value. Rewards of the unified and "
                     "the shaped variants are on different scales (different weights); the mean voltage "
                     "error compares them.\n")

    if args.ablation_warm:
        parts.append("### The same three variants from the warm start\n")
        parts.append("The diagram's training settings (warm start, slowly varying exploration), 20 episodes, "
                     "the run's seed in its column (its first episode's scenario seed); each checkpoint "
                     "validated deterministically on all_situation, seed 0 "
                     "(`scripts/select_policy.py DIAGRAM RUN_DIR`, which writes RUN_DIR/validation-all_situation-seed0.csv).\n")
        parts.append("| variant | seed | episodes | final episode reward | final mean \\|e_udc\\| (V) | "
                     "validation IAE: warm start (V·s) | best (V·s, episode) | last (V·s) |\n"
                     "|---|---|---|---|---|---|---|---|")
        for name, folder, rows in named_runs(args.ablation_warm):
            val = [v for v in read_validation(folder) if v["episode"] <= len(rows)]
            fine = [v for v in val if v["episode"] > 0 and not v["lost"]]
            best = min(fine, key=lambda v: v["iae_vs"]) if fine else None
            init = next((v for v in val if v["episode"] == 0), None)
            last = max(val, key=lambda v: v["episode"])
            init_cell = "—" if init is None else f"{init['iae_vs']:.2f}"
            best_cell = "—" if best is None else f"{best['iae_vs']:.2f} ({best['episode']})"
            last_cell = "lost" if last["lost"] else f"{last['iae_vs']:.2f}"
            parts.append(f"| {name} | {rows[0]['seed']:.0f} | {len(rows)} | {rows[-1]['reward']:.1f} | "
                         f"{rows[-1]['udc_abs_error_mean_v']:.1f} | {init_cell} | {best_cell} | {last_cell} |")
        parts.append("\nThe episode rewards start near their final values here, so the convergence criterion "
                     "above says nothing; the validation IAE after each episode is the measure (the "
                     "actor moves from episode 9, after the critic's 80,000 updates). The final episode "
                     "is an exploring one: a lost link there shows in its reward.\n")

    if args.bench:
        with open(args.bench, encoding="utf-8") as fh:
            bench = fh.read().rstrip()
        parts.append(f"## Speed\n\n```\n.venv/bin/python benchmarks/bench_training.py\n```\n\n```\n{bench}\n```\n")
    intro_path = os.path.join(REPO, os.path.splitext(args.out)[0] + ".intro.md")
    with open(intro_path, encoding="utf-8") as fh:
        intro = fh.read().rstrip() + "\n"
    cmdline = " ".join([".venv/bin/python", "-m", "scripts.results_drl", *sys.argv[1:]])
    intro = intro.replace("SUMMARY", f"This page was generated by:\n\n```bash\n{cmdline}\n```\n")
    with open(os.path.join(REPO, args.out), "w", encoding="utf-8") as fh:
        fh.write(intro + "\n" + "\n".join(parts))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
